#!/usr/bin/env python3
"""The cross-scale check of issue 17: a DEM die specimen hot-pressed with die-wall friction
against `sinter part` with the same die, friction, cycle and a DEM-derived moduli table; compares
the radial and axial relative-density profiles at the end of the cycle (docs/part.md §9.1).

    python3 scripts/cross_scale_profiles.py DEM_OUT MODULI_TABLE [--out DIR] [--json FILE]

DEM_OUT is the output directory of `sinter dem sinter` (summary.json and the density-profile-*.csv
it writes); MODULI_TABLE a moduli table (the RVE's, `sinter moduli
examples/moduli/nial-moduli-rve-die.toml`, or a chain's 05-moduli/moduli-table.csv). The part is
a cylinder of the die's radius and the column's height at the start of heating, filled at the DEM's
density there, pressed at the DEM's pressure through its temperature schedule, with Coulomb
friction on the die wall and the punches equal to the DEM's wall friction; the FEM mesh has 4
elements per DEM ring and per DEM slice, and its elements are binned by their centroids in
normalised coordinates (r/R, z/H), weighted by their volume 2π r A.

Two comparisons: the whole column (DEM bins from the axis to the die wall and from the bottom to
the punch), and the bulk (the DEM's `-bulk` profiles: the column less one mean diameter at every
wall, where a packing is looser against the flat wall, a layer a continuum does not have; the FEM
binned over the same fractions of its radius and height). Standard library only.
"""

import argparse
import csv
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def read_profile(path):
    lines = path.read_text().splitlines()[1:]
    return [tuple(float(x) for x in l.split(",")) for l in lines if l.strip()]


