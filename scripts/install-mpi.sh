#!/usr/bin/env bash
# What `sinter`'s `mpi` feature needs to build and run (docs/mpi.md): an MPI library with its
# headers and launcher, and libclang (the `mpi` crate's bindgen). Installs Debian's Open MPI and
# libclang when they are missing; prints what it found. Exits non-zero when it cannot.
set -euo pipefail

have() {
    command -v mpicc >/dev/null && command -v mpirun >/dev/null \
        && ls /usr/lib/llvm-*/lib/libclang*.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1
}

if ! have; then
    command -v apt-get >/dev/null || { echo "install-mpi: no apt-get: install an MPI library (Open MPI or MPICH, with mpicc) and libclang yourself" >&2; exit 1; }
    sudo=""
    if [ "$(id -u)" != 0 ]; then
        command -v sudo >/dev/null || { echo "install-mpi: not root and no sudo: run as root, or install libopenmpi-dev openmpi-bin libclang-dev" >&2; exit 1; }
        sudo="sudo -n"
    fi
    pkgs="libopenmpi-dev openmpi-bin libclang-dev"
    # shellcheck disable=SC2086
    ($sudo apt-get install -y -qq --no-install-recommends $pkgs >/dev/null 2>&1) \
        || ($sudo apt-get update -qq && $sudo apt-get install -y -qq --no-install-recommends $pkgs >/dev/null)
    have || { echo "install-mpi: $pkgs installed, but mpicc, mpirun or libclang is still missing" >&2; exit 1; }
fi
echo "install-mpi: $(mpirun --version 2>&1 | head -1); $(command -v mpicc)" >&2
