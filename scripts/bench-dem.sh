#!/usr/bin/env bash
# Side-by-side DEM benchmark: the LIGGGHTS cold-pressing problem of
# $SINTERSCALE_SHARED/reference/dem-liggghts (default ../shared next to the repository) run through
# LIGGGHTS (1 MPI rank; add --mpi2 for 2 ranks too) and through `sinter dem press
# examples/dem/bench-liggghts.toml` with 1 and 2 threads (and with --mpi2 on 2 MPI ranks of one
# thread each: the domain decomposition, sinter built with --features mpi), in one invocation on
# the same machine.
# Prints particle-steps/s of each (LIGGGHTS: its own loop timers; ours: the stepping wall time),
# the ratios, and the final punch positions.
#
#   scripts/bench-dem.sh [--mpi2] [--skip-liggghts] [--reps N]
# --reps N repeats the LIGGGHTS, 1-thread and 2-thread runs N times, interleaved, and prints the
# medians of the rates and of the per-repetition ratios (shared machines are noisy: use N >= 3),
# and from N = 5 an interval for the median of each per-repetition ratio (median_interval.py).
# Needs: liggghts (apt-get install -y liggghts), python3, cargo. About 2 minutes per repetition.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=${SINTERSCALE_SHARED:-$ROOT/../shared}
REF=$SHARED/reference/dem-liggghts
MPI2=0
SKIP=0
REPS=1
while [ $# -gt 0 ]; do
  case $1 in
    --mpi2) MPI2=1 ;;
    --skip-liggghts) SKIP=1 ;;
    --reps)
      shift
      REPS=${1:-}
      if ! [[ $REPS =~ ^[1-9][0-9]*$ ]]; then echo "--reps: expected a positive integer, got '${REPS}'" >&2; exit 2; fi ;;
    *) echo "unknown option $1 (expected --mpi2, --skip-liggghts, --reps N)" >&2; exit 2 ;;
  esac
  shift
done
if [ ! -f "$REF/in.bench" ] || [ ! -f "$REF/particles.txt" ]; then
  echo "error: the LIGGGHTS reference is missing at $REF (set SINTERSCALE_SHARED to the shared directory)" >&2
  exit 2
fi
if [ $SKIP = 0 ] && ! command -v liggghts >/dev/null; then
  echo "error: liggghts not found; install it with: apt-get install -y liggghts (or pass --skip-liggghts)" >&2
  exit 2
fi
if [ $MPI2 = 1 ]; then
  (cd "$ROOT" && cargo build --release -p sinterscale-cli --features mpi >&2)
else
  (cd "$ROOT" && cargo build --release -p sinterscale-cli >&2)
fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
SINTER=$ROOT/target/release/sinter
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
# our config, pointed at this shared directory
sed "s#^file = .*#file = \"$REF/particles.txt\"#" "$ROOT/examples/dem/bench-liggghts.toml" > "$TMP/bench.toml"

