#!/usr/bin/env bash
# Side-by-side DEM benchmark: the LIGGGHTS cold-pressing problem of
# $SINTERSCALE_SHARED/reference/dem-liggghts (default ../shared next to the repository) run through
# LIGGGHTS (1 MPI rank; add --mpi2 for 2 ranks too) and through `sinter dem press
# examples/dem/bench-liggghts.toml` with 1 and 2 threads, in one invocation on the same machine.
# Prints particle-steps/s of each (LIGGGHTS: its own loop timers; ours: the stepping wall time),
# the ratios, and the final punch positions.
#
#   scripts/bench-dem.sh [--mpi2] [--skip-liggghts]
# Needs: liggghts (apt-get install -y liggghts), python3, cargo. About 2 minutes on 2 cores.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=${SINTERSCALE_SHARED:-$ROOT/../shared}
REF=$SHARED/reference/dem-liggghts
MPI2=0
SKIP=0
for a in "$@"; do
  case $a in
    --mpi2) MPI2=1 ;;
    --skip-liggghts) SKIP=1 ;;
    *) echo "unknown option $a (expected --mpi2, --skip-liggghts)" >&2; exit 2 ;;
  esac
done
if [ ! -f "$REF/in.bench" ] || [ ! -f "$REF/particles.txt" ]; then
  echo "error: the LIGGGHTS reference is missing at $REF (set SINTERSCALE_SHARED to the shared directory)" >&2
  exit 2
fi
if [ $SKIP = 0 ] && ! command -v liggghts >/dev/null; then
  echo "error: liggghts not found; install it with: apt-get install -y liggghts (or pass --skip-liggghts)" >&2
  exit 2
fi
(cd "$ROOT" && cargo build --release -p sinterscale-cli >&2)
SINTER=$ROOT/target/release/sinter
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
# our config, pointed at this shared directory
sed "s#^file = .*#file = \"$REF/particles.txt\"#" "$ROOT/examples/dem/bench-liggghts.toml" > "$TMP/bench.toml"

run_liggghts() { # $1 = ranks
  mkdir -p "$TMP/lig$1"
  cp "$REF"/* "$TMP/lig$1/"
  if [ "$1" = 1 ]; then
    (cd "$TMP/lig$1" && liggghts -in in.bench -log log.np1 > screen.txt 2>&1)
  else
    (cd "$TMP/lig$1" && mpirun --allow-run-as-root -np 2 liggghts -in in.bench -log log.np1 > screen.txt 2>&1)
  fi
}
if [ $SKIP = 0 ]; then
  echo "running LIGGGHTS (1 rank) ..." >&2
  run_liggghts 1
  [ $MPI2 = 1 ] && { echo "running LIGGGHTS (2 ranks) ..." >&2; run_liggghts 2; }
fi
for t in 1 2; do
  echo "running sinter dem press, $t thread(s) ..." >&2
  "$SINTER" dem press "$TMP/bench.toml" --threads $t --out "$TMP/ours$t" --json > "$TMP/ours$t.json"
done
# What two cores give this very workload now: two single-thread runs side by side. Their summed
# rate over the single run's bounds what 2 threads can reach on this (shared) machine.
echo "running two single-thread sinter dem press side by side ..." >&2
"$SINTER" dem press "$TMP/bench.toml" --threads 1 --out "$TMP/pairA" --json > "$TMP/pairA.json" &
"$SINTER" dem press "$TMP/bench.toml" --threads 1 --out "$TMP/pairB" --json > "$TMP/pairB.json"
wait

python3 - "$TMP" $SKIP $MPI2 <<'PY'
import json, re, sys, os
tmp, skip, mpi2 = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1"
rows = []
def liggghts(d):
    text = open(os.path.join(d, "log.np1")).read()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    t = sum(float(l[0]) for l in loops); steps = sum(int(l[2]) for l in loops); n = int(loops[-1][3])
    # last thermo line of the pressing run: step atoms ke c_ztop f1 f2 f3 f7 f8 f9 v_ppunch cpu
    last = [l.split() for l in text.splitlines() if re.match(r"^\s*%d\s+%d\s" % (steps, n), l)][-1]
    return n * steps / t, float(last[9]), float(last[10]), t
res = {}
if not skip:
    res["LIGGGHTS 1 rank"] = liggghts(os.path.join(tmp, "lig1"))
    if mpi2:
        res["LIGGGHTS 2 ranks"] = liggghts(os.path.join(tmp, "lig2"))
for t in (1, 2):
    s = json.load(open(os.path.join(tmp, "ours%d.json" % t)))
    res["sinter %d thread%s" % (t, "s" if t > 1 else "")] = (s["particle_steps_per_s"], s["final_punch_height_m"], s["axial_stress_pa"], s["wall_s"])
print("%-20s %16s %12s %18s %14s" % ("code", "particle-steps/s", "wall [s]", "final punch [um]", "P [MPa]"))
for k, (r, z, p, t) in res.items():
    print("%-20s %16.4e %12.3f %18.4f %14.4f" % (k, r, t, z * 1e6, p / 1e6))
o1, o2 = res["sinter 1 thread"], res["sinter 2 threads"]
print("sinter 2 threads / 1 thread: %.3f (target >= 1.7)" % (o2[0] / o1[0]))
pair = sum(json.load(open(os.path.join(tmp, "pair%s.json" % x)))["particle_steps_per_s"] for x in "AB")
print("two 1-thread runs side by side / one alone: %.3f (what the two cores gave this workload meanwhile)" % (pair / o1[0]))
if not skip:
    l1 = res["LIGGGHTS 1 rank"]
    print("sinter 1 thread / LIGGGHTS 1 rank: %.3f (target >= 1.5)" % (o1[0] / l1[0]))
    print("sinter 2 threads / LIGGGHTS 1 rank: %.3f" % (o2[0] / l1[0]))
    if mpi2:
        print("sinter 2 threads / LIGGGHTS 2 ranks: %.3f" % (o2[0] / res["LIGGGHTS 2 ranks"][0]))
    print("final punch height: sinter %.4f um vs LIGGGHTS %.4f um (%+.3f %%, target within 2 %%)" % (o1[1] * 1e6, l1[1] * 1e6, 100 * (o1[1] / l1[1] - 1)))
PY
