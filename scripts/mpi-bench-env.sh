# Sourced by the MPI benchmarks (scripts/bench-sweeps.sh, bench-hot-press.sh, bench-rve.sh) with ROOT
# set: builds sinter with the mpi feature and sets S (the binary), MPIRUN (a 2-rank launcher,
# --oversubscribe under Open MPI, whose root runs are allowed) and W (a scratch directory removed
# at exit).
(cd "$ROOT" && cargo build --release -p sinterscale-cli --features mpi >&2)
S=$ROOT/target/release/sinter
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
MPIRUN=(mpirun -np 2)
mpirun --version 2>&1 | grep -q "Open MPI" && MPIRUN=(mpirun --oversubscribe -np 2)
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT

# summarise NAME0 NAME1 NAME2 ONE TWO: for interleaved runs on one rank (ONE) and on 2 ranks (TWO),
# each "a b c;" per repetition, the medians of columns a (NAME0) and b (NAME1), the median of the
# per-repetition speed-ups, and every run's column c (NAME2).
summarise() {
  python3 - "$@" <<'PY'
import statistics as st, sys
names = sys.argv[1:4]
rows = lambda a: [[float(x) for x in r.split()] for r in a.split(';') if r.strip()]
s, p = rows(sys.argv[4]), rows(sys.argv[5])
for k in (0, 1):
    a, b = [r[k] for r in s], [r[k] for r in p]
    ratios = [x / y for x, y in zip(a, b)]
    print(f"{names[k]}: one rank median {st.median(a):.2f} s, 2 ranks median {st.median(b):.2f} s, speed-up median "
          f"{st.median(ratios):.2f} (per repetition: " + ", ".join(f"{r:.2f}" for r in ratios) + ")")
print(f"{names[2]}: one rank " + ", ".join(f"{r[2]:.6f}" for r in s) + "; 2 ranks " + ", ".join(f"{r[2]:.6f}" for r in p))
PY
}
