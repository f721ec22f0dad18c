"""Runs every engine stage in order, with progress, cancel and per-stage timings.

    load -> curvature -> seeds -> sections -> similarity -> outliers -> embedding -> clustering
    -> sweeps -> compose

Returns one :class:`~freecad_pcs.engine.resultio.PcsResult`.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from freecad_pcs.engine import meshprep
from freecad_pcs.engine.compose import ComposeParams
from freecad_pcs.engine.resultio import PcsResult
from freecad_pcs.engine.sections import SectionParams, compute_sections
from freecad_pcs.engine.seeds import select_seeds
from freecad_pcs.engine.similarity import SimilarityParams, describe_sections, similarity_graph
from freecad_pcs.engine.types import Cancelled

log = logging.getLogger(__name__)

STAGES = ("load", "curvature", "seeds", "sections", "similarity", "outliers", "embedding",
          "clustering", "sweeps", "compose")


@dataclass
class AnalysisParams:
    """Every parameter of a run; all of them are written to result.json."""

    n_seeds: int = 500
    random_state: int = 0
    neighbors: int = 10
    dim: int = 5
    outlier_threshold: float | None = None  # default 0.4 * neighbors
    lle_reg: float = 1e-3
    merge_tol: float = 0.25
    min_set_size: int = 5
    min_set_share: float = 0.025
    max_turn_deg: float = 20.0
    describe_sweeps: bool = True
    duplicate_eps: float = 0.05
    max_edge: float | None = None
    roi_faces: list | None = None
    sections: SectionParams = field(default_factory=SectionParams)
    similarity: SimilarityParams | None = None
    compose: bool = True
    compose_params: ComposeParams = field(default_factory=ComposeParams)
    residual_rounds: int = 2
    residual_seeds: int = 150
    #: Processes for the sections (``compute_sections(workers=)``), the sets' descriptions
    #: (``describe_sets(workers=)``) and the compose stage's
    #: directions (``compose(workers=)``): how the run is done, not
    #: what it computes (the result is the same), so it is not written to result.json. The
    #: command line uses up to 2; FreeCAD's GUI 1.
    workers: int = 1

    @staticmethod
    def command_line_workers() -> int:
        """Processes a command-line run uses: ``PCS_WORKERS`` if set, else up to 2 cores."""
        env = os.environ.get("PCS_WORKERS", "").strip()
        if env:
            try:
                return max(1, int(env))
            except ValueError:
                raise ValueError(f"PCS_WORKERS must be a whole number, got {env!r}") from None
        return max(1, min(2, os.cpu_count() or 1))

    def resolved_threshold(self) -> float:
        if self.outlier_threshold is not None:
            return float(self.outlier_threshold)
        return 0.4 * self.neighbors

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("workers", None)
        d["outlier_threshold"] = self.resolved_threshold()
        d["similarity"] = self.similarity_params().as_dict()
        d["sections"] = self.sections.as_dict()
        d["compose_params"] = self.compose_params.as_dict()
        if self.roi_faces is not None:
            d["roi_faces"] = len(self.roi_faces)
        return d

    def similarity_params(self) -> SimilarityParams:
        sp = self.similarity or SimilarityParams()
        if sp.k != self.neighbors:
            sp = SimilarityParams(**{**sp.as_dict(), "k": self.neighbors})
        return sp


class _Clock:
    def __init__(self, progress, cancel):
        self.timings = {}
        self.progress = progress
        self.cancel = cancel
        self._t = None
        self._name = None
        self.early = None  # the compose stage's work ahead (:func:`_start_early`)

    def start(self, name):
        if self.cancel is not None and self.cancel():
            raise Cancelled(f"cancelled before {name}")
        if self.progress is not None:
            self.progress(name, STAGES.index(name) / len(STAGES), f"{name}...")
        self._name = name
        self._t = time.perf_counter()

    def stop(self):
        self.timings[self._name] = time.perf_counter() - self._t

    def sub(self, name):
        """Progress callback for inside a stage: (done, total)."""
        base = STAGES.index(name) / len(STAGES)

        def cb(done, total):
            if self.progress is not None:
                frac = base + (done / max(total, 1)) / len(STAGES)
                self.progress(name, frac, f"{name} {done}/{total}")
        return cb


def analyze_mesh(mesh, params: AnalysisParams | None = None, progress=None, cancel=None,
                 path: str = "", stop_after: str | None = None
                 ) -> tuple[PcsResult, meshprep.MeshModel]:
    """Run the whole engine.

    Parameters
    ----------
    mesh : str (a file path), ``trimesh.Trimesh``, ``(vertices, faces)`` or a MeshModel
    progress : callable(stage: str, fraction: float, message: str), optional
    cancel : callable() -> bool, optional; when it returns True the run raises ``Cancelled``
    stop_after : "sections", optional: return after the PCS stage (the ``sections`` command)

    Returns
    -------
    result : PcsResult
    model : MeshModel (the working mesh, for plots and the CAD layer)
    """
    # one BLAS / OpenMP thread for the whole run (the caller's setting comes back after): the
    # engine's matrices are small and its parallel work is its own worker processes; threads
    # fighting busy cores cost most where a machine is loaded (busted's embedding 0.5-2.3 s
    # against 0.04 s with one thread, measured with other work running)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - ships with scikit-learn
        return _analyze_mesh(mesh, params, progress, cancel, path, stop_after)
    with threadpool_limits(1):
        return _analyze_mesh(mesh, params, progress, cancel, path, stop_after)


def _analyze_mesh(mesh, params, progress, cancel, path, stop_after):
    clock = _Clock(progress, cancel)
    try:
        return _stages(mesh, params or AnalysisParams(), clock, cancel, path, stop_after)
    finally:
        if clock.early is not None:  # the compose stage's work ahead, not taken
            clock.early.discard()


def _stages(mesh, params, clock, cancel, path, stop_after):
    t_all = time.perf_counter()

    clock.start("load")
    raw = None
    if isinstance(mesh, meshprep.MeshModel):
        model = mesh
        clock.stop()
        clock.timings["curvature"] = 0.0
    else:
        if isinstance(mesh, (str, bytes)) or hasattr(mesh, "__fspath__"):
            path = str(mesh)
            v, f = meshprep.load_mesh_arrays(path)
        elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
            v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        else:
            v, f = mesh
        clock.stop()
        clock.start("curvature")
        model = meshprep.prepare_arrays(v, f, path=path, max_edge=params.max_edge)
        # compose slices the input mesh, cleaned and wound: the model's own arrays unless
        # they were refined (prepare_for_compose would clean them again: 6 s at 2M faces)
        raw = (v, f) if model.refined else None
        clock.stop()
    if stop_after != "sections":
        clock.early = _start_early(model, raw, params)

    clock.start("seeds")
    seeds = select_seeds(model, params.n_seeds, params.random_state, roi_faces=params.roi_faces)
    clock.stop()

    clock.start("sections")
    sections = compute_sections(model, seeds, params.sections, progress=clock.sub("sections"),
                                cancel=cancel, workers=params.workers)
    clock.stop()
    n = len(sections)
    result = PcsResult(mesh=model.info(), params=params.as_dict(), sections=sections)
    result.summary = {"seeds": int(len(seeds)), "sections": n,
                      "full": int(sum(s.closed for s in sections))}
    if n < 3 or stop_after == "sections":
        if n < 3:
            result.summary["note"] = f"only {n} sections: nothing to cluster"
            if stop_after != "sections":
                _compose(result, model, raw, params, clock)
        result.timings = {**clock.timings, "total": time.perf_counter() - t_all}
        return result, model
    sp = params.similarity_params()

    clock.start("similarity")
    from freecad_pcs.engine.similarity import duplicate_groups

    desc_all = describe_sections(sections, sp.n_points)
    rep = duplicate_groups(desc_all, sp, params.duplicate_eps)
    reps = np.unique(rep)  # one representative per group of coinciding sections
    rsec = [sections[i] for i in reps]
    desc = _subset(desc_all, reps)
    if len(reps) < 3:
        result.summary["note"] = "all sections coincide: one set"
        result.labels = np.zeros(n, dtype=np.int64)
        result.sets = build_sets(result, result.labels)
        _compose(result, model, raw, params, clock)
        result.timings = {**clock.timings, "total": time.perf_counter() - t_all}
        return result, model
    graph = similarity_graph(rsec, sp, desc)
    clock.stop()

    clock.start("outliers")
    from freecad_pcs.engine.outliers import find_outliers

    copies = np.bincount(rep, minlength=n)[reps]  # sections each representative stands for
    r_out = find_outliers(graph.neighbors, params.resolved_threshold(), copies)
    keep = np.flatnonzero(~r_out)
    if len(keep) < max(params.dim + 2, 4):  # too few left: keep everything rather than nothing
        r_out[:] = False
        keep = np.arange(len(reps))
    kept_sections = [rsec[i] for i in keep]
    graph_in = similarity_graph(kept_sections, sp, _subset(desc, keep))
    clock.stop()
    # map representatives back to all sections
    pos_of = np.full(n, -1, dtype=np.int64)
    pos_of[reps] = np.arange(len(reps))
    rpos = pos_of[rep]  # (n,) representative position of every section
    outlier = r_out[rpos]
    result.outlier = outlier
    kpos = np.full(len(reps), -1, dtype=np.int64)
    kpos[keep] = np.arange(len(keep))

    clock.start("embedding")
    from freecad_pcs.engine.embedding import lle_from_vectors

    emb = lle_from_vectors(graph_in.neighbors, graph_in.vectors,
                           n_components=min(params.dim, len(keep) - 2), reg=params.lle_reg,
                           random_state=params.random_state)
    clock.stop()

    clock.start("clustering")
    from freecad_pcs.engine.clustering import AdaptiveAffinityPropagation

    aap = AdaptiveAffinityPropagation(random_state=params.random_state)
    aap.fit(emb.Y)
    clock.stop()

    from freecad_pcs.engine.merging import (dissolve_small_sets, merge_adjacent_sets,
                                            merge_coaxial_sets, reject_incoherent_sets,
                                            split_by_material, split_disconnected)

    desc_in = _subset(desc, keep)

    rejected_log = []

    # the change between neighbouring sections that counts as "the same sweep" grows with the
    # noise: scale the split tolerance by the typical change over all k-NN links (scans)
    change = np.linalg.norm(graph_in.vectors[:, :, 1:], axis=2)
    split_tol = max(0.35, 2.0 * float(np.median(change[:, : max(1, params.neighbors // 2)])))

    def merged(lab, log=None):
        lab = split_disconnected(lab, graph_in.neighbors, graph_in.vectors, tol=split_tol)
        lab = dissolve_small_sets(lab, 2)
        lab = merge_adjacent_sets(lab, graph_in.neighbors, graph_in.vectors, tol=params.merge_tol)
        lab = merge_coaxial_sets(lab, desc_in, sp, min_size=2, weights=copies[keep])
        lab = split_by_material(lab, desc_in.material)
        lab, rej = reject_incoherent_sets(lab, graph_in.neighbors, desc_in.normals,
                                          params.max_turn_deg,
                                          translations=graph_in.vectors[:, :, 0])
        if log is not None:
            log.extend(rej)
        return lab

    labels_ap = np.asarray(aap.labels_, dtype=np.int64)
    ap_solutions = list(getattr(aap, "alternatives_", []) or [])
    if params.merge_tol > 0 and ap_solutions:
        # over-segment, then merge: start from the finest stable AP solution and let the merge
        # join pieces that continue one sweep (see engine/merging.py for why)
        finest = max(ap_solutions, key=lambda a: a["n_sets"])
        if finest["n_sets"] > len(np.unique(labels_ap)):
            labels_ap = np.asarray(finest["labels"], dtype=np.int64)
    labels_in = labels_ap
    if params.merge_tol > 0:
        labels_in = merged(labels_ap, rejected_log)
    # renumber sets by size (largest first), ties by first section: stable ids
    # sets smaller than min_set_size, or than min_set_share of the sections, are fragments
    min_size = max(params.min_set_size, int(np.ceil(params.min_set_share * n)))

    def to_all(lab_kept):
        """Labels of the kept representatives -> labels of all sections (copies included)."""
        mapping = _size_order(lab_kept)
        lk = np.array([mapping.get(int(x), -1) for x in lab_kept], dtype=np.int64)
        kp = kpos[rpos]
        return np.where(kp >= 0, lk[np.maximum(kp, 0)], -1)

    labels = _renumber_by_size(dissolve_small_sets(to_all(labels_in), min_size))
    result.labels = labels
    result.sets = build_sets(result, labels)
    alts = []
    # compared after the fragments are dropped: two AP solutions that differ only in
    # fragments are one labelling for the user
    seen_alt = {tuple(labels.tolist())}
    for alt in getattr(aap, "alternatives_", []) or []:
        lab = np.asarray(alt["labels"], dtype=np.int64)
        if params.merge_tol > 0:
            lab = merged(lab)
        full = _renumber_by_size(dissolve_small_sets(to_all(lab), min_size))
        if tuple(full.tolist()) in seen_alt:
            continue
        seen_alt.add(tuple(full.tolist()))
        alts.append({"n_sets": int(full.max() + 1), "silhouette": _silhouette(
            emb.Y, full[reps[keep]]), "ap_sets": int(alt["n_sets"]), "labels": full.tolist()})
    result.alternatives = alts

    clock.start("sweeps")
    try:
        from freecad_pcs.engine import sweeps
    except ImportError:
        sweeps = None
    if sweeps is not None and params.describe_sweeps:
        sweeps.describe_sets(result, model, workers=params.workers)
    default_selection(result.sets, result.sections)
    clock.stop()

    result.summary.update({
        "outliers": int(outlier.sum()),
        "distinct_sections": int(len(reps)),
        "split_tolerance": split_tol,
        "rejected_sets": rejected_log,
        "unassigned": int(((labels < 0) & ~outlier).sum()),
        "sets": len(result.sets),
        "embedding_components": int(getattr(emb, "n_graph_components", 1)),
        "clustering_converged": bool(getattr(aap, "converged_", True)),
        "silhouette": _silhouette(emb.Y, labels[reps[keep]]),
        "ap_sets": int(len(np.unique(labels_ap[labels_ap >= 0]))),
    })
    _compose(result, model, raw, params, clock)
    result.timings = {**clock.timings, "total": time.perf_counter() - t_all}
    if clock.progress is not None:
        clock.progress("done", 1.0, "done")
    return result, model


def _compose(result, model, raw, params, clock) -> None:
    """The compose stage: the whole part from extrusion / revolution features (or skipped).

    Then residual rounds (the paper's region of interest, made automatic): where the model
    and the mesh still disagree, seeds are spread again over the mesh faces there and their
    sections computed; the local sweep directions those sections find (clusters of their
    plane normals) join the candidate directions and the part is composed again, kept only
    when it agrees better. At most ``params.residual_rounds`` rounds.
    """
    if not params.compose:
        return
    from freecad_pcs.engine.compose import compose, prepare_for_compose

    clock.start("compose")
    if raw is not None:
        v, f = prepare_for_compose(*raw)
    else:
        v, f = model.vertices, model.faces
    cp = params.compose_params
    residual: list = []
    cache: dict = {}  # bodies and directions, shared by the rounds
    ahead = None
    if clock.early is not None:
        early, clock.early = clock.early, None
        ahead = early.result(clock.cancel)
    try:
        best = compose(v, f, result.sets, cp, cancel=clock.cancel, residual=residual,
                       cache=cache, workers=params.workers, ahead=ahead)
    except Cancelled:
        raise
    except Exception as exc:  # noqa: BLE001 - the sections and sets stay; the sets can be built
        log.exception("compose failed")
        result.summary["compose_error"] = f"{type(exc).__name__}: {exc}"
        result.model = None
        clock.stop()
        return
    extra: list = []
    rounds = []
    for r in range(max(0, params.residual_rounds)):
        if best["iou"] >= 0.985:
            break
        dirs, n_faces = _residual_directions(model, residual, params, r, clock.cancel)
        new = [d for d in dirs if all(abs(float(np.dot(d[0], e[0]))) < np.cos(np.radians(4))
                                      for e in extra)]
        if not new:
            rounds.append({"round": r + 1, "faces": n_faces, "directions": 0})
            break
        res2: list = []
        trial = compose(v, f, result.sets, cp, cancel=clock.cancel,
                        extra_directions=extra + new, residual=res2, cache=cache,
                        workers=params.workers)
        kept = trial["iou"] > best["iou"] + cp.feature_cost
        rounds.append({"round": r + 1, "faces": n_faces, "directions": len(new),
                       "iou_before": best["iou"], "iou_after": trial["iou"], "kept": kept})
        if not kept:
            break
        best, residual, extra = trial, res2, extra + new
    best["residual_rounds"] = rounds
    result.model = best
    result.summary["model_iou_estimate"] = best["iou"]
    result.summary["model_features"] = sum(len(b["features"]) for b in best["bodies"])
    clock.stop()


#: The work ahead runs up to this many faces (the child's own arrays add to the peak memory
#: while the sections stage's workers run).
EARLY_MAX_FACES = 600_000


def _start_early(model, raw, params):
    """The compose stage's first jobs (the mesh's own directions' layers and candidates: a
    quarter of the rocker arm's stage, 1.4 s of CPU) in a forked child while the seeds,
    sections and sets are found, or None (no composition, one worker, a big mesh). They
    depend on the mesh alone; the stage takes them as if it had computed them."""
    if not params.compose or params.workers <= 1 or len(model.faces) > EARLY_MAX_FACES:
        return None
    from functools import partial

    from freecad_pcs.engine.compose import own_direction_jobs
    from freecad_pcs.engine.parallel import Later

    arrays = raw if raw is not None else (model.vertices, model.faces)
    return Later(partial(own_direction_jobs, *arrays, params.compose_params,
                         raw is not None))


def _residual_directions(model, residual, params, round_no, cancel):
    """Sweep directions found by sections seeded where the model disagrees with the mesh:
    ``([(direction, source, centres of its sections (k, 3))], number of region faces)``."""
    from scipy.spatial import cKDTree

    from freecad_pcs.engine.sections import compute_sections

    pts = np.vstack([p for p in residual if len(p)]) if any(len(p) for p in residual) else None
    if pts is None or len(pts) < 20:
        return [], 0
    # the face centres' tree, built once for all rounds (seconds at 2M faces)
    tree = model.derived.get("face_centre_tree")
    if tree is None or tree[0] is not model.vertices or tree[1] is not model.faces:
        tree = (model.vertices, model.faces, cKDTree(model.vertices[model.faces].mean(axis=1)))
        model.derived["face_centre_tree"] = tree
    n_cen = len(model.faces)
    _, near = tree[2].query(pts, distance_upper_bound=0.03 * model.bbox_diagonal)
    faces = np.unique(model.face_map[near[near < n_cen]])  # as input faces (a region of
    if len(faces) < 10:                                          # interest names those)
        return [], int(len(faces))
    n_seeds = int(min(params.residual_seeds, max(10, len(faces) // 2)))
    seeds = select_seeds(model, n_seeds, params.random_state + 1 + round_no,
                         roi_faces=faces.tolist())
    secs = compute_sections(model, seeds, params.sections, cancel=cancel,
                            workers=params.workers)
    used = [s for s in secs if s.closed or len(s.points) >= 6]
    normals = np.array([s.normal for s in used])
    out = []
    if len(normals):
        rest = np.ones(len(normals), dtype=bool)
        while rest.sum() >= 3:
            c = np.abs(normals[rest] @ normals[rest].T) > np.cos(np.radians(5))
            k = int(np.argmax(c.sum(axis=1)))
            if c[k].sum() < 3:
                break
            members = np.flatnonzero(rest)[c[k]]
            m = normals[members]
            m = m * np.sign(m @ m[0])[:, None]
            d = m.mean(axis=0)
            # with where its sections are: a direction found at one body is not another's
            # (the counter's five screws sliced across along the disc's, 780 splits each)
            where = np.array([np.asarray(used[i].points, dtype=float).mean(axis=0)
                              for i in members])
            out.append((d / np.linalg.norm(d), f"residual round {round_no + 1}", where))
            rest[members] = False
            if len(out) >= 3:
                break
    return out, int(len(faces))


def _silhouette(Y, labels) -> float:
    labels = np.asarray(labels)
    ok = labels >= 0
    Y, labels = np.asarray(Y)[ok], labels[ok]
    k = len(np.unique(labels))
    if k < 2 or k >= len(labels):
        return float("nan")
    from freecad_pcs.engine.clustering import mean_silhouette

    return float(mean_silhouette(Y, labels))


def _subset(desc, keep):
    from freecad_pcs.engine.similarity import SectionDescriptors

    return SectionDescriptors(desc.centroids[keep], desc.normals[keep], desc.size[keep],
                              desc.material[keep], desc.closed[keep], desc.z[keep], desc.fz[keep],
                              desc.resampled[keep])


def _renumber_by_size(labels) -> np.ndarray:
    labels = np.asarray(labels, dtype=np.int64)
    m = _size_order(labels)
    return np.array([m.get(int(x), -1) for x in labels], dtype=np.int64)


def _size_order(labels) -> dict:
    labels = np.asarray(labels)
    uniq = [int(u) for u in np.unique(labels) if u >= 0]
    first = {u: int(np.flatnonzero(labels == u)[0]) for u in uniq}
    size = {u: int((labels == u).sum()) for u in uniq}
    order = sorted(uniq, key=lambda u: (-size[u], first[u]))
    return {u: i for i, u in enumerate(order)}


def default_selection(sets: list, sections=None, explained_share: float = 0.6) -> None:
    """Mark the sets a reconstruction builds unless the user chooses otherwise (``enabled``).

    Sets that explain the same region are different design intents; by default the one with
    the most evidence is built: the most full (closed) sections first, since only closed
    profiles make solids, then the most sections (the paper's density criterion, Sec. 7.1).
    A set is left out when it is ``ambiguous_with`` an enabled set, or when most
    (``explained_share``) of its section points lie on the sections of sets already enabled
    (within 0.6 of their section spacing): a shaft's lengthwise profiles run over the rings
    of its steps. Sets of unknown kind or without a closed section are not built by default.
    The user can switch any of them in the ChooseSets panel.
    """
    from scipy.spatial import cKDTree

    def evidence(st):
        return (st.get("n_full", 0) + 0.25 * (st.get("n_sections", 0) - st.get("n_full", 0)))

    def points_of(st):
        pts = [sections[i].points for i in st["section_ids"]]
        return np.vstack(pts) if pts else np.zeros((0, 3))

    def spacing(st):
        cen = np.array([sections[i].centroid for i in st["section_ids"]])
        if len(cen) < 2:
            return 0.0
        # distinct positions only: several seeds often give the very same ring
        size = float(np.ptp(cen, axis=0).max()) or 1.0
        d, _ = cKDTree(cen).query(cen, k=min(len(cen), 8))
        d = d[:, 1:].ravel()
        d = d[d > 1e-3 * size]
        return float(np.median(d)) if len(d) else 0.0

    enabled, trees = set(), []
    for st in sorted(sets, key=lambda s: (-evidence(s), s["id"])):
        reason = "most evidence in its region"
        ok = True
        if st.get("kind", "unknown") == "unknown":
            ok, reason = False, "kind unknown"
        elif st.get("n_full", 0) == 0:
            ok, reason = False, "no closed section"
        else:
            for other in st.get("ambiguous_with", []) or []:
                if other in enabled:
                    ok, reason = False, f"same region as set {other}, which has more evidence"
                    break
        if ok and sections is not None and trees:
            pts = points_of(st)
            covered = np.zeros(len(pts), dtype=bool)
            for other_id, tree, tol in trees:
                d, _ = tree.query(pts, distance_upper_bound=tol)
                covered |= np.isfinite(d)
            if len(pts) and covered.mean() > explained_share:
                ok = False
                reason = f"{100 * covered.mean():.0f}% of its sections lie on enabled sets"
        st["enabled"] = ok
        st["default_reason"] = reason
        if ok:
            enabled.add(st["id"])
            if sections is not None:
                pts = points_of(st)
                if len(pts):
                    trees.append((st["id"], cKDTree(pts), 0.6 * spacing(st) + 1e-9))


def build_sets(result: PcsResult, labels) -> list:
    """One dict per set, in the result.json layout (kind etc. filled by the sweeps stage)."""
    from freecad_pcs.engine.plot import set_color

    sets = []
    labels = np.asarray(labels)
    for sid in range(int(labels.max()) + 1 if len(labels) and labels.max() >= 0 else 0):
        ids = np.flatnonzero(labels == sid).tolist()
        if not ids:
            continue
        secs = [result.sections[i] for i in ids]
        sets.append({
            "id": sid,
            "section_ids": ids,
            "n_sections": len(ids),
            "n_full": int(sum(s.closed for s in secs)),
            "mean_fit_error": float(np.mean([s.gauss_fit_error for s in secs])),
            "kind": "unknown",
            "params": {},
            "material": "unknown",
            "ambiguous_with": [],
            "color": set_color(sid),
        })
    return sets
