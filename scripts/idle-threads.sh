#!/usr/bin/env bash
# How long each worker thread of one sinter run slept (had no work) and waited to be scheduled,
# from the kernel's scheduler events (`perf sched record`): the time two threads lose that no
# timer inside the program sees. The wall-clock ratios of short runs on a shared machine move by
# ±30 % with the other tenants; these sums, for two builds alternated, told apart a change to how
# the work is shared out where an A/B of wall times could not (docs/md.md, "Blocks one at a
# time"). They move with the host's speed too: compare only runs alternated in one sitting.
#   scripts/idle-threads.sh SINTER ARGS...
# e.g.
#   scripts/idle-threads.sh target/release/sinter md run "$PWD/examples/md/bench-nial-16k.toml" --threads 2 --json
# Prints, per thread of the run (the main one included) that ran for more than 100 ms:
# sched-ins (times it was put on a core), sleep (ms off the cores, waiting for work), delay (ms
# between its wake-up and its running), run (ms on a core); then the sleep over the run's wall
# time.
# Needs perf (Debian: apt-get install -y linux-perf) and the right to record scheduler events
# (root, or kernel.perf_event_paranoid <= -1).
set -euo pipefail
[ $# -ge 2 ] || { sed -n 2,16p "$0" >&2; exit 2; }
command -v perf >/dev/null || { echo "error: perf not found (apt-get install -y linux-perf)" >&2; exit 2; }
# a path, or a name on the PATH
found=$(command -v "$1") || { echo "error: $1: no such program (give the path of a sinter binary)" >&2; exit 2; }
bin=$(realpath "$found"); shift
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t0=$(date +%s.%N)
(cd "$tmp" && perf sched record -o "$tmp/sched.data" "$bin" "$@" > "$tmp/out.txt" 2> "$tmp/err.txt") || {
  echo "error: the run failed; its last lines:" >&2; tail -5 "$tmp/err.txt" >&2; exit 1; }
t1=$(date +%s.%N)
# the scheduler records every task of the machine: the run's own are those of its command name
# (the kernel keeps 15 characters of it)
comm=$(basename "$bin" | cut -c1-15)
perf sched timehist -i "$tmp/sched.data" 2>/dev/null | awk -v wall="$(echo "$t1 - $t0" | bc -l)" -v comm="$comm" '
  # timehist columns: time, cpu, task[tid] or task[tid/pid], wait (sleep) time, scheduling delay, run time
  index($3, comm "[") == 1 { n[$3]++; w[$3] += $4; d[$3] += $5; r[$3] += $6 }
  END {
    for (k in n) if (r[k] > 100) {
      printf "%-34s sched-ins %5d  sleep %8.1f ms  delay %6.1f ms  run %8.1f ms\n", k, n[k], w[k], d[k], r[k]
      s += w[k]
    }
    printf "threads asleep: %.1f ms in all, %.1f %% of the %.2f s run (perf included)\n", s, 100 * s / (1000 * wall), wall
  }'
