#!/usr/bin/env bash
# The periodic cell cut into slabs (docs/mpi.md, "A periodic cell decomposed"): the one-run RVE
# study CONFIG by `sinter moduli` on one process and under `mpirun -np 2 … --decompose`, one
# thread per process, interleaved, in fresh output directories. Prints each run's cycle wall time
# (the run's summary.json cycle_wall_s: cold loading and thermal cycle, without the packing,
# which every rank makes alike) and the elapsed time, the medians, the median of the
# per-repetition speed-ups, and each run's density at the end of the hold.
#
#   scripts/bench-rve.sh [REPS] [CONFIG]
# Defaults: 3 repetitions of examples/mpi/moduli-rve-4000-die.toml (4000 spheres, the die path
# at 30 MPa, the paper's cycle; about 2 min on one core). Needs Open MPI and libclang
# (scripts/install-mpi.sh); builds sinter --features mpi.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
REPS=${1:-3}
CONFIG=${2:-$ROOT/examples/mpi/moduli-rve-4000-die.toml}
[[ $REPS =~ ^[1-9][0-9]*$ ]] || { echo "REPS: expected a positive integer, got '$REPS'" >&2; exit 2; }
[ -f "$CONFIG" ] || { echo "error: $CONFIG: no such config" >&2; exit 2; }
CONFIG=$(cd "$(dirname "$CONFIG")" && pwd)/$(basename "$CONFIG")
# shellcheck source=scripts/mpi-bench-env.sh
source "$ROOT/scripts/mpi-bench-env.sh"

# run MODE REP: the study; prints "cycle_wall_s elapsed_s density_end_of_hold" of its one run
run() {
  local mode=$1 rep=$2 d="$W/$1-$2" t0 t1
  mkdir -p "$d"
  t0=$(date +%s.%N)
  if [ "$mode" = serial ]; then (cd "$d" && RAYON_NUM_THREADS=1 "$S" moduli "$CONFIG" --out out --json >study.json 2>log)
  else (cd "$d" && RAYON_NUM_THREADS=1 "${MPIRUN[@]}" "$S" moduli "$CONFIG" --out out --json --decompose >study.json 2>log); fi
  t1=$(date +%s.%N)
  python3 - "$d/out" "$t0" "$t1" <<'PY'
import glob, json, sys
[f] = glob.glob(sys.argv[1] + "/*/summary.json")
v = json.load(open(f))
print(f"{v['cycle_wall_s']:.2f} {float(sys.argv[3]) - float(sys.argv[2]):.2f} {v['density_end_of_hold']:.6f}")
PY
}

ser=(); par=()
for rep in $(seq 1 "$REPS"); do
  ser+=("$(run serial "$rep")")
  par+=("$(run mpi2 "$rep")")
  echo "rep $rep: one rank ${ser[-1]}; 2 ranks ${par[-1]} (cycle_wall_s elapsed_s density_end_of_hold)" >&2
done
summarise "cycle wall" "elapsed" "density at the end of the hold" "$(printf '%s;' "${ser[@]}")" "$(printf '%s;' "${par[@]}")"