def vtu_cells(path):
    """(centroid r, centroid z, area, relative density) of each quad of an ASCII .vtu."""
    root = ET.parse(path).getroot()
    piece = root.find(".//Piece")
    arrays = {a.get("Name"): a for a in piece.iter("DataArray")}
    pts = [float(x) for x in piece.find("Points/DataArray").text.split()]
    pts = [(pts[3 * i], pts[3 * i + 1]) for i in range(len(pts) // 3)]
    conn = [int(x) for x in arrays["connectivity"].text.split()]
    rho = [float(x) for x in arrays["relative_density"].text.split()]
    out = []
    for e, d in enumerate(rho):
        q = [pts[i] for i in conn[4 * e : 4 * e + 4]]
        area = 0.5 * abs(sum(q[k][0] * q[(k + 1) % 4][1] - q[(k + 1) % 4][0] * q[k][1] for k in range(4)))
        out.append((sum(p[0] for p in q) / 4, sum(p[1] for p in q) / 4, area, d))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dem_out", type=Path)
    ap.add_argument("moduli_table", type=Path)
    ap.add_argument("--sinter", default="target/release/sinter")
    ap.add_argument("--wall-friction", type=float, default=0.3)
    ap.add_argument("--out", type=Path, default=None, help="the part run's directory (default DEM_OUT/part)")
    ap.add_argument("--elements-per-bin", type=int, default=4, help="FEM elements per DEM ring and per DEM slice (default 4)")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers to this JSON file")
    a = ap.parse_args()
    s = json.loads((a.dem_out / "summary.json").read_text())
    rows = list(csv.DictReader((a.dem_out / "sinter.csv").open()))
    rad, ax = read_profile(a.dem_out / "density-profile-radial.csv"), read_profile(a.dem_out / "density-profile-axial.csv")
    n_r, n_z = len(rad), len(ax)
    # the die radius the profiles were binned over (the ring edges), the column at the start of
    # heating, the schedule of the rows (start, each change of stage, end)
    height, rho0 = float(rows[0]["punch_height_m"]), float(rows[0]["relative_density"])
    final_h = float(rows[-1]["punch_height_m"])
    sched_pts = [rows[0]] + [r for p, r in zip(rows, rows[1:]) if r["stage"] != p["stage"]] + [rows[-1]]
    schedule = [(float(r["time_s"]), float(r["temperature_k"])) for r in sched_pts]
    pressure = float(rows[-1]["target_pressure_pa"])
    # the rings span the die at the end of the cycle (expanded with the compact by α ΔT, the NiAl
    # card's α = 15e-6 1/K); the part starts in the die at room temperature
    radius_end = 2 * rad[0][0] * n_r
    radius = radius_end / (1 + 15e-6 * (schedule[-1][1] - 293.0))
    out = a.out or (a.dem_out / "part")
    out.mkdir(parents=True, exist_ok=True)
    sched = ", ".join(f"[{t}, {T}]" for t, T in schedule)
    case = f"""# cross-scale check (scripts/cross_scale_profiles.py): the DEM specimen {a.dem_out}
[material]
model = "table"
table = "{a.moduli_table.resolve()}"
interpolation = "fit"
elasticity = "rigid"

[geometry]
shape = "cylinder"
radius_m = {radius}
height_m = {height}

[process]
kind = "die"
pressure_pa = {pressure}
temperature_schedule = [{sched}]
end_time_s = {schedule[-1][0]}
initial_relative_density = {rho0}
wall_friction = {a.wall_friction}

[mesh]
elements_radial = {a.elements_per_bin * n_r}
elements_axial = {a.elements_per_bin * n_z}

[output]
directory = "{out.resolve()}"
frames = 1
"""
    (out / "case.toml").write_text(case)
    r = subprocess.run([a.sinter, "part", str(out / "case.toml"), "--json"], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"sinter part failed: {r.stderr}")
    part = json.loads(r.stdout)
    last = sorted((out / "frames").glob("part_*.vtu"))[-1]
    cells = vtu_cells(last)
    R, H = part["outer_radius_m"], part["height_m"]
    print(f"DEM: {s['particles']} spheres, die radius {radius * 1e6:.1f} µm, column {height * 1e6:.1f} µm at the start of heating, ρ0 {rho0:.4f}, end ρ {s['relative_density_final']:.4f}")
    print(f"FEM: {part['elements']} elements, mean ρ {part['mean_relative_density']:.4f}, height {H * 1e6:.1f} µm (DEM {final_h * 1e6:.1f} µm)")
    summary = {"dem_relative_density_final": s["relative_density_final"], "fem_mean_relative_density": part["mean_relative_density"],
               "dem_height_m": final_h, "fem_height_m": H, "fem_elements": part["elements"]}
    # the whole column: bins from the axis to the die wall and from the bottom to the punch
    worst = compare("whole column", cells, R, H, rad, ax, (0.0, 1.0), (0.0, 1.0), radius_end, final_h)
    summary["largest_difference_whole_column"] = worst
    # the bulk: the DEM's column less one mean diameter at every wall (a packing against a flat
    # wall is looser within a diameter of it, a layer a continuum does not have); the FEM binned
    # over the same fractions of its own radius and height
    rb_path, ab_path = a.dem_out / "density-profile-radial-bulk.csv", a.dem_out / "density-profile-axial-bulk.csv"
    if rb_path.exists() and ab_path.exists():
        layer = s["wall_layer_m"]
        rb, ab = read_profile(rb_path), read_profile(ab_path)
        r_span = (0.0, (radius_end - layer) / radius_end)
        z_span = (layer / final_h, (final_h - layer) / final_h)
        print(f"bulk: the column less {layer * 1e6:.2f} µm (one mean diameter) at the die wall, the bottom and the punch")
        worst_b = compare("bulk", cells, R, H, rb, ab, r_span, z_span, radius_end, final_h)
        summary["largest_difference_bulk"] = worst_b
        summary["wall_layer_m"] = layer
    if a.json:
        a.json.write_text(json.dumps(summary, indent=2) + "\n")


def compare(name, cells, R, H, rad, ax, r_span, z_span, dem_radius, dem_height):
    """Bins the FEM's elements (centroid, volume 2π r A) in the DEM's rings and slices over the
    fractions r_span of the radius and z_span of the height, prints both profiles and returns the
    largest |FEM − DEM|."""
    n_r, n_z = len(rad), len(ax)
    ring = [[0.0, 0.0] for _ in range(n_r)]
    slab = [[0.0, 0.0] for _ in range(n_z)]
    for rc, zc, area, d in cells:
        x, y = rc / R, zc / H
        if not (r_span[0] <= x <= r_span[1] and z_span[0] <= y <= z_span[1]):
            continue
        w = 2 * math.pi * rc * area
        i = min(int((x - r_span[0]) / (r_span[1] - r_span[0]) * n_r), n_r - 1)
        k = min(int((y - z_span[0]) / (z_span[1] - z_span[0]) * n_z), n_z - 1)
        ring[i][0] += w * d
        ring[i][1] += w
        slab[k][0] += w * d
        slab[k][1] += w
    worst = 0.0
    print(f"{name}, radial: r/R  DEM  FEM  diff")
    for (x, dem), (sw, w) in zip(rad, ring):
        fem = sw / w
        worst = max(worst, abs(fem - dem))
        print(f"  {x / dem_radius:.3f}  {dem:.4f}  {fem:.4f}  {fem - dem:+.4f}")
    print(f"{name}, axial: z/H  DEM  FEM  diff")
    for (x, dem), (sw, w) in zip(ax, slab):
        fem = sw / w
        worst = max(worst, abs(fem - dem))
        print(f"  {x / dem_height:.3f}  {dem:.4f}  {fem:.4f}  {fem - dem:+.4f}")
    print(f"{name}: largest |FEM - DEM| {worst:.4f} (issue 17 asks < 0.03)")
    return worst


if __name__ == "__main__":
    main()
