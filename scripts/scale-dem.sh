#!/usr/bin/env bash
# DEM cost and memory against the sphere count (docs/mpi.md, "Scale on one rank"): the same
# flat compact at every N (a column about 6 diameters tall, the die radius growing as sqrt(N),
# so that settling and pressing reach the same state in the same number of steps), 6000
# settling steps under gravity (1e7 m/s², so that the column settles within them) and 3000
# servo-pressing steps towards 30 MPa, on one thread.
# Prints, per N: the stepping rate (particle-steps/s, from the run's own timer), the time per
# particle-step, the coordination at the end, the neighbour-list rebuilds and their share of the
# stepping time, and the peak resident memory per sphere (/usr/bin/time -v).
#
#   scripts/scale-dem.sh [N ...]          (default 1000 10000 100000 1000000)
# About 13 min for 10^6 spheres here. Needs /usr/bin/time (Debian: time).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
NS=("$@")
[ ${#NS[@]} -gt 0 ] || NS=(1000 10000 100000 1000000)
command -v /usr/bin/time >/dev/null || { echo "error: /usr/bin/time is missing (apt-get install time)" >&2; exit 2; }
(cd "$ROOT" && cargo build --release -p sinterscale-cli >&2)
S=$ROOT/target/release/sinter
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
echo "N,particle_steps_per_s,ns_per_particle_step,coordination,contacts,neighbour_rebuilds,neighbour_share,max_rss_mb,bytes_per_sphere,wall_s"
for n in "${NS[@]}"; do
  # r = 4 um spheres, insertion at solid fraction 0.25 in a column of height h = 6 d:
  # pi R^2 h 0.25 = n 4/3 pi r^3
  radius=$(python3 -c "import math; r=4e-6; h=6*2*r; print(f'{math.sqrt($n*4/3*r**3/(0.25*h)):.6e}')")
  cat >"$W/press-$n.toml" <<TOML
format_version = 1
title = "scale: $n spheres"
[material]
card = "NiAl"
[die]
radius_m = $radius
[particles]
count = $n
seed = 7
insertion_solid_fraction = 0.25
distribution = { kind = "normal", mean_m = 4e-6, std_m = 0.4e-6 }
[contact]
friction = 0.3
restitution = 0.5
[time]
mass_scale = 100.0
gravity_m_s2 = 1e7
skin_m = 1.6e-6
[settle]
steps = 6000
[press]
control = "servo"
pressure_pa = 30e6
kp = 3.0
v_max_m_s = 0.5
gap_m = 0.2e-6
steps = 3000
[output]
dir = "out-$n"
csv_every = 500
vtk_every = 0
TOML
  (cd "$W" && /usr/bin/time -v "$S" dem press "press-$n.toml" --threads 1 --json >"sum-$n.json" 2>"log-$n") || { tail -5 "$W/log-$n" >&2; exit 1; }
  python3 - "$n" "$W/sum-$n.json" "$W/log-$n" <<'PY'
import json, re, sys
n, s, log = int(sys.argv[1]), json.load(open(sys.argv[2])), open(sys.argv[3]).read()
rss_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", log).group(1))
rate = s["particle_steps_per_s"]
st = s["stage_times"]
share = st["neighbour_s"] / sum(v for v in st.values())
print(f"{n},{rate:.4g},{1e9 / rate:.1f},{s['coordination']:.3f},{s['contacts']},{s['neighbour_rebuilds']},{share:.3f},{rss_kb / 1024:.1f},{rss_kb * 1024 / n:.0f},{s['wall_s']:.1f}")
PY
done
