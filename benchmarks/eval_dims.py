"""Recovered dimensions of the FreeCAD-made parts (issue 11): do the true round values appear?

    freecadcmd benchmarks/make_cad_parts.py ...   # first (PCS_PARTS_OUT=DIR, see its docstring)
    .venv/bin/python benchmarks/eval_dims.py DIR

For every part of DIR (``<kind>_<seed>.json`` beside its STL) the engine composes the model
and every true dimension of ``info["dims"]`` (lengths, widths, thicknesses, diameters; not
positions, counts or chamfers) is looked up among the model's values: Pad / Pocket lengths,
circle diameters, rectangle width / height, segment lengths, arc radii, each loop's overall
width and height, a hexagon's across-flats, a revolve profile's radii and heights. Prints how
many are within 0.5 % and how many equal the round value (after design-intent snapping).
"""
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import numpy as np  # noqa: E402
from freecad_pcs.engine import compose, meshprep  # noqa: E402
SKIP = {"n_holes", "z0", "corner_radius", "inner_fillet", "edge_size", "bore_chamfer", "boss_center", "bolt_circle_diameter"}
def flat(d, key=""):
    if isinstance(d, dict):
        for k, v in d.items():
            if k in SKIP: continue
            yield from flat(v, k)
    elif isinstance(d, list):
        if key in ("center", "corner"): return      # positions: measured separately
        for v in d: yield from flat(v, key)
    elif isinstance(d, (int, float)) and not isinstance(d, bool) and d and d > 0:
        yield key, float(d)
tot = rec = exact = 0; misses = []
for path in sorted(glob.glob(os.path.join(sys.argv[1], '*_[0-9].json'))):
    info = json.load(open(path))
    v, f = meshprep.load_mesh_arrays(path.replace('.json', '.stl'))
    v, f = compose.prepare_for_compose(v, f)
    m = compose.compose(v, f)
    vals = []
    for b in m['bodies']:
        for ft in b['features']:
            if ft['type'] == 'extrude': vals.append(ft['length'])
            for lp in ft['loops']:
                p = lp['primitive'] or {}
                q = np.array(lp['points2d'])
                vals += list(np.ptp(q, axis=0))  # a loop's overall width and height
                segs = p.get('segments', [])
                if len(segs) == 6 and all(sg['type'] == 'line' for sg in segs):
                    c = q.mean(axis=0)
                    ds = [abs(np.cross(np.array(sg['end']) - sg['start'], c - np.array(sg['start']))) / np.linalg.norm(np.array(sg['end']) - sg['start']) for sg in segs]
                    vals.append(2 * float(np.mean(ds)))  # across flats
                if p.get('type') == 'circle': vals.append(2 * p['radius'])
                for k in ('width', 'height'):
                    if isinstance(p.get(k), (int, float)): vals.append(p[k])
                for sg in p.get('segments', []):
                    a, c = np.array(sg['start']), np.array(sg['end'])
                    vals.append(float(np.linalg.norm(a - c)))
                    if sg['type'] == 'arc': vals.append(2 * sg['radius']); vals.append(sg['radius'])
                    # revolve profiles: radii are u coordinates, heights v
                    if ft['type'] == 'revolve': vals += [2 * abs(a[0]), abs(a[1])]
    vals = np.array(vals) if vals else np.zeros(1)
    for key, d in flat(info['dims']):
        tot += 1
        j = int(np.argmin(np.abs(vals - d)))
        err = abs(vals[j] - d) / d
        if err <= 0.005:
            rec += 1
            if abs(vals[j] - d) <= 1e-9 * max(d, 1e-300) * 1e3: exact += 1
        else:
            misses.append((path.split('/')[-1], key, d, float(vals[j])))
print(f"true dims {tot}, recovered within 0.5%: {rec} ({100*rec/tot:.0f}%), exactly the round value: {exact} ({100*exact/tot:.0f}%)")
for mm in misses[:40]: print('  miss', mm)
