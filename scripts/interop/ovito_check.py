# python scripts/interop/ovito_check.py FILE...: import each file with OVITO (pip install ovito) and list the
# particle properties it mapped and the type names (docs/outputs.md, issue 20).
import sys
from ovito.io import import_file
for path in sys.argv[1:]:
    p = import_file(path)
    d = p.compute(p.source.num_frames - 1)
    props = list(d.particles.keys())
    types = [t.name for t in d.particles.particle_types.types] if "Particle Type" in props else []
    print(f"{path}: {p.source.num_frames} frames, {d.particles.count} particles, properties {props}, type names {types}")
