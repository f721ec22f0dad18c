"""Mesh intake: load, validate, clean, refine, orient, normals and principal directions.

The output is one :class:`MeshModel`, the working mesh every later stage reads. It keeps a map
back to the input faces (``face_map``) because cleaning and refinement renumber everything.

Errors a user can act on are raised as :class:`~freecad_pcs.engine.types.MeshError` with a
one-line message (the CLI turns them into exit status 2).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from freecad_pcs.engine.types import MeshError

log = logging.getLogger(__name__)

SUPPORTED_EXTENSIONS = (".stl", ".obj", ".ply", ".off")


@dataclass
class MeshModel:
    """The working mesh and the per-vertex fields the sections need.

    Attributes
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        Consistently wound (outward for closed components).
    face_normals : (m, 3) float
    face_areas : (m,) float
    vertex_normals : (n, 3) float
        Area-weighted, unit length.
    vertex_areas : (n,) float
        One third of the adjacent face areas.
    smooth_normals : (n, 3) float
        Vertex normals averaged over the same ring as the principal directions: what the
        sections interpolate, so scan noise does not cut sections into pieces.
    kmax, kmin : (n, 3) float
        Unit principal directions (tangent): ``kmax`` is the direction in which the normal turns
        fastest, ``kmin = N x kmax``.
    curvedness : (n,) float
        Spread of the normals around each vertex (0 flat .. 1 very curved); low values flag
        vertices whose principal directions are noise.
    edges : (e, 2) int
        Unique undirected edges, sorted per row.
    face_edges : (m, 3) int
        Edge ids of the face edges (v0 v1), (v1 v2), (v2 v0).
    edge_faces : (e, 2) int
        The two faces of each edge; -1 where there is none (open boundary).
    face_map : (m,) int
        Index of the input face each working face comes from.
    derived : dict
        Structures built from the arrays above on first use and kept for the model's later
        stages (the sections' slicing index, the face centres' KD-tree); not compared, not
        shown. Each holds the arrays it was built from and is rebuilt if they were swapped.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_normals: np.ndarray
    face_areas: np.ndarray
    vertex_normals: np.ndarray
    vertex_areas: np.ndarray
    smooth_normals: np.ndarray
    kmax: np.ndarray
    kmin: np.ndarray
    curvedness: np.ndarray
    edges: np.ndarray
    face_edges: np.ndarray
    edge_faces: np.ndarray
    face_map: np.ndarray
    bbox_diagonal: float
    mean_edge_length: float
    max_edge_length: float
    n_components: int
    n_boundary_edges: int
    n_nonmanifold_edges: int
    input_vertices: int
    input_faces: int
    path: str = ""
    warnings: list = field(default_factory=list)
    refined: bool = False
    derived: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    @property
    def n_faces(self) -> int:
        return int(len(self.faces))

    def info(self) -> dict:
        """The ``mesh`` block of result.json."""
        return {
            "path": self.path,
            "vertices": self.input_vertices,
            "faces": self.input_faces,
            "working_vertices": self.n_vertices,
            "working_faces": self.n_faces,
            "bbox_diagonal": float(self.bbox_diagonal),
            "components": int(self.n_components),
            "boundary_edges": int(self.n_boundary_edges),
            "nonmanifold_edges": int(self.n_nonmanifold_edges),
            "refined": bool(self.refined),
            "warnings": list(self.warnings),
        }


# ----------------------------------------------------------------------------- loading


