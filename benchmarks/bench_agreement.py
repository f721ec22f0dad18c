"""Benchmark of the agreement measure (issue 10: <= 1 s at 100k faces), never a timed unit test.

    .venv/bin/python benchmarks/bench_agreement.py [--sizes 20000,100000,400000] [--repeat 3]
                                                  [--baseline REV | --no-baseline]
                                                  [--mesh PATH ...]

``occupancy.agreement(mesh, model)``: the volumetric IoU on a grid of about 1M cells, the
distances both ways, the unexplained share and faces. Meshes: the rocker arm
(../shared/data/meshes/rocker-arm.obj, 20,088 faces) grown to each size (midpoint
subdivision while it stays under the size, then a 1-to-3 centroid split of as many faces as
needed: closed, no T-junctions); the model is the same mesh moved outward along the vertex
normals by 0.2 % of its box diagonal at one end to 0.8 % at the other (so part of the mesh is
beyond the 0.5 % tolerance and the unexplained faces are not empty), with as many faces as the
mesh: the worst case for the model's side.

Per size, in the same run: the current ``agreement`` and the previous implementation (the
package as it was at ``--baseline``, commit b360641 by default, taken from git history with
``git archive`` and imported beside the current one), the best of ``--repeat`` runs of each
(CPU seconds of this process, BLAS on one thread), their ratio and the largest difference of
the figures. A reference slice (one ``trimesh.intersections.mesh_plane`` of the mesh) is timed
too, so runs on a loaded machine can be compared.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import atexit  # noqa: E402
import contextlib  # noqa: E402
import importlib  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, REPO)

import trimesh  # noqa: E402

from freecad_pcs.engine import occupancy  # noqa: E402

SHARED = os.path.join(os.path.dirname(os.path.dirname(HERE)), "shared", "data", "meshes")


class OldPackage:
    """``freecad_pcs`` as it was at git revision ``rev``, importable beside the current one.

    The tree is extracted to a temporary folder and imported with the package's modules
    swapped in ``sys.modules``; :meth:`active` swaps them in again around each call, so the
    old functions' imports inside their bodies find the old modules too.
    """

    def __init__(self, rev: str):
        self.tmp = tempfile.mkdtemp(prefix="pcs-baseline-")
        atexit.register(shutil.rmtree, self.tmp, True)
        data = subprocess.run(["git", "-C", REPO, "archive", rev, "freecad_pcs"],
                              check=True, capture_output=True).stdout
        tar = os.path.join(self.tmp, "tree.tar")
        with open(tar, "wb") as fh:
            fh.write(data)
        with tarfile.open(tar) as tf:
            tf.extractall(self.tmp)
        self.modules: dict = {}
        with self.active():
            self.occupancy = importlib.import_module("freecad_pcs.engine.occupancy")
            importlib.import_module("freecad_pcs.engine.meshprep")
            importlib.import_module("freecad_pcs.engine.compose")

    @contextlib.contextmanager
    def active(self):
        current = {k: v for k, v in sys.modules.items()
                   if k == "freecad_pcs" or k.startswith("freecad_pcs.")}
        for k in current:
            del sys.modules[k]
        sys.modules.update(self.modules)
        sys.path.insert(0, self.tmp)
        try:
            yield
        finally:
            sys.path.remove(self.tmp)
            self.modules = {k: v for k, v in sys.modules.items()
                            if k == "freecad_pcs" or k.startswith("freecad_pcs.")}
            for k in self.modules:
                del sys.modules[k]
            sys.modules.update(current)

    def agreement(self, *args):
        with self.active():
            return self.occupancy.agreement(*args)


def grow(mesh: trimesh.Trimesh, n_faces: int, seed: int = 0) -> trimesh.Trimesh:
    """``mesh`` with about ``n_faces`` faces: midpoint subdivision (x4) while it stays below,
    then the centroid split (one face -> three) of randomly chosen faces for the rest."""
    m = mesh
    while 4 * len(m.faces) <= n_faces:
        m = m.subdivide()
    k = max(0, min((n_faces - len(m.faces)) // 2, len(m.faces)))
    if k == 0:
        return m
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    sel = np.random.RandomState(seed).choice(len(f), k, replace=False)
    keep = np.ones(len(f), dtype=bool)
    keep[sel] = False
    c = len(v) + np.arange(k)
    a, b, d = f[sel].T
    faces = np.concatenate([f[keep], np.stack([a, b, c], 1), np.stack([b, d, c], 1),
                            np.stack([d, a, c], 1)])
    return trimesh.Trimesh(np.vstack([v, v[f[sel]].mean(axis=1)]), faces, process=False)


def offset_copy(mesh: trimesh.Trimesh, share: float = 0.002) -> trimesh.Trimesh:
    """The mesh moved outward along its vertex normals by ``share`` of its box diagonal at
    one end, four times that at the other (x), so part of it is beyond the tolerance."""
    m = mesh.copy()
    x = m.vertices[:, 0]
    s = np.clip((x - x.min()) / max(np.ptp(x), 1e-300), 0, 1)
    m.vertices = m.vertices + (share * m.scale * (1 + 3 * s))[:, None] * m.vertex_normals
    return m


def cpu(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t)
    return best, out


def difference(r, s) -> float:
    """Largest relative difference of the scalar figures (distances over the tolerance)."""
    diffs = [abs(r["iou"] - s["iou"]), abs(r["unexplained_share"] - s["unexplained_share"])]
    for side in ("mesh_to_model", "model_to_mesh"):
        for key in ("rms", "max"):
            diffs.append(abs(r[side][key] - s[side][key]) / r["tolerance"])
    faces = set(r["unexplained_faces"]) ^ set(s["unexplained_faces"])
    diffs.append(len(faces) / max(len(r["unexplained_faces"]), 1))
    return float(max(diffs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="20000,100000,400000")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default="b360641",
                    help="git revision of the previous implementation (b360641)")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--mesh", nargs="*", default=[],
                    help="further meshes, each against its offset copy")
    args = ap.parse_args(argv)
    old = None if args.no_baseline else OldPackage(args.baseline)
    rocker = trimesh.load(os.path.join(SHARED, "rocker-arm.obj"), force="mesh")
    cases = [(f"rocker-arm grown to {int(n) // 1000}k", grow(rocker, int(n)))
             for n in args.sizes.split(",")]
    cases += [(os.path.basename(p), trimesh.load(p, force="mesh")) for p in args.mesh]
    print("| mesh | faces | slice ms | agreement s | agreement / slice | baseline s | "
          "speedup | largest difference | IoU | mesh->model RMS % | unexplained |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, mesh in cases:
        model = offset_copy(mesh)
        v, f, mv, mf = mesh.vertices, mesh.faces, model.vertices, model.faces
        origin = mesh.vertices[0]
        t_slice, _ = cpu(lambda: trimesh.intersections.mesh_plane(mesh, [0.3, 0.5, 0.81],
                                                                  origin), args.repeat)
        t_new, r = cpu(lambda: occupancy.agreement(v, f, mv, mf), args.repeat)
        if old is None:
            t_old, diff = float("nan"), float("nan")
        else:
            t_old, s = cpu(lambda: old.agreement(v, f, mv, mf), args.repeat)
            diff = difference(r, s)
        print(f"| {name} | {len(f)} | {1000 * t_slice:.1f} | {t_new:.3f} | {t_new / t_slice:.0f} | "
              f"{t_old:.3f} | {t_old / t_new:.2f}x | {diff:.1e} | {r['iou']:.4f} | "
              f"{r['mesh_to_model']['rms_pct']:.3f} | {len(r['unexplained_faces'])} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
