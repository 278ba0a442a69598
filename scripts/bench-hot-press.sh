#!/usr/bin/env bash
# The hot pressing cut into slabs (docs/mpi.md): `sinter dem sinter CONFIG` on one process and
# under `mpirun -np 2`, one thread per process, interleaved, in fresh output directories. Prints
# each run's stepping wall time (the summary's wall_s) and elapsed time, the medians, the median
# of the per-repetition speed-ups, and each run's final relative density.
#
#   scripts/bench-hot-press.sh [REPS] [CONFIG]
# Defaults: 3 repetitions of examples/dem/sinter-paper-30mpa.toml (1,751 spheres, the paper's
# 30 MPa cycle; about 20 s on one core). Needs Open MPI and libclang (scripts/install-mpi.sh);
# builds sinter --features mpi.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
REPS=${1:-3}
CONFIG=${2:-$ROOT/examples/dem/sinter-paper-30mpa.toml}
[[ $REPS =~ ^[1-9][0-9]*$ ]] || { echo "REPS: expected a positive integer, got '$REPS'" >&2; exit 2; }
[ -f "$CONFIG" ] || { echo "error: $CONFIG: no such config" >&2; exit 2; }
CONFIG=$(cd "$(dirname "$CONFIG")" && pwd)/$(basename "$CONFIG")
# shellcheck source=scripts/mpi-bench-env.sh
source "$ROOT/scripts/mpi-bench-env.sh"

# run MODE REP: one hot pressing; prints "wall_s elapsed_s final_density"
run() {
  local mode=$1 rep=$2 d="$W/$1-$2" t0 t1
  mkdir -p "$d"
  t0=$(date +%s.%N)
  if [ "$mode" = serial ]; then "$S" dem sinter "$CONFIG" --threads 1 --out "$d/out" --json >"$d/summary.json" 2>"$d/log"
  else "${MPIRUN[@]}" "$S" dem sinter "$CONFIG" --threads 1 --out "$d/out" --json >"$d/summary.json" 2>"$d/log"; fi
  t1=$(date +%s.%N)
  python3 -c "import json; v = json.load(open('$d/summary.json')); print(f\"{v['wall_s']:.2f} {$t1 - $t0:.2f} {v['relative_density_final']:.6f}\")"
}

ser=(); par=()
for rep in $(seq 1 "$REPS"); do
  ser+=("$(run serial "$rep")")
  par+=("$(run mpi2 "$rep")")
  echo "rep $rep: one rank ${ser[-1]}; 2 ranks ${par[-1]} (wall_s elapsed_s final_density)" >&2
done
summarise "stepping wall" "elapsed" "final relative density" "$(printf '%s;' "${ser[@]}")" "$(printf '%s;' "${par[@]}")"
