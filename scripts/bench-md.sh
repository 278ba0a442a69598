#!/usr/bin/env bash
# Side-by-side speed of sinterscale's MD engine and LAMMPS on the same cases, in one invocation.
#   scripts/bench-md.sh [REPS]        (default 3 repetitions; env CASES="nial cu", THREADS="1 2",
#                                     OMP=0 to skip LAMMPS's OpenMP runs, SIDE=0 to skip two of
#                                     our single-thread runs side by side)
# Installs LAMMPS with $SINTERSCALE_SHARED/tools/install-lammps.sh when it is not there yet.
# Prints every run's atom-steps/s, the medians, and the ratios to LAMMPS (plain and -sf opt); from
# 5 repetitions on, an interval for the median of the per-repetition ratios (median_interval.py).
set -euo pipefail
cd "$(dirname "$0")/.."
reps=${1:-3}
shared=${SINTERSCALE_SHARED:-$(cd .. && pwd)/shared}
export SINTERSCALE_SHARED=$shared
prefix=${XDG_DATA_HOME:-$HOME/.local/share}/sinterscale/peers
lmp=$prefix/bin/lmp-peer
[ -x "$lmp" ] || bash "$shared/tools/install-lammps.sh" "$prefix"
cargo build --release -q -p sinterscale-cli
sinter=target/release/sinter
cases=${CASES:-"nial cu"}
threads=${THREADS:-"1 2"}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
median() { sort -g | awk '{a[NR]=$1} END {printf "%.6f\n", (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
lammps_rate() { # input potential natoms steps [extra args]
  local out; out=$("$lmp" -var pot "$2" -in "$1" -log none "${@:5}")
  awk -v n="$3" -v s="$4" '/^Loop time of/ {printf "%.0f\n", n*s/$4}' <<<"$out"
}
ours_rate() { # config threads [a directory under $tmp to run in]
  local d="$tmp/${3:-.}"
  mkdir -p "$d"
  (cd "$d" && "$OLDPWD/$sinter" md run "$OLDPWD/$1" --threads "$2" --json 2>/dev/null) |
    python3 -c 'import json,sys; print(round(json.load(sys.stdin)["atom_steps_per_s"]))'
}
echo "machine: $(nproc) cores, $(uname -m); load average: $(cut -d' ' -f1-3 /proc/loadavg)"
for c in $cases; do
  case $c in
    nial) cfg=examples/md/bench-nial-16k.toml; in=scripts/lammps/in.bench-nial-16k; pot=$shared/potentials/Mishin-Ni-Al-2009.eam.alloy; n=16000; s=200 ;;
    cu) cfg=examples/md/bench-cu-32k.toml; in=scripts/lammps/in.bench-cu-32k; pot=$shared/potentials/Cu_u3.eam; n=32000; s=100 ;;
    *) echo "unknown case $c" >&2; exit 2 ;;
  esac
  declare -A rates=()
  for r in $(seq "$reps"); do
    # interleave the codes so that a change of machine load hits all of them alike
    x=$(lammps_rate "$in" "$pot" $n $s); rates[lammps]+="$x "; echo "$c rep $r lammps        $x atom-steps/s"
    x=$(lammps_rate "$in" "$pot" $n $s -sf opt); rates[opt]+="$x "; echo "$c rep $r lammps-sf-opt $x atom-steps/s"
    if [ "${OMP:-1}" != 0 ]; then
      # LAMMPS's own threading (OPENMP package) on this machine at this moment: what 2 threads
      # can give here, beside our 2-thread ratio
      o1=$(lammps_rate "$in" "$pot" $n $s -sf omp -pk omp 1); rates[omp1]+="$o1 "
      o2=$(lammps_rate "$in" "$pot" $n $s -sf omp -pk omp 2); rates[omp2]+="$o2 "
      rates[omppair]+="$(echo "$o2/$o1" | bc -l) "
      echo "$c rep $r lammps-sf-omp-1t $o1 atom-steps/s; 2t $o2 atom-steps/s"
    fi
    first=""
    for t in $threads; do
      x=$(ours_rate "$cfg" "$t"); rates[ours$t]+="$x "; echo "$c rep $r sinterscale-${t}t $x atom-steps/s"
      [ -z "$first" ] && first=$x
      rates[pair$t]+="$(echo "$x/$first" | bc -l) "
    done
    if [ "${SIDE:-1}" != 0 ]; then
      # what the two cores give two independent single-thread runs at this moment, over one
      # run alone (this repetition's first): the host's share of the 2-thread ratio (two
      # processes hold two working sets in the shared L3 where two threads hold one, so it is
      # a guide, not a bound)
      ours_rate "$cfg" 1 side-a > "$tmp/side-a.rate" & ours_rate "$cfg" 1 side-b > "$tmp/side-b.rate"
      wait
      sa=$(cat "$tmp/side-a.rate"); sb=$(cat "$tmp/side-b.rate")
      rates[side]+="$(echo "($sa+$sb)/$first" | bc -l) "
      echo "$c rep $r sinterscale-1t twice side by side: $sa + $sb atom-steps/s"
    fi
  done
  ml=$(tr ' ' '\n' <<<"${rates[lammps]}" | grep . | median)
  mo=$(tr ' ' '\n' <<<"${rates[opt]}" | grep . | median)
  echo "== $c ($n atoms, $s steps): medians of $reps runs"
  printf "   %-18s %10.0f atom-steps/s\n" "lammps eam" "$ml" "lammps -sf opt" "$mo"
  m1=""
  for t in $threads; do
    m=$(tr ' ' '\n' <<<"${rates[ours$t]}" | grep . | median)
    [ -z "$m1" ] && m1=$m
    printf "   %-18s %10.0f atom-steps/s   x%.3f vs lammps, x%.3f vs opt, x%.3f vs our first thread count\n" \
      "sinterscale ${t}t" "$m" "$(echo "$m/$ml" | bc -l)" "$(echo "$m/$mo" | bc -l)" "$(echo "$m/$m1" | bc -l)"
  done
  for t in $threads; do
    # against the first thread count itself the ratio is 1
    if [ "$t" = "${threads%% *}" ]; then continue; fi
    printf "   %-18s per-repetition ratios to our first thread count (%s): %s\n" "sinterscale ${t}t" \
      "$(for v in ${rates[pair$t]}; do printf "%.3f " "$v"; done)" "$(python3 scripts/median_interval.py ${rates[pair$t]})"
  done
  if [ "${SIDE:-1}" != 0 ]; then
    printf "   %-18s two 1-thread runs side by side over one alone (%s): %s\n" "sinterscale" \
      "$(for v in ${rates[side]}; do printf "%.3f " "$v"; done)" "$(python3 scripts/median_interval.py ${rates[side]})"
  fi
  if [ "${OMP:-1}" != 0 ]; then
    o1=$(tr ' ' '\n' <<<"${rates[omp1]}" | grep . | median)
    o2=$(tr ' ' '\n' <<<"${rates[omp2]}" | grep . | median)
    printf "   %-18s %10.0f atom-steps/s (1 thread), %.0f (2 threads): x%.3f; median of the per-repetition ratios x%.3f\n" \
      "lammps -sf omp" "$o1" "$o2" "$(echo "$o2/$o1" | bc -l)" "$(tr ' ' '\n' <<<"${rates[omppair]}" | grep . | median)"
  fi
  unset rates
done
