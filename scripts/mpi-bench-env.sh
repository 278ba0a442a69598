# Sourced by the MPI benchmarks (scripts/bench-sweeps.sh, scripts/bench-hot-press.sh) with ROOT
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
