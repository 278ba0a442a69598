#!/usr/bin/env bash
# Distributed sweeps (docs/mpi.md): a study on one process against the same study under
# `mpirun -np 2`, both 1 thread per process, interleaved, fresh output directories each time.
# Prints the wall times, their medians and the median of the per-repetition speed-ups, and checks
# that each 2-rank study wrote the serial study's files (cmp).
#
#   scripts/bench-sweeps.sh [REPS]        (default 3; about 1.5 min per repetition)
# Studies: examples/mpi/md-study.toml, the tiny [100-110] MD study at 4 temperatures (4 ps NVT
# each; needs the NiAl potential under $SINTERSCALE_SHARED), and examples/mpi/moduli-rve.toml,
# the 300-sphere RVE moduli study (5 runs). Needs Open MPI and libclang (scripts/install-mpi.sh);
# builds sinter --features mpi.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=${SINTERSCALE_SHARED:-$ROOT/../shared}
POT=$SHARED/potentials/Mishin-Ni-Al-2009.eam.alloy
REPS=${1:-3}
[[ $REPS =~ ^[1-9][0-9]*$ ]] || { echo "REPS: expected a positive integer, got '$REPS'" >&2; exit 2; }
[ -f "$POT" ] || { echo "error: $POT is missing (set SINTERSCALE_SHARED)" >&2; exit 2; }
export SINTERSCALE_SHARED=$SHARED
# shellcheck source=scripts/mpi-bench-env.sh
source "$ROOT/scripts/mpi-bench-env.sh"

# run NAME MODE REP: one study in a fresh directory; prints the wall seconds
run() {
  local name=$1 mode=$2 rep=$3 d="$W/$1-$2-$3" t0 t1
  mkdir -p "$d"
  if [ "$name" = md ]; then
    sed 's|^output = .*|output = "study"|' "$ROOT/examples/mpi/md-study.toml" >"$d/study.toml"
    args=(md diffusion study.toml --threads 1)
  else
    args=(moduli "$ROOT/examples/mpi/moduli-rve.toml" --out out)
  fi
  t0=$(date +%s.%N)
  if [ "$mode" = serial ]; then (cd "$d" && "$S" "${args[@]}" >/dev/null 2>"$d/log")
  else (cd "$d" && "${MPIRUN[@]}" "$S" "${args[@]}" >/dev/null 2>"$d/log"); fi
  t1=$(date +%s.%N)
  python3 -c "print(f'{$t1 - $t0:.2f}')"
}

for name in md rve; do
  ser=(); par=()
  for rep in $(seq 1 "$REPS"); do
    ser+=("$(run $name serial "$rep")")
    par+=("$(run $name mpi2 "$rep")")
    out=study; [ $name = rve ] && out=out
    for f in $(cd "$W/$name-serial-$rep/$out" && ls ./*.csv); do
      cmp -s "$W/$name-serial-$rep/$out/$f" "$W/$name-mpi2-$rep/$out/$f" || { echo "error: $name rep $rep: $f differs" >&2; exit 1; }
    done
    echo "$name rep $rep: serial ${ser[-1]} s, 2 ranks ${par[-1]} s (files identical)" >&2
  done
  python3 - "$name" "${ser[*]}" "${par[*]}" <<'PY'
import statistics as st, sys
name, s, p = sys.argv[1], [float(x) for x in sys.argv[2].split()], [float(x) for x in sys.argv[3].split()]
print(f"{name}: serial median {st.median(s):.2f} s, 2 ranks median {st.median(p):.2f} s, "
      f"speed-up median {st.median([a / b for a, b in zip(s, p)]):.2f} (per repetition: "
      + ", ".join(f"{a / b:.2f}" for a, b in zip(s, p)) + ")")
PY
done