run_liggghts() { # $1 = ranks, $2 = repetition
  local d="$TMP/lig$1_$2"
  mkdir -p "$d"
  cp "$REF"/* "$d/"
  if [ "$1" = 1 ]; then
    (cd "$d" && liggghts -in in.bench -log log.np1 > screen.txt 2>&1)
  else
    (cd "$d" && mpirun --allow-run-as-root -np 2 liggghts -in in.bench -log log.np1 > screen.txt 2>&1)
  fi
}
for r in $(seq "$REPS"); do
  if [ $SKIP = 0 ]; then
    echo "[$r/$REPS] running LIGGGHTS (1 rank) ..." >&2
    run_liggghts 1 "$r"
    if [ $MPI2 = 1 ]; then echo "[$r/$REPS] running LIGGGHTS (2 ranks) ..." >&2; run_liggghts 2 "$r"; fi
  fi
  for t in 1 2; do
    echo "[$r/$REPS] running sinter dem press, $t thread(s) ..." >&2
    "$SINTER" dem press "$TMP/bench.toml" --threads $t --out "$TMP/ours$t" --json > "$TMP/ours${t}_$r.json"
  done
  if [ $MPI2 = 1 ]; then
    echo "[$r/$REPS] running sinter dem press on 2 MPI ranks x 1 thread ..." >&2
    mpirun --allow-run-as-root --oversubscribe -np 2 "$SINTER" dem press "$TMP/bench.toml" --threads 1 --out "$TMP/oursmpi" --json > "$TMP/oursmpi_$r.json"
  fi
  # What two cores give this very workload now: two single-thread runs side by side, their
  # summed rate over this repetition's single run (a guide to what 2 threads or 2 ranks can
  # reach on this shared machine at this moment)
  echo "[$r/$REPS] running two single-thread sinter dem press side by side ..." >&2
  "$SINTER" dem press "$TMP/bench.toml" --threads 1 --out "$TMP/pairA" --json > "$TMP/pairA_$r.json" &
  "$SINTER" dem press "$TMP/bench.toml" --threads 1 --out "$TMP/pairB" --json > "$TMP/pairB_$r.json"
  wait
done

python3 - "$TMP" $SKIP $MPI2 "$REPS" "$ROOT/scripts" <<'PY'
import json, re, sys, os, statistics
tmp, skip, mpi2, reps = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1", int(sys.argv[4])
sys.path.insert(0, sys.argv[5])
from median_interval import describe
med = statistics.median
rows = []
def liggghts(d):
    text = open(os.path.join(d, "log.np1")).read()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    t = sum(float(l[0]) for l in loops); steps = sum(int(l[2]) for l in loops); n = int(loops[-1][3])
    # last thermo line of the pressing run: step atoms ke c_ztop f1 f2 f3 f7 f8 f9 v_ppunch cpu
    last = [l.split() for l in text.splitlines() if re.match(r"^\s*%d\s+%d\s" % (steps, n), l)][-1]
    return n * steps / t, float(last[9]), float(last[10]), t
# per code: one tuple (rate, final punch height, final stress, wall) per repetition
runs = {}
if not skip:
    runs["LIGGGHTS 1 rank"] = [liggghts(os.path.join(tmp, "lig1_%d" % r)) for r in range(1, reps + 1)]
    if mpi2:
        runs["LIGGGHTS 2 ranks"] = [liggghts(os.path.join(tmp, "lig2_%d" % r)) for r in range(1, reps + 1)]
for t in (1, 2):
    rows = []
    for r in range(1, reps + 1):
        s = json.load(open(os.path.join(tmp, "ours%d_%d.json" % (t, r))))
        rows.append((s["particle_steps_per_s"], s["final_punch_height_m"], s["axial_stress_pa"], s["wall_s"]))
    runs["sinter %d thread%s" % (t, "s" if t > 1 else "")] = rows
if mpi2:
    rows = []
    for r in range(1, reps + 1):
        s = json.load(open(os.path.join(tmp, "oursmpi_%d.json" % r)))
        rows.append((s["particle_steps_per_s"], s["final_punch_height_m"], s["axial_stress_pa"], s["wall_s"]))
    runs["sinter 2 ranks"] = rows
rate = lambda k: med(x[0] for x in runs[k])
def ratio(a, b, target):
    """median of the rates' ratio, and the median of the per-repetition ratios"""
    per = [x[0] / y[0] for x, y in zip(runs[a], runs[b])]
    extra = "" if reps == 1 else "; per repetition %s, %s" % (" ".join("%.3f" % p for p in per), describe(per))
    return "%.3f%s%s" % (rate(a) / rate(b), " (target >= %s)" % target if target else "", extra)
title = "particle-steps/s" if reps == 1 else "median steps/s"
print("%-20s %16s %12s %18s %14s" % ("code", title, "wall [s]", "final punch [um]", "P [MPa]"))
for k, rows in runs.items():
    r, z, p, t = rows[-1]
    print("%-20s %16.4e %12.3f %18.4f %14.4f" % (k, rate(k), med(x[3] for x in rows), z * 1e6, p / 1e6))
print("sinter 2 threads / 1 thread: " + ratio("sinter 2 threads", "sinter 1 thread", "1.7"))
if mpi2:
    print("sinter 2 ranks / 1 thread: " + ratio("sinter 2 ranks", "sinter 1 thread", "1.8"))
side = [sum(json.load(open(os.path.join(tmp, "pair%s_%d.json" % (x, r))))["particle_steps_per_s"] for x in "AB") / one[0]
        for r, one in zip(range(1, reps + 1), runs["sinter 1 thread"])]
print("two 1-thread runs side by side / one alone: per repetition %s, %s (what the two cores gave this workload meanwhile)"
      % (" ".join("%.3f" % v for v in side), describe(side)))
if not skip:
    print("sinter 1 thread / LIGGGHTS 1 rank: " + ratio("sinter 1 thread", "LIGGGHTS 1 rank", "1.5"))
    print("sinter 2 threads / LIGGGHTS 1 rank: " + ratio("sinter 2 threads", "LIGGGHTS 1 rank", None))
    if mpi2:
        print("sinter 2 threads / LIGGGHTS 2 ranks: " + ratio("sinter 2 threads", "LIGGGHTS 2 ranks", None))
        print("sinter 2 ranks / LIGGGHTS 2 ranks: " + ratio("sinter 2 ranks", "LIGGGHTS 2 ranks", "1.5"))
    o1, l1 = runs["sinter 1 thread"][-1], runs["LIGGGHTS 1 rank"][-1]
    print("final punch height: sinter %.4f um vs LIGGGHTS %.4f um (%+.3f %%, target within 2 %%)" % (o1[1] * 1e6, l1[1] * 1e6, 100 * (o1[1] / l1[1] - 1)))
PY
