#!/usr/bin/env bash
# The melting point of the NiAl potential by solid-liquid coexistence (issue 18), on LAMMPS:
#   scripts/melting-point.sh [T1 T2 ...]      (default 1800 1900 2000 2100 K; env JOBS=2, SEED=1,
#                                             OUT=runs/melting, SUMMARY_ONLY=1 to reread the logs)
# Runs scripts/lammps/in.melting-coexistence at each T (JOBS at a time; installs LAMMPS with
# $SINTERSCALE_SHARED/tools/install-lammps.sh when it is not there) and prints, per T, the
# potential energy per atom at the start and end of the 50 ps coexistence and its drift over the
# last 40 ps: > 0 the crystal melts (T above the melting point), < 0 the liquid crystallises.
set -euo pipefail
cd "$(dirname "$0")/.."
shared=${SINTERSCALE_SHARED:-$(cd .. && pwd)/shared}
pot=$shared/potentials/Mishin-Ni-Al-2009.eam.alloy
[ -f "$pot" ] || { echo "melting-point.sh: $pot not found (set SINTERSCALE_SHARED)" >&2; exit 1; }
prefix=${XDG_DATA_HOME:-$HOME/.local/share}/sinterscale/peers
lmp=${SINTERSCALE_LAMMPS:-$prefix/bin/lmp-peer}
[ -x "$lmp" ] || bash "$shared/tools/install-lammps.sh" "$prefix"
temps=${*:-1800 1900 2000 2100}
out=${OUT:-runs/melting}
mkdir -p "$out"
run_one() {
  "$lmp" -var pot "$pot" -var T "$1" -var seed "${SEED:-1}" -in scripts/lammps/in.melting-coexistence \
    -log "$out/T$1.log" -screen none
}
export -f run_one; export lmp pot out
# SUMMARY_ONLY=1: only read the logs of earlier runs
[ -n "${SUMMARY_ONLY:-}" ] || printf '%s\n' $temps | xargs -P "${JOBS:-2}" -I{} bash -c 'run_one {}'
echo "T_K  pe_start_eV_atom  pe_end_eV_atom  drift_eV_atom_per_ps(last 40 ps)  lx ly lz (end, A)"
for t in $temps; do
  # the last thermo block (the coexistence run, every 250 steps = 0.5 ps)
  awk -v T="$t" '
    /^ *Step/ {blk++; n=0; next}
    /^Loop time/ {next}
    blk==4 && NF==7 && $1 ~ /^[0-9]+$/ {n++; s[n]=$1*0.002; e[n]=$3/4096; lx=$4; ly=$5; lz=$6}
    END {
      sx=0; sy=0; sxx=0; sxy=0; m=0
      for (i=1;i<=n;i++) if (s[i] >= 10) {m++; sx+=s[i]; sy+=e[i]; sxx+=s[i]*s[i]; sxy+=s[i]*e[i]}
      slope=(m*sxy-sx*sy)/(m*sxx-sx*sx)
      printf "%s  %.5f  %.5f  %+.2e  %.3f %.3f %.3f\n", T, e[1], e[n], slope, lx, ly, lz
    }' "$out/T$t.log"
done
