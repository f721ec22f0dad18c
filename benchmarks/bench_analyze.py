"""Benchmark of the whole engine (issues 3 and 10), never a timed unit test.

    .venv/bin/python benchmarks/bench_analyze.py
    .venv/bin/python benchmarks/bench_analyze.py --stages [--root DIR] [MESH ...]

``--stages`` prints one markdown row per mesh with the time of every engine stage (the
per-stage breakdown of issue 10; default meshes: rocker-arm.obj, fandisk.obj and two parts of
``real/``); ``--root DIR`` runs the engine of another checkout (e.g. an export of the previous
commit) so that before and after are measured in the same run.

1. ``analyze`` on rocker-arm.obj with 900 seeds, end to end, each stage's time
   (the paper: 1242 s for 889 PCS on a 21,804-vertex rocker arm, its Table 3);
2. similarity + outliers + embedding + clustering for about 2,000 sections (box_cylinders at
   200k faces with 2,100 seeds; the rocker arm with 2,100 seeds), time per stage and peak
   memory (tracemalloc + max RSS); and the rocker arm with 5,200 seeds, whose ~2,000 *distinct*
   sections are the back half's real work (copies of one section are grouped first).
"""

from __future__ import annotations

import os
import resource
import sys
import time
import tracemalloc

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if "--root" in sys.argv:  # the engine of another checkout (before/after in one run)
    sys.path.insert(0, os.path.abspath(sys.argv[sys.argv.index("--root") + 1]))
else:
    sys.path.insert(0, os.path.dirname(HERE))
SHARED = os.path.join(os.path.dirname(os.path.dirname(HERE)), "shared", "data", "meshes")

from freecad_pcs.engine import meshprep  # noqa: E402
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh  # noqa: E402
from freecad_pcs.engine.samples import make_benchmark_mesh  # noqa: E402
from freecad_pcs.engine.sections import compute_sections  # noqa: E402
from freecad_pcs.engine.seeds import select_seeds  # noqa: E402


def whole(path, seeds=900):
    t = time.perf_counter()
    res, _ = analyze_mesh(path, AnalysisParams(n_seeds=seeds))
    total = time.perf_counter() - t
    tim = res.timings
    print(f"analyze {os.path.basename(path)} ({seeds} seeds): {total:.2f} s end to end, "
          f"{len(res.sections)} sections, {len(res.sets)} sets")
    print("  " + ", ".join(f"{k} {v:.2f}" for k, v in tim.items()))
    return total, res


def back_half(n_target=2000, path=None, label="box_cylinders 200k faces"):
    """The stages after the sections, on ~n_target sections, with peak memory.

    ``path``: a mesh file instead of the generated box_cylinders part; ``n_target`` is then the
    number of seeds (to reach a given number of *distinct* sections on a real scan).
    """
    if path is None:
        model = meshprep.from_trimesh(make_benchmark_mesh(200_000))
        seeds = select_seeds(model, int(n_target * 1.05), 0)
    else:
        model = meshprep.load_mesh(path)
        seeds = select_seeds(model, n_target, 0)
    secs = compute_sections(model, seeds)
    print(f"{label}: {len(seeds)} seeds")
    # feed the sections straight in: analyze_mesh on a model skips nothing else, so time the
    # stages through its own clock with a MeshModel input and read the per-stage timings
    tracemalloc.start()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    res = _after_sections(model, secs)
    dt = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    stages = {k: res.timings[k] for k in ("similarity", "outliers", "embedding", "clustering")}
    print(f"back half on {len(secs)} sections: {sum(stages.values()):.2f} s "
          f"(similarity {stages['similarity']:.2f}, outliers {stages['outliers']:.2f}, "
          f"embedding {stages['embedding']:.2f}, clustering {stages['clustering']:.2f}); "
          f"sweeps {res.timings['sweeps']:.2f} s; wall {dt:.2f} s; "
          f"peak traced {peak / 2**20:.0f} MiB, max RSS {rss1 / 1024:.0f} MiB "
          f"(before {rss0 / 1024:.0f} MiB); {len(res.sets)} sets; "
          f"{res.summary.get('distinct_sections')} distinct sections went to the embedding "
          f"and clustering")


def _after_sections(model, secs):
    from freecad_pcs.engine import pipeline

    orig = pipeline.compute_sections
    pipeline.compute_sections = lambda *a, **k: secs
    try:
        res, _ = pipeline.analyze_mesh(model, AnalysisParams(n_seeds=len(secs)))
    finally:
        pipeline.compute_sections = orig
    return res


STAGE_MESHES = ("rocker-arm.obj", "fandisk.obj", "real/busted.STL", "real/1002_tray_bottom.STL")


def stages(paths, seeds=900, label=""):
    """One markdown row per mesh: faces, every stage's CPU seconds, CPU and wall totals.

    Stage CPU times come from the progress callback (the CPU clock read whenever a new stage
    starts): on the shared machine the wall clock of a stage mostly measures the other work.
    """
    from freecad_pcs.engine.pipeline import STAGES

    print("| engine | mesh | faces (working) | " + " | ".join(STAGES)
          + " | engine CPU s | engine wall s |")
    print("|" + "---|" * (len(STAGES) + 5), flush=True)
    for p in paths:
        path = p if os.path.isabs(p) else os.path.join(SHARED, p)
        marks = []

        def progress(stage, _frac, _msg):
            if not marks or marks[-1][0] != stage:
                marks.append((stage, time.process_time()))

        c = time.process_time()
        res, model = analyze_mesh(path, AnalysisParams(n_seeds=seeds), progress=progress)
        marks.append(("end", time.process_time()))
        cpu = {a[0]: b[1] - a[1] for a, b in zip(marks[:-1], marks[1:])}
        print(f"| {label} | {os.path.basename(path)} | {model.n_faces} | "
              + " | ".join(f"{cpu.get(s, 0.0):.2f}" for s in STAGES)
              + f" | {marks[-1][1] - c:.2f} | {res.timings['total']:.2f} |", flush=True)


def main():
    if "--stages" in sys.argv:
        args = [a for a in sys.argv[1:] if a not in ("--stages", "--root")]
        if "--root" in sys.argv:
            args.remove(sys.argv[sys.argv.index("--root") + 1])
        label = "root " + sys.argv[sys.argv.index("--root") + 1] if "--root" in sys.argv \
            else "this checkout"
        stages(args or STAGE_MESHES, label=label)
        return 0
    path = os.path.join(SHARED, "rocker-arm.obj")
    if os.path.exists(path):
        whole(path)
    back_half()
    if os.path.exists(path):
        # the back half's cost grows with the *distinct* sections (copies are grouped first):
        # ~2,000 seeds on the rocker give ~1,000 distinct ones, ~5,000 seeds about 2,000
        back_half(2100, path, "rocker-arm.obj")
        back_half(5200, path, "rocker-arm.obj")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
