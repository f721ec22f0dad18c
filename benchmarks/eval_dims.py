"""Recovered dimensions of the FreeCAD-made parts (issue 11): do the true round values appear?

    freecadcmd benchmarks/make_cad_parts.py ...   # first (PCS_PARTS_OUT=DIR, see its docstring)
    .venv/bin/python benchmarks/eval_dims.py DIR [--engine]

For every part of DIR (``<kind>_<seed>.json`` beside its STL) the engine composes the model
and every true dimension of ``info["dims"]`` (lengths, widths, thicknesses, diameters; not
positions, counts or chamfers) is looked up among the model's values: Pad / Pocket lengths,
circle diameters, rectangle width / height, segment lengths, arc radii, each loop's overall
width and height, a hexagon's across-flats, a revolve profile's radii and heights, a
Revolution's angle, the distance of a revolved or helical circle's centre from its axis (an
elbow's bend radius, a spring's coil radius: the sketch's ``CenterX``), a loft's sections'
overall widths and heights and the distance between its end sections' planes (a wing's
span, where they are parallel). Prints how
many are within 0.5 % and how many equal the round value (after design-intent snapping).

``--engine`` runs the whole engine (sections and sets first, as ``reconstruct`` does) instead
of the compose stage alone, so the sets' features count too: a pipe's path (its lines'
lengths, its arcs' radii), a helix's pitch and height, a circle's radius as well as its
diameter.
"""

import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from freecad_pcs.engine import compose, meshprep  # noqa: E402

SKIP = {"n_holes", "z0", "corner_radius", "inner_fillet", "edge_size", "bore_chamfer",
        "boss_center", "bolt_circle_diameter",
        "turns", "taper", "sweep"}  # a spring's count of turns, a wing's ratio and tip offset


def true_dims(d, key=""):
    """``(name, value)`` of every positive size in a part's ``dims`` (positions left out)."""
    if isinstance(d, dict):
        for k, v in d.items():
            if k not in SKIP:
                yield from true_dims(v, k)
    elif isinstance(d, list):
        if key not in ("center", "corner"):
            for v in d:
                yield from true_dims(v, key)
    elif isinstance(d, (int, float)) and not isinstance(d, bool) and d > 0:
        yield key, float(d)


def model_values(model) -> tuple[np.ndarray, np.ndarray]:
    """Every size a designer could read off the model's features and sketches, and apart
    every angle (a Revolution's, matched only against true angles)."""
    vals, angles = [], []
    for b in model["bodies"]:
        for ft in b["features"]:
            if ft["type"] == "extrude":
                vals.append(ft["length"])
            for lp in ft["loops"]:
                p = lp["primitive"] or {}
                q = np.array(lp["points2d"])
                vals += list(np.ptp(q, axis=0))  # the loop's overall width and height
                if p.get("type") == "circle":
                    vals += [2 * p["radius"], p["radius"]]
                for k in ("width", "height"):
                    if isinstance(p.get(k), (int, float)):
                        vals.append(p[k])
                segs = p.get("segments", [])
                if len(segs) == 6 and all(sg["type"] == "line" for sg in segs):
                    c = q.mean(axis=0)
                    dist = []
                    for sg in segs:
                        a, e = np.array(sg["start"]), np.array(sg["end"])
                        dist.append(abs(np.cross(e - a, c - a)) / np.linalg.norm(e - a))
                    vals.append(2 * float(np.mean(dist)))  # a hexagon's across-flats
                for sg in segs:
                    a, e = np.array(sg["start"]), np.array(sg["end"])
                    vals.append(float(np.linalg.norm(a - e)))
                    if sg["type"] == "arc":
                        vals += [2 * sg["radius"], sg["radius"]]
                    if ft["type"] == "revolve":  # (r, z): radii and heights
                        vals += [2 * abs(a[0]), abs(a[1])]
                if p.get("type") == "circle" and ft["type"] in ("revolve", "helix"):
                    # the circle's centre from the axis (the sketch's V axis): an elbow's bend
                    # radius, a spring's coil radius (the sketch's CenterX distance)
                    vals.append(abs(float(p["center2d"][0])))
            if ft["type"] == "loft":
                # each further section's overall width and height, and the distance between
                # the first and last sections' planes where they are parallel (a wing's span)
                for sec in ft.get("sections") or []:
                    for lp in sec["loops"]:
                        vals += list(np.ptp(np.array(lp["points2d"]), axis=0))
                secs = [ft["plane"]] + [sec["plane"] for sec in ft.get("sections") or []]
                n0, n1 = np.asarray(secs[0]["normal"]), np.asarray(secs[-1]["normal"])
                if len(secs) > 1 and abs(float(n0 @ n1)) > 1 - 1e-9:
                    vals.append(abs(float((np.asarray(secs[-1]["origin"])
                                           - np.asarray(secs[0]["origin"])) @ n0)))
            if ft["type"] == "helix":
                vals += [ft["pitch"], ft["height"]]
            if ft["type"] == "revolve":
                angles.append(float(ft.get("angle", 360.0)))  # the Revolution's Angle
            for sg in (ft.get("path_sketch") or {}).get("segments", []):
                if sg["type"] == "arc":
                    vals.append(sg["radius"])
                else:
                    vals.append(float(np.linalg.norm(np.subtract(sg["end"], sg["start"]))))
    return (np.array(vals) if vals else np.zeros(1),
            np.array(angles) if angles else np.zeros(1))


def main(folder: str, engine: bool = False) -> int:
    total = recovered = exact = 0
    misses = []
    for path in sorted(glob.glob(os.path.join(folder, "*_[0-9].json"))):
        with open(path, encoding="utf-8") as fh:
            info = json.load(fh)
        if engine:
            from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

            res, _ = analyze_mesh(path[:-5] + ".stl", AnalysisParams(
                workers=AnalysisParams.command_line_workers()))
            vals, angles = model_values(res.model)
        else:
            v, f = meshprep.load_mesh_arrays(path[:-5] + ".stl")
            v, f = compose.prepare_for_compose(v, f)
            vals, angles = model_values(compose.compose(v, f))
        for key, d in true_dims(info["dims"]):
            total += 1
            pool = angles if key == "angle" else vals
            j = int(np.argmin(np.abs(pool - d)))
            if abs(pool[j] - d) <= 0.005 * d:
                recovered += 1
                exact += int(abs(pool[j] - d) <= 1e-6 * d)
            else:
                misses.append((os.path.basename(path), key, d, float(pool[j])))
    if not total:
        print(f"no parts in {folder}")
        return 1
    print(f"true dims {total}, recovered within 0.5%: {recovered} ({100 * recovered / total:.0f}%)"
          f", exactly the round value: {exact} ({100 * exact / total:.0f}%)")
    for m in misses:
        print("  miss", m)
    return 0


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    sys.exit(main(args[0] if args else "cadparts", engine="--engine" in sys.argv[1:]))
