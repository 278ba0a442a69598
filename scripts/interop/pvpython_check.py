# pvpython scripts/interop/pvpython_check.py RUN_DIR: open every .pvd under RUN_DIR with ParaView's reader and
# list its time steps, point and cell counts and arrays (docs/outputs.md, issue 20).
import sys, glob, os
from paraview.simple import PVDReader
root = sys.argv[1]
for pvd in sorted(glob.glob(os.path.join(root, "**", "*.pvd"), recursive=True)):
    r = PVDReader(FileName=pvd)
    r.UpdatePipelineInformation()
    ts = list(r.TimestepValues) if hasattr(r.TimestepValues, "__len__") else [r.TimestepValues]
    r.UpdatePipeline(ts[-1] if ts else 0)
    di = r.GetDataInformation()
    pa = [r.PointData.GetArray(i).GetName() for i in range(len(r.PointData))]
    ca = [r.CellData.GetArray(i).GetName() for i in range(len(r.CellData))]
    print(f"{os.path.relpath(pvd, root)}: {len(ts)} steps [{ts[0] if ts else None} .. {ts[-1] if ts else None}], {di.GetNumberOfPoints()} points, {di.GetNumberOfCells()} cells, point arrays {pa}, cell arrays {ca}")
