"""How much of a real part comes back: ``reconstruct`` on real meshes, figures per part.

    .venv/bin/python benchmarks/eval_real.py [--out DIR] [--parts DIR] [--only NAME ...]
                                             [--features body|part|sets]

* every mesh of ``../shared/data/meshes/real/`` plus ``rocker-arm.obj`` and ``fandisk.obj``;
* with ``--parts DIR``: also the FreeCAD-made parts of ``benchmarks/make_cad_parts.py``
  (``DIR/index.json``), whose exact solids are the ground truth;
* each is reconstructed end to end (``python -m freecad_pcs reconstruct``: freecadcmd start,
  engine, build, save, agreement), its report and a picture (mesh with the unexplained regions
  red, above the built part) written to ``--out`` (default ``out/eval-real``);
* prints one Markdown table: features built, solids, volumetric IoU with the mesh (measured
  on the built FreeCAD solid, not the engine's estimate), for a FreeCAD-made part also the IoU
  with its exact solid (``truth_iou.py``: the mesh's chords sit inside curved faces, so only
  this one says whether the designed part came back), two-sided RMS deviation in % of the
  box diagonal, unexplained share of the mesh surface, sketches fully constrained, seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, REPO)

SHARED = os.path.join(os.path.dirname(REPO), "shared", "data", "meshes")


def meshes(parts_dir=None):
    real = os.path.join(SHARED, "real")
    out = [(n, os.path.join(real, n)) for n in sorted(os.listdir(real))
           if n.lower().endswith((".stl", ".obj", ".ply", ".off"))] if os.path.isdir(real) else []
    out += [(n, os.path.join(SHARED, n)) for n in ("rocker-arm.obj", "fandisk.obj")
            if os.path.exists(os.path.join(SHARED, n))]
    if parts_dir:
        with open(os.path.join(parts_dir, "index.json"), encoding="utf-8") as fh:
            index = json.load(fh)
        entries = index["parts"] if isinstance(index, dict) and "parts" in index else index
        for e in entries:
            stl = e["stl"] if os.path.isabs(e["stl"]) else os.path.join(parts_dir, e["stl"])
            out.append((os.path.basename(stl), stl))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(REPO, "out", "eval-real"))
    ap.add_argument("--parts", help="folder of make_cad_parts.py output (index.json)")
    ap.add_argument("--only", nargs="*", help="names to run (substrings)")
    ap.add_argument("--features", default="body", choices=("body", "part", "sets"))
    ap.add_argument("--seeds", type=int, default=500)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    from freecad_pcs import headless

    rows = []
    for name, path in meshes(args.parts):
        if args.only and not any(s in name for s in args.only):
            continue
        stem = os.path.splitext(name)[0]
        report = os.path.join(args.out, stem + ".json")
        t = time.perf_counter()
        code = headless.run_reconstruct(path, os.path.join(args.out, stem + ".FCStd"),
                                        report=report, seeds=args.seeds,
                                        features=args.features,
                                        compare_png=os.path.join(args.out, stem + ".png"))
        seconds = time.perf_counter() - t
        rep = {}
        if code == 0 and os.path.exists(report):
            with open(report, encoding="utf-8") as fh:
                rep = json.load(fh)
        rows.append((name, code, rep, seconds))
        sys.stdout.flush()
    truth = truth_ious(rows, args.out)
    print()
    print("| part | features | solids | IoU | IoU vs exact solid | "
          "RMS mesh->model / model->mesh (% diag) | "
          "unexplained | sketches fully constrained | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    ious = []
    exact = []
    for name, code, rep, seconds in rows:
        if code != 0:
            print(f"| {name} | exit {code} | | | | | | | {seconds:.1f} |")
            continue
        t_iou = truth.get(name)
        if t_iou is not None:
            exact.append(t_iou)
        ag = rep.get("agreement") or {}
        feats = rep.get("features") or []
        links = [f for f in feats if f.get("ok") and f.get("type") == "link"]
        feats = [f for f in feats if f.get("type") != "link"]
        ok = [f for f in feats if f.get("ok")]
        fc = sum(1 for f in ok if f.get("fully_constrained"))
        solids = (rep.get("part") or {}).get("solids", 0)
        iou = ag.get("iou")
        if iou is not None:
            ious.append(iou)
        m2p, p2m = ag.get("mesh_to_model") or {}, ag.get("model_to_mesh") or {}
        dev = (f"{m2p.get('rms_pct', float('nan')):.2f} / {p2m.get('rms_pct', float('nan')):.2f}"
               if m2p else "")
        more = f" + {len(links)} links" if links else ""
        print(f"| {name} | {len(ok)} of {len(feats)}{more} | {solids} | "
              f"{iou if iou is None else f'{iou:.3f}'} | "
              f"{'' if t_iou is None else f'{t_iou:.3f}'} | {dev} | "
              f"{100 * ag.get('unexplained_share', 1.0):.1f}% | {fc}/{len(ok)} | "
              f"{seconds:.1f} |")
    if ious:
        print(f"\nmean IoU {sum(ious) / len(ious):.3f} over {len(ious)} parts "
              f"({len(rows) - len(ious)} without a part)")
    if exact:
        print(f"mean IoU vs the exact solids {sum(exact) / len(exact):.3f} over {len(exact)} "
              "FreeCAD-made parts")
    return 0


def truth_ious(rows, out_dir) -> dict:
    """``{name: IoU of the built part against its exact solid}`` for the parts with a
    ``.brep`` beside their STL (``make_cad_parts.py``), by ``truth_iou.py`` in freecadcmd."""
    import subprocess
    import tempfile

    from freecad_pcs.cad.env import find_freecadcmd

    pairs = []
    for name, code, rep, _ in rows:
        fcstd = os.path.join(out_dir, os.path.splitext(name)[0] + ".FCStd")
        src = rep.get("mesh") if isinstance(rep.get("mesh"), str) else ""
        brep = os.path.splitext(src)[0] + ".brep"
        if code == 0 and os.path.exists(fcstd) and os.path.exists(brep):
            pairs.append([name, fcstd, brep])
    exe = find_freecadcmd()
    if not pairs or exe is None:
        return {}
    with tempfile.TemporaryDirectory() as tmp:
        job, result = os.path.join(tmp, "job.json"), os.path.join(tmp, "out.json")
        with open(job, "w", encoding="utf-8") as fh:
            json.dump({"pairs": pairs, "out": result}, fh)
        site = [p for p in sys.path if p.endswith("site-packages") and ".venv" in p]
        env = dict(os.environ, PCS_TRUTH_JOB=job, HOME=tmp, MPLBACKEND="Agg",
                   PYTHONPATH=os.pathsep.join([REPO] + site))
        try:
            done = subprocess.run([exe, os.path.join(HERE, "truth_iou.py"), "-M", REPO],
                                  env=env, capture_output=True, text=True,
                                  timeout=60 * len(pairs))
            err = done.stderr
        except (subprocess.TimeoutExpired, OSError) as exc:  # the parts written so far count
            err = str(exc)
        if not os.path.exists(result):
            print(f"truth_iou.py gave no result: {err[-500:]}", file=sys.stderr)
            return {}
        with open(result, encoding="utf-8") as fh:
            return json.load(fh)


if __name__ == "__main__":
    sys.exit(main())