def load_mesh_arrays(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh file with trimesh and return raw ``(vertices, faces)``.

    Raises
    ------
    MeshError
        Missing or empty file, unsupported format, or a file without a triangle mesh.
    """
    import trimesh

    path = os.fspath(path)
    if not os.path.exists(path):
        raise MeshError(f"mesh file not found: {path}")
    if os.path.isdir(path):
        raise MeshError(f"not a file: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise MeshError(
            f"unsupported mesh format {ext or '(none)'!r} for {path}; "
            f"use one of {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    if os.path.getsize(path) == 0:
        raise MeshError(f"mesh file is empty: {path}")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except ImportError:
        # garbage that is no binary STL sends trimesh to its text decoder, whose optional
        # module need not be installed: the file's fault, not a missing package
        raise MeshError(f"cannot read {path} as a mesh: not a valid {ext[1:].upper()} "
                        f"file") from None
    except Exception as exc:  # trimesh raises many types for garbage input
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MeshError(f"cannot read {path} as a mesh: {msg}") from None
    verts = getattr(loaded, "vertices", None)
    faces = getattr(loaded, "faces", None)
    if verts is None or faces is None:
        raise MeshError(f"{path} holds no triangle mesh (got {type(loaded).__name__})")
    if len(faces) == 0:
        raise MeshError(f"{path} holds no triangle faces (a point cloud is not a mesh)")
    return np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def validate_arrays(vertices, faces, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Check shapes and values of raw arrays; return them as float64 / int64."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.size == 0:
        raise MeshError(f"{name} has no vertices")
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{name}: vertices must be (n, 3), got shape {v.shape}")
    if f.size == 0:
        raise MeshError(f"{name} has no faces (a point cloud is not a mesh)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"{name}: faces must be triangles (m, 3), got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise MeshError(f"{name}: face indices must be integers, got {f.dtype}")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(
            f"{name}: face index out of range (min {f.min()}, max {f.max()}, {len(v)} vertices)"
        )
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{name}: {int(bad.sum())} vertices have NaN or infinite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    return v, f


# ----------------------------------------------------------------------------- cleaning


def _triangle_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return 0.5 * np.linalg.norm(cr, axis=1)


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, axis=0, return_index=True, return_inverse=True)[1:]`` for (n, k) int
    rows, without the structured-array sort: the index of each unique row's first occurrence
    (unique rows in lexicographic order) and each row's unique index. Non-negative columns are
    packed into as few 63-bit sort keys as they fit in."""
    a = np.asarray(a, dtype=np.int64)
    keys = []
    if len(a) and a.min() >= 0:
        bits = [max(int(c).bit_length(), 1) for c in a.max(axis=0)]
        key, used = None, 0
        for col, b in enumerate(bits):
            if key is not None and used + b <= 63:
                key = (key << np.int64(b)) | a[:, col]
                used += b
            else:
                if key is not None:
                    keys.append(key)
                key, used = a[:, col].copy(), b
        keys.append(key)
    else:
        keys = [a[:, col] for col in range(a.shape[1])]
    if len(keys) == 1:
        order = np.argsort(keys[0], kind="stable")  # stable: first occurrences lead
    else:
        order = np.lexsort(keys[::-1])
    new = np.empty(len(a), dtype=bool)
    new[:1] = True
    if len(keys) == 1:
        s = keys[0][order]
        np.not_equal(s[1:], s[:-1], out=new[1:])
    else:
        s = a[order]
        np.any(s[1:] != s[:-1], axis=1, out=new[1:])
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


def clean_arrays(v: np.ndarray, f: np.ndarray, name: str = "mesh"):
    """Merge duplicate vertices, drop degenerate and duplicate faces, drop unused vertices.

    Returns
    -------
    vertices : (n', 3) float
    faces : (m', 3) int
    face_map : (m',) int
        Index into the input faces.
    stats : dict
    """
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if diag <= 0:
        raise MeshError(f"{name}: all vertices coincide (zero-size mesh)")
    # merge vertices that coincide to 1e-9 of the size
    q = np.round((v - v.min(axis=0)) / (diag * 1e-9)).astype(np.int64)
    first, inverse = _unique_rows(q)
    v2 = v[first]
    f2 = inverse[f]
    n_merged = len(v) - len(v2)
    face_map = np.arange(len(f2))
    # degenerate: repeated index or (near) zero area
    rep = (f2[:, 0] == f2[:, 1]) | (f2[:, 1] == f2[:, 2]) | (f2[:, 2] == f2[:, 0])
    area = _triangle_areas(v2, f2)
    degenerate = rep | (area <= (diag * 1e-10) ** 2 * 0.5 + 1e-300)
    keep = ~degenerate
    if not keep.any():
        raise MeshError(f"{name}: all {len(f)} faces are degenerate (zero area)")
    f2, face_map = f2[keep], face_map[keep]
    # duplicate faces (same vertex set, either winding)
    key = np.sort(f2, axis=1)
    uidx, _ = _unique_rows(key)
    uidx = np.sort(uidx)
    n_dup = len(f2) - len(uidx)
    f2, face_map = f2[uidx], face_map[uidx]
    # unreferenced vertices
    used = np.zeros(len(v2), dtype=bool)
    used[f2.ravel()] = True
    remap = np.cumsum(used) - 1
    v3 = v2[used]
    f3 = remap[f2]
    stats = {
        "merged_vertices": int(n_merged),
        "degenerate_faces": int(degenerate.sum()),
        "duplicate_faces": int(n_dup),
        "unused_vertices": int((~used).sum()),
    }
    return v3, f3, face_map, stats


#: The last :func:`clean_and_orient` result, by the input arrays' content (one entry).
_PREPARED: dict = {}


def _digest(v: np.ndarray, f: np.ndarray) -> tuple:
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    for a in (v, f):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(memoryview(a).cast("B"))
    return (h.hexdigest(),)


def clean_and_orient(v: np.ndarray, f: np.ndarray, name: str = "mesh"):
    """:func:`clean_arrays`, then :func:`orient_faces`: ``(vertices, faces, face_map, stats,
    n_components)``.

    The last result is kept, by the arrays' content: the compose stage prepares the input mesh
    the same way the working mesh was prepared (same steps, same arrays), and at 2M faces
    these two steps take 10 s. Each call gets its own copies.
    """
    key = _digest(v, f)
    hit = _PREPARED.get(key)
    if hit is None:
        v2, f2, fmap, stats = clean_arrays(v, f, name)
        f2, ncomp = orient_faces(v2, f2)
        hit = (v2, f2, fmap, stats, ncomp)
        _PREPARED.clear()
        _PREPARED[key] = hit
    v2, f2, fmap, stats, ncomp = hit
    return v2.copy(), f2.copy(), fmap.copy(), dict(stats), ncomp


# ----------------------------------------------------------------------------- topology


def edge_topology(faces: np.ndarray, n_vertices: int):
    """Unique edges and the face/edge incidence.

    Returns
    -------
    edges : (e, 2) int
    face_edges : (m, 3) int
    edge_faces : (e, 2) int, -1 where missing
    edge_count : (e,) int  number of faces on each edge (>2 means non-manifold)
    """
    m = len(faces)
    he = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.minimum(he[:, 0], he[:, 1]) * np.int64(n_vertices) + np.maximum(he[:, 0], he[:, 1])
    # one stable sort of the half-edge keys gives the unique edges, each half-edge's edge and
    # the half-edges of each edge in index order
    order = np.argsort(key, kind="stable")
    ks = key[order]
    first = np.empty(len(ks), dtype=bool)
    first[:1] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    ukey = ks[starts]
    counts = np.diff(np.append(starts, len(ks)))
    inverse = np.empty(len(ks), dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    edges = np.stack([ukey // n_vertices, ukey % n_vertices], axis=1)
    face_edges = inverse.reshape(m, 3)
    face_of_he = np.repeat(np.arange(m), 3)
    edge_faces = np.full((len(ukey), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = face_of_he[order[starts]]
    has2 = counts >= 2
    edge_faces[has2, 1] = face_of_he[order[starts[has2] + 1]]
    return edges, face_edges, edge_faces, counts


def orient_faces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Make winding consistent per connected component, outward where it is closed.

    Returns the re-wound faces and the number of connected components.
    """
    faces = faces.copy()
    m = len(faces)
    n = len(vertices)
    edges, face_edges, edge_faces, counts = edge_topology(faces, n)
    manifold = (counts == 2)
    fa = edge_faces[manifold, 0]
    fb = edge_faces[manifold, 1]
    adj = sparse.coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(m, m)).tocsr()
    adj = adj + adj.T
    ncomp, comp = csgraph.connected_components(adj, directed=False)
    # direction of each half-edge relative to its sorted edge: +1 if v_a < v_b
    he = faces[:, [0, 1, 1, 2, 2, 0]].reshape(m, 3, 2)
    he_dir = np.where(he[:, :, 0] < he[:, :, 1], 1, -1)
    # for each manifold edge: consistent if the two faces traverse it in opposite directions
    eid = np.flatnonzero(manifold)
    ka = np.argmax(face_edges[fa] == eid[:, None], axis=1)
    kb = np.argmax(face_edges[fb] == eid[:, None], axis=1)
    inconsistent_edge = he_dir[fa, ka] == he_dir[fb, kb]
    rel = sparse.coo_matrix(
        (np.where(inconsistent_edge, 2, 1).astype(np.int8), (fa, fb)), shape=(m, m)
    ).tocsr()
    rel = rel.maximum(rel.T).tocsr()
    # one breadth-first search for all components: from a extra node m joined to each
    # component's first face (by a consistent edge), so each component's BFS tree is the one a
    # search from that face alone gives (the queue keeps each component's order)
    _, roots = np.unique(comp, return_index=True)
    rows = np.concatenate([rel.indptr[1:] - rel.indptr[:-1], [0]])
    link = sparse.coo_matrix((np.ones(len(roots), dtype=rel.dtype),
                              (roots, np.full(len(roots), m))), shape=(m + 1, m + 1))
    rel_x = sparse.csr_matrix((rel.data, rel.indices, np.concatenate([[0], np.cumsum(rows)])),
                              shape=(m + 1, m + 1))
    rel_x = (rel_x + link + link.T).tocsr()
    _, pred = csgraph.breadth_first_order(rel_x, m, directed=False, return_predecessors=True)
    nodes = np.arange(m)
    par = pred[:m].astype(np.int64)
    # flip[node] = flip[pred[node]] xor (the tree edge is inconsistent): the xor of the edges on
    # the path to the extra node, by pointer doubling
    val = np.asarray(rel_x[par, nodes]).ravel() == 2
    val = np.append(val, False)
    par = np.append(par, m)
    while True:
        top = par[par]
        if np.array_equal(top, par):
            break
        val = val ^ val[par]
        par = top
    flip = val[:m]
    faces[flip] = faces[flip][:, ::-1]
    # outward: signed volume per component
    tri = vertices[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    comp_vol = np.bincount(comp, weights=vol, minlength=ncomp)
    inward = comp_vol < 0
    if inward.any():
        fl = inward[comp]
        faces[fl] = faces[fl][:, ::-1]
    return faces, int(ncomp)


# ----------------------------------------------------------------------------- refinement


def refine_long_edges(vertices: np.ndarray, faces: np.ndarray, max_edge: float,
                      face_map: np.ndarray | None = None, max_faces: int = 600_000):
    """Conforming refinement: split every edge longer than ``max_edge`` at its midpoint.

    Each pass marks the long edges; a face with 1, 2 or 3 marked edges is split into 2, 3 or 4
    triangles. Because the marks belong to edges, both faces of an edge agree and no T-junction
    appears (unlike midpoint subdivision of selected faces). Winding is kept.

    Returns
    -------
    vertices, faces, face_map
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fmap = np.arange(len(f)) if face_map is None else np.asarray(face_map)
    for _ in range(40):
        edges, face_edges, _, _ = edge_topology(f, len(v))
        length = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
        marked = length > max_edge
        if not marked.any():
            break
        nm = int(marked.sum())
        mid_id = np.full(len(edges), -1, dtype=np.int64)
        mid_id[marked] = len(v) + np.arange(nm)
        v = np.vstack([v, 0.5 * (v[edges[marked, 0]] + v[edges[marked, 1]])])
        fm = marked[face_edges]  # (m,3) flags of e0=(v0v1), e1=(v1v2), e2=(v2v0)
        cnt = fm.sum(axis=1)
        # rotate each face so that its pattern is canonical
        # 1 marked: marked edge is e0; 2 marked: unmarked edge is e2
        rot = np.zeros(len(f), dtype=np.int64)
        one = cnt == 1
        rot[one] = np.argmax(fm[one], axis=1)
        two = cnt == 2
        rot[two] = (np.argmin(fm[two], axis=1) + 1) % 3  # unmarked index u -> rotate by u+1
        idx = (np.arange(3)[None, :] + rot[:, None]) % 3
        vv = np.take_along_axis(f, idx, axis=1)
        mm = np.take_along_axis(mid_id[face_edges], idx, axis=1)
        v0, v1, v2 = vv[:, 0], vv[:, 1], vv[:, 2]
        m0, m1, m2 = mm[:, 0], mm[:, 1], mm[:, 2]
        out, omap = [], []
        z = cnt == 0
        out.append(f[z])
        omap.append(fmap[z])
        s = one
        out.append(np.stack([v0[s], m0[s], v2[s]], 1))
        out.append(np.stack([m0[s], v1[s], v2[s]], 1))
        omap += [fmap[s], fmap[s]]
        s = two
        out.append(np.stack([m0[s], v1[s], m1[s]], 1))
        out.append(np.stack([v0[s], m0[s], m1[s]], 1))
        out.append(np.stack([v0[s], m1[s], v2[s]], 1))
        omap += [fmap[s], fmap[s], fmap[s]]
        s = cnt == 3
        out.append(np.stack([v0[s], m0[s], m2[s]], 1))
        out.append(np.stack([m0[s], v1[s], m1[s]], 1))
        out.append(np.stack([m2[s], m1[s], v2[s]], 1))
        out.append(np.stack([m0[s], m1[s], m2[s]], 1))
        omap += [fmap[s]] * 4
        f = np.vstack(out)
        fmap = np.concatenate(omap)
        if len(f) > max_faces:
            log.warning("refinement stopped at %d faces (budget %d)", len(f), max_faces)
            break
    return v, f, fmap


# ----------------------------------------------------------------------------- normals, curvature


def vertex_normals_area_weighted(v: np.ndarray, f: np.ndarray):
    """Area-weighted vertex normals, face normals, face areas and vertex areas."""
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    dbl = np.linalg.norm(cr, axis=1)
    fn = cr / np.maximum(dbl, 1e-300)[:, None]
    area = 0.5 * dbl
    # the sums of np.add.at over corners 0, 1, 2 in turn, in the same order (bincount adds in
    # array order), 7x faster
    idx = f.T.ravel()
    vn = np.stack([np.bincount(idx, weights=np.tile(cr[:, c], 3), minlength=len(v))
                   for c in range(3)], axis=1)
    ln = np.linalg.norm(vn, axis=1)
    vn = vn / np.maximum(ln, 1e-300)[:, None]
    varea = np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(v))
    return vn, fn, area, varea


def principal_directions(v, f, vn, varea, rings: int = 3):
    """Principal directions from the covariance of normals in a k-ring.

    The normal varies most along K_max, so the largest eigenvector of the area-weighted normal
    covariance, projected on the tangent plane, is K_max; K_min = N x K_max (not the middle
    eigenvector, which is noisy). The k-ring follows the surface, so it never jumps across a
    thin wall as a Euclidean ball can.

    Returns
    -------
    kmax, kmin : (n, 3) float
    curvedness : (n,) float, sqrt of the largest covariance eigenvalue
    smooth_normals : (n, 3) float, the area-weighted mean normal over the ring (unit)
    """
    n = len(v)
    i = f[:, [0, 1, 2, 1, 2, 0]].ravel()
    j = f[:, [1, 2, 0, 0, 1, 2]].ravel()
    a = sparse.coo_matrix((np.ones(len(i), dtype=np.float64), (i, j)), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    a = a + sparse.identity(n, format="csr")
    ring = a
    for _ in range(rings - 1):
        ring = ring @ a
    ring.data[:] = 1.0
    ring = ring @ sparse.diags(varea)
    nn = np.stack([vn[:, 0] * vn[:, 0], vn[:, 1] * vn[:, 1], vn[:, 2] * vn[:, 2],
                   vn[:, 0] * vn[:, 1], vn[:, 0] * vn[:, 2], vn[:, 1] * vn[:, 2]], axis=1)
    # weight neighbours whose normal is not on the same side by zero: restrict via sign later
    w = np.asarray(ring.sum(axis=1)).ravel()
    s2 = (ring @ nn) / w[:, None]
    s1 = (ring @ vn) / w[:, None]
    cov = np.empty((n, 3, 3))
    cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2] = s2[:, 0], s2[:, 1], s2[:, 2]
    cov[:, 0, 1] = cov[:, 1, 0] = s2[:, 3]
    cov[:, 0, 2] = cov[:, 2, 0] = s2[:, 4]
    cov[:, 1, 2] = cov[:, 2, 1] = s2[:, 5]
    cov -= s1[:, :, None] * s1[:, None, :]
    # project on the tangent plane: P C P
    proj = np.eye(3)[None] - vn[:, :, None] * vn[:, None, :]
    cov = proj @ cov @ proj
    evals, evecs = np.linalg.eigh(cov)
    kmax = evecs[:, :, 2]
    kmax = kmax - (kmax * vn).sum(axis=1)[:, None] * vn
    ln = np.linalg.norm(kmax, axis=1)
    bad = ln < 1e-9
    if bad.any():  # arbitrary tangent
        helper = np.where(np.abs(vn[bad, 0:1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        kmax[bad] = np.cross(vn[bad], helper)
        ln[bad] = np.linalg.norm(kmax[bad], axis=1)
    kmax /= ln[:, None]
    kmin = np.cross(vn, kmax)
    curvedness = np.sqrt(np.clip(evals[:, 2], 0, None))
    smooth = s1 / np.maximum(np.linalg.norm(s1, axis=1), 1e-300)[:, None]
    return kmax, kmin, curvedness, smooth


# ----------------------------------------------------------------------------- entry points


#: The default refinement stops growing the working mesh past about this many faces: a CAD
#: export's long flat triangles (ADIS16480: 7,436 faces became 416,796 at diag / 60) are split
#: to a longer target instead, so preparation and sections cost what the part needs.
MAX_REFINED_FACES = 60_000


def _bounded_target(v, f, edges, el, target: float, cap: int) -> float:
    """The refinement target edge length, raised until the estimated face count is <= cap.

    Estimate: a face whose longest edge is L becomes about ceil(L / target)^2 faces.
    """
    if cap is None or cap <= 0:
        return target
    tri = v[f]
    longest = np.max(np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2), axis=1)
    for _ in range(40):
        est = float(np.sum(np.ceil(longest / target) ** 2))
        if est <= max(cap, len(f)):
            break
        target *= 1.15
    return target


def prepare_arrays(vertices, faces, *, path: str = "", max_edge: float | None = None,
                   refine: bool = True, rings: int = 3, name: str | None = None,
                   max_refined_faces: int = MAX_REFINED_FACES) -> MeshModel:
    """Validate, clean, orient and refine raw arrays into a :class:`MeshModel`.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    max_edge : float, optional
        Target maximum edge length for refinement. Default: ``bbox_diagonal / 60``, raised as
        far as needed to keep the working mesh near ``max_refined_faces``. Only edges
        longer than that are split (conforming), so dense scans are barely touched while the
        long thin triangles of a CAD export get interpolated normals that mean something.
    max_refined_faces : int
        See :data:`MAX_REFINED_FACES`; 0 for no bound (only with the default ``max_edge``).
    refine : bool
        Set False to skip refinement entirely.
    rings : int
        Ring size for the principal directions.
    """
    name = name or (os.path.basename(path) if path else "mesh")
    v, f = validate_arrays(vertices, faces, name)
    n_in_v, n_in_f = len(v), len(f)
    v, f, fmap, stats, ncomp = clean_and_orient(v, f, name)
    warnings = []
    if stats["degenerate_faces"]:
        warnings.append(f"dropped {stats['degenerate_faces']} degenerate faces")
    if stats["duplicate_faces"]:
        warnings.append(f"dropped {stats['duplicate_faces']} duplicate faces")
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    refined = False
    topo = None  # the edge topology of (v, f), kept when refinement leaves them as they are
    if refine:
        topo = edge_topology(f, len(v))
        edges = topo[0]
        el = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
        target = max_edge if max_edge is not None else diag / 60.0
        if max_edge is None:
            target = _bounded_target(v, f, edges, el, target, max_refined_faces)
        if el.max() > target:
            v, f, fmap_local = refine_long_edges(v, f, target)
            fmap = fmap[fmap_local]
            refined = True
            topo = None
    if topo is None:
        topo = edge_topology(f, len(v))
        edges = topo[0]
        el = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    edges, face_edges, edge_faces, counts = topo
    n_boundary = int((counts == 1).sum())
    n_nonmanifold = int((counts > 2).sum())
    if n_boundary:
        warnings.append(f"open mesh: {n_boundary} boundary edges")
    if ncomp > 1:
        warnings.append(f"{ncomp} connected components")
    if n_nonmanifold:
        warnings.append(f"{n_nonmanifold} non-manifold edges")
    vn, fn, area, varea = vertex_normals_area_weighted(v, f)
    kmax, kmin, curvedness, smooth = principal_directions(v, f, vn, varea, rings=rings)
    for w in warnings:
        log.info("%s: %s", name, w)
    return MeshModel(
        vertices=v, faces=f, face_normals=fn, face_areas=area, vertex_normals=vn,
        vertex_areas=varea, smooth_normals=smooth, kmax=kmax, kmin=kmin, curvedness=curvedness,
        edges=edges,
        face_edges=face_edges, edge_faces=edge_faces, face_map=fmap, bbox_diagonal=diag,
        mean_edge_length=float(el.mean()), max_edge_length=float(el.max()),
        n_components=ncomp, n_boundary_edges=n_boundary, n_nonmanifold_edges=n_nonmanifold,
        input_vertices=n_in_v, input_faces=n_in_f, path=path, warnings=warnings,
        refined=refined,
    )


def load_mesh(path: str, **kwargs) -> MeshModel:
    """Load a mesh file (STL ASCII/binary, OBJ, PLY, OFF) and prepare it."""
    v, f = load_mesh_arrays(path)
    return prepare_arrays(v, f, path=os.fspath(path), **kwargs)


def from_trimesh(mesh, **kwargs) -> MeshModel:
    """Prepare an in-memory ``trimesh.Trimesh`` (e.g. a generated sample)."""
    return prepare_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces), **kwargs)
