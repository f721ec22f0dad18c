"""Benchmark of the sections stage (issues 2 and 10), never a timed unit test.

    .venv/bin/python benchmarks/bench_sections.py [--quick] [--no-2m] [--only NAME ...]

* rocker-arm.obj and fandisk.obj (900 seeds) from ../shared/data/meshes;
* generated box_cylinders meshes of about 20k, 200k and 2M faces;
* per mesh, in the same run: the stage with the batched lock-step iteration (the default,
  :func:`~freecad_pcs.engine.sections.iterate_planes`) and with the seed-by-seed loop
  (``batched=False``, the previous code path) on the same seeds, their CPU-time ratio and how
  many sections agree;
* the cost of one PCS against one naive whole-mesh slice (``trimesh.intersections.mesh_plane``
  of the same mesh through random seed planes, median of 15): the issue-10 target is <= 1;
* on a subset of seeds, the whole-mesh baseline slicer
  (:class:`baseline_slicer.WholeMeshSlicer`, every iteration slices the whole mesh) and the
  share of seeds whose two answers agree.

Times are CPU seconds of this process (``time.process_time``), which other work on the shared
2-core machine disturbs less than wall time; BLAS is limited to one thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import trimesh  # noqa: E402
from baseline_slicer import WholeMeshSlicer  # noqa: E402

from freecad_pcs.engine import meshprep  # noqa: E402
from freecad_pcs.engine.samples import make_benchmark_mesh  # noqa: E402
from freecad_pcs.engine.sections import SectionParams, SlicingIndex, compute_sections  # noqa: E402
from freecad_pcs.engine.seeds import select_seeds  # noqa: E402

SHARED = os.path.join(os.path.dirname(os.path.dirname(HERE)), "shared", "data", "meshes")


def naive_slice_time(model, seeds, n=15, random_state=0) -> float:
    """Median CPU time of one ``trimesh.intersections.mesh_plane`` of the whole mesh."""
    mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
    rng = np.random.default_rng(random_state)
    ts = []
    for s in rng.choice(seeds, size=min(n, len(seeds)), replace=False):
        nrm = rng.normal(size=3)
        nrm /= np.linalg.norm(nrm)
        t = time.process_time()
        trimesh.intersections.mesh_plane(mesh, nrm, model.vertices[s])
        ts.append(time.process_time() - t)
    return float(np.median(ts))


def run(name, model, n_seeds, n_baseline, per_seed=True):
    seeds = select_seeds(model, n_seeds, 0)
    params = SectionParams()
    t = time.process_time()
    index = SlicingIndex(model, params.cell_edges)
    index.batch_grid()
    t_index = time.process_time() - t
    t = time.process_time()
    secs = compute_sections(model, seeds, params, index=index)
    t_fast = time.process_time() - t
    naive = naive_slice_time(model, seeds)
    row = {"mesh": name, "faces": model.n_faces, "seeds": len(seeds), "sections": len(secs),
           "index_s": t_index, "sections_s": t_fast, "ms_per_section": 1e3 * t_fast / len(secs),
           "naive_ms": 1e3 * naive, "pcs_per_naive": t_fast / len(secs) / naive,
           "mean_points": float(np.mean([len(s.points) for s in secs]))}
    # what the user waits for: wall time with one process and with two (forked workers,
    # the command line's default); the naive slice is one process's CPU time
    t = time.perf_counter()
    compute_sections(model, seeds, params, index=index)
    row["wall1_s"] = time.perf_counter() - t
    t = time.perf_counter()
    two = compute_sections(model, seeds, params, index=index, workers=2)
    row["wall2_s"] = time.perf_counter() - t
    row["wall2_per_naive"] = row["wall2_s"] / len(secs) / naive
    row["same_with_2"] = _agreement(secs, two)
    if per_seed:
        t = time.process_time()
        old = compute_sections(model, seeds, params, index=index, batched=False)
        row["per_seed_s"] = time.process_time() - t
        row["speedup"] = row["per_seed_s"] / t_fast
        row["same_as_per_seed"] = _agreement(secs, old)
    if n_baseline:
        sub = seeds[:: max(1, len(seeds) // n_baseline)][:n_baseline]
        fast_sub = compute_sections(model, sub, params, index=index)
        base_sub = compute_sections(model, sub, params, index=WholeMeshSlicer(model))
        row["baseline_seeds"] = len(sub)
        row["same_as_baseline"] = _agreement(fast_sub, base_sub)
    return row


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


def _fmt(r, key, f="{:.2f}", scale=1.0):
    return f.format(r[key] * scale) if key in r else "-"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer seeds and baseline seeds")
    ap.add_argument("--no-2m", action="store_true", help="skip the 2M-face mesh")
    ap.add_argument("--only", nargs="*", help="case names to run (substrings, e.g. 2000k)")
    args = ap.parse_args(argv)
    nb = 10 if args.quick else 30
    ns = 300 if args.quick else 900
    cases = []
    for fname in ("rocker-arm.obj", "fandisk.obj"):
        path = os.path.join(SHARED, fname)
        if os.path.exists(path):
            cases.append((fname, lambda p=path: meshprep.load_mesh(p), ns, nb, True))
    for target, seeds, base, per_seed in ((20_000, ns, nb, True), (200_000, ns, nb // 3, True),
                                          (2_000_000, 200, 0, True)):
        if target > 1e6 and args.no_2m:
            continue
        cases.append((f"box_cylinders {target // 1000}k",
                      lambda t=target: meshprep.from_trimesh(make_benchmark_mesh(t)),
                      seeds, base, per_seed))
    hdr = ("| mesh | faces | seeds | sections | stage s | ms/PCS | naive slice ms | "
           "PCS / naive slice | points/PCS | seed-by-seed s | speedup | same as seed-by-seed | "
           "same as whole-mesh baseline | wall s, 1 / 2 processes | "
           "PCS / naive slice, 2 processes (wall) |")
    print(hdr)
    print("|" + "---|" * 15, flush=True)
    if args.only:
        cases = [c for c in cases if any(o in c[0] for o in args.only)]
    for name, make, seeds, base, per_seed in cases:
        model = make()
        r = run(name, model, seeds, base, per_seed)
        print(f"| {r['mesh']} | {r['faces']} | {r['seeds']} | {r['sections']} | "
              f"{r['sections_s']:.2f} | {r['ms_per_section']:.2f} | {r['naive_ms']:.2f} | "
              f"{r['pcs_per_naive']:.2f} | {r['mean_points']:.0f} | {_fmt(r, 'per_seed_s')} | "
              f"{_fmt(r, 'speedup', '{:.2f}x')} | {_fmt(r, 'same_as_per_seed', '{:.0f}%', 100)} | "
              f"{_fmt(r, 'same_as_baseline', '{:.0f}%', 100)} | "
              f"{r['wall1_s']:.2f} / {r['wall2_s']:.2f} | {r['wall2_per_naive']:.2f} |",
              flush=True)
        del model
    return 0


if __name__ == "__main__":
    sys.exit(main())
