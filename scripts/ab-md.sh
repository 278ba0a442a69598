#!/usr/bin/env bash
# Two builds of `sinter` side by side: runs the same command with each, alternately, REPS times,
# each run in a fresh directory, and prints every wall time (and the MD rate when the command
# prints a JSON summary with `atom_steps_per_s`), the medians and the median of the per-pair
# ratios B/A. For old/new comparisons of one change on a shared machine, where single runs move by
# ±30 % with the other tenants' load.
#   scripts/ab-md.sh OLD_SINTER NEW_SINTER REPS -- ARGS...
# e.g. (build the old commit into another target directory first):
#   scripts/ab-md.sh /tmp/old/target/release/sinter target/release/sinter 5 -- \
#       md run "$PWD/examples/md/bench-cu-32k.toml" --threads 1 --json
# Paths in ARGS must be absolute (each run starts in its own empty directory). A command that
# writes next to its config and reuses what is there (`md diffusion`) needs a fresh config and
# output per run instead: this script does not give it one.
set -euo pipefail
[ $# -ge 5 ] && [ "$4" = "--" ] || { sed -n 2,13p "$0" >&2; exit 2; }
a=$(realpath "$1"); b=$(realpath "$2"); reps=$3; shift 4
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
median() { sort -g | awk '{v[NR]=$1} END {printf "%.6f\n", (NR%2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}'; }
one() { # BIN LABEL REP ARGS... -> "wall rate" (rate "-" without a JSON rate)
  local bin=$1 label=$2 d="$tmp/$2-$3" t0 t1 out rate
  shift 3
  mkdir -p "$d"
  t0=$(date +%s.%N)
  out=$(cd "$d" && "$bin" "$@" 2>/dev/null) || { echo "$label: the command failed" >&2; exit 1; }
  t1=$(date +%s.%N)
  rate=$(python3 -c 'import json,sys
try: print(round(json.loads(sys.stdin.read())["atom_steps_per_s"]))
except Exception: print("-")' <<<"$out")
  echo "$(echo "$t1 - $t0" | bc -l) $rate"
}
args=("$@")
walls_a=(); walls_b=(); rates_a=(); rates_b=(); ratios=()
for r in $(seq "$reps"); do
  read -r wa ra < <(one "$a" A "$r" "${args[@]}")
  read -r wb rb < <(one "$b" B "$r" "${args[@]}")
  printf "rep %d: A %.2f s %s   B %.2f s %s\n" "$r" "$wa" "$ra" "$wb" "$rb"
  walls_a+=("$wa"); walls_b+=("$wb"); rates_a+=("$ra"); rates_b+=("$rb")
  if [ "$ra" != "-" ]; then ratios+=("$(echo "$rb/$ra" | bc -l)"); else ratios+=("$(echo "$wa/$wb" | bc -l)"); fi
done
printf "A %s\nB %s\n" "$a" "$b"
printf "median wall: A %.2f s, B %.2f s\n" "$(printf '%s\n' "${walls_a[@]}" | median)" "$(printf '%s\n' "${walls_b[@]}" | median)"
if [ "${rates_a[0]}" != "-" ]; then
  printf "median atom-steps/s: A %.0f, B %.0f\n" "$(printf '%s\n' "${rates_a[@]}" | median)" "$(printf '%s\n' "${rates_b[@]}" | median)"
  what="B/A (rates)"
else
  what="A/B (wall times, B faster when above 1)"
fi
echo "the per-pair ratios $what: $(python3 "$(dirname "$0")/median_interval.py" "${ratios[@]}")"
