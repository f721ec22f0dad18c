"""Benchmark of the sections stage (issue 2), never a timed unit test.

    .venv/bin/python benchmarks/bench_sections.py [--quick]

* rocker-arm.obj (900 seeds) and fandisk.obj (900 seeds) from ../shared/data/meshes;
* generated meshes of about 10k, 50k and 200k faces (1000 seeds): time per section must grow
  with the section's length, not with the mesh size;
* in the same run, the same seeds sliced by the baseline (whole-mesh
  ``trimesh.intersections.mesh_plane`` at every iteration) on a subset of seeds: times, ratio,
  and agreement of the two answers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from baseline_slicer import WholeMeshSlicer  # noqa: E402

from freecad_pcs.engine import meshprep  # noqa: E402
from freecad_pcs.engine.samples import make_benchmark_mesh  # noqa: E402
from freecad_pcs.engine.sections import SectionParams, SlicingIndex, compute_sections  # noqa: E402
from freecad_pcs.engine.seeds import select_seeds  # noqa: E402

SHARED = os.path.join(os.path.dirname(os.path.dirname(HERE)), "shared", "data", "meshes")


def run(name, model, n_seeds, n_baseline):
    seeds = select_seeds(model, n_seeds, 0)
    params = SectionParams()
    t = time.perf_counter()
    index = SlicingIndex(model, params.cell_edges)
    t_index = time.perf_counter() - t
    t = time.perf_counter()
    secs = compute_sections(model, seeds, params, index=index)
    t_fast = time.perf_counter() - t
    # the same seeds (a subset) by the baseline and by the fast path, same run
    sub = seeds[:: max(1, len(seeds) // n_baseline)][:n_baseline]
    t = time.perf_counter()
    fast_sub = compute_sections(model, sub, params, index=index)
    t_fast_sub = time.perf_counter() - t
    t = time.perf_counter()
    base_sub = compute_sections(model, sub, params, index=WholeMeshSlicer(model))
    t_base_sub = time.perf_counter() - t
    agree = _agreement(fast_sub, base_sub)
    pts = np.mean([len(s.points) for s in secs])
    return {
        "mesh": name, "faces": model.n_faces, "seeds": len(seeds), "sections": len(secs),
        "index_s": t_index, "sections_s": t_fast, "ms_per_section": 1e3 * t_fast / len(secs),
        "mean_points": float(pts), "us_per_point": 1e6 * t_fast / len(secs) / pts,
        "baseline_seeds": len(sub), "fast_sub_s": t_fast_sub, "baseline_sub_s": t_base_sub,
        "ratio": t_base_sub / t_fast_sub, "agree": agree,
    }


def _agreement(a, b):
    """Share of seeds whose two sections have the same plane (1 degree) and closed flag."""
    bs = {s.seed_vertex: s for s in b}
    same = 0
    for s in a:
        o = bs.get(s.seed_vertex)
        if o is None:
            continue
        ang = np.degrees(np.arccos(min(1.0, abs(float(s.normal @ o.normal)))))
        same += ang < 1.0 and s.closed == o.closed
    return same / max(len(a), 1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller baseline subsets")
    args = ap.parse_args(argv)
    nb = 30 if args.quick else 100
    rows = []
    for fname in ("rocker-arm.obj", "fandisk.obj"):
        path = os.path.join(SHARED, fname)
        if os.path.exists(path):
            rows.append(run(fname, meshprep.load_mesh(path), 900, nb))
    for target in (10_000, 50_000, 200_000):
        mesh = make_benchmark_mesh(target)
        model = meshprep.from_trimesh(mesh)
        rows.append(run(f"box_cylinders {target // 1000}k", model, 1000, max(10, nb // 3)))
    hdr = ("| mesh | faces | seeds | sections | stage s | ms/section | points/section | "
           "us/point | baseline seeds | fast s | baseline s | ratio | same answer |")
    print(hdr)
    print("|" + "---|" * 13)
    for r in rows:
        print(f"| {r['mesh']} | {r['faces']} | {r['seeds']} | {r['sections']} | "
              f"{r['sections_s']:.2f} | {r['ms_per_section']:.2f} | {r['mean_points']:.0f} | "
              f"{r['us_per_point']:.1f} | {r['baseline_seeds']} | {r['fast_sub_s']:.2f} | "
              f"{r['baseline_sub_s']:.2f} | {r['ratio']:.1f}x | {100 * r['agree']:.0f}% |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
