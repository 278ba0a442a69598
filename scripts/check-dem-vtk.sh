#!/usr/bin/env bash
# Opt-in check that our DEM frames open in real clients: VTK (vtkXMLPolyDataReader, what ParaView
# uses) and OVITO (its Python module, the same readers as OVITO desktop).
#   scripts/check-dem-vtk.sh OUT_DIR [VENV]
# OUT_DIR holds particles.pvd and particles_*.vtp from `sinter dem press`; VENV (default
# /tmp/sinterscale-vtk-venv) gets `pip install vtk ovito` on first use (about 1 GB).
set -euo pipefail
OUT=${1:?usage: check-dem-vtk.sh OUT_DIR [VENV]}
VENV=${2:-/tmp/sinterscale-vtk-venv}
[ -f "$OUT/particles.pvd" ] || { echo "error: $OUT/particles.pvd not found (run sinter dem press first)" >&2; exit 2; }
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q vtk ovito
fi
"$VENV/bin/python" - "$OUT" <<'PY'
import glob, sys
import vtk
from vtk.util.numpy_support import vtk_to_numpy
out = sys.argv[1]
files = sorted(glob.glob(out + "/particles_*.vtp"))
r = vtk.vtkXMLPolyDataReader(); r.SetFileName(files[-1]); r.Update(); d = r.GetOutput()
names = [d.GetPointData().GetArray(k).GetName() for k in range(d.GetPointData().GetNumberOfArrays())]
print("VTK %s: %d frames, last %d points, %d verts, arrays %s" % (vtk.vtkVersion.GetVTKVersion(), len(files), d.GetNumberOfPoints(), d.GetNumberOfVerts(), names))
assert d.GetNumberOfPoints() == d.GetNumberOfVerts() > 0
from ovito.io import import_file
import ovito
p = import_file(out + "/particles.pvd")
dd = p.compute(p.source.num_frames - 1)
print("OVITO %s: %d frames, last %d particles, properties %s" % (ovito.version_string, p.source.num_frames, dd.particles.count, list(dd.particles.keys())))
assert dd.particles.count == d.GetNumberOfPoints() and p.source.num_frames == len(files)
print("ok")
PY
