"""PNG pictures of a mesh with its sections (matplotlib, Agg backend, headless).

Two views side by side (front-left and back-right), so sections hidden behind the part in one
view show in the other. Used by the CLI ``--plot`` options and by ``make demo``.
"""

from __future__ import annotations

import numpy as np

# a qualitative palette with enough distinct colours for the sets of a part
PALETTE = [
    "#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#9a6324",
    "#469990", "#800000", "#808000", "#000075", "#bfef45", "#ffe119", "#dcbeff", "#fabed4",
    "#aaffc3", "#ffd8b1", "#a9a9a9", "#000000",
]


def set_color(i: int) -> str:
    return PALETTE[i % len(PALETTE)]


def hex_to_rgb(h: str) -> tuple:
    h = h.lstrip("#")
    return tuple(int(h[k:k + 2], 16) / 255.0 for k in (0, 2, 4))


def largest_faces(vertices, faces, max_faces: int) -> np.ndarray:
    """Indices (increasing) of the ``max_faces`` largest faces, or of all when they fit.

    Over a picture's budget the smallest faces go: a dropped sliver is below a pixel, a dropped
    large triangle is a hole the far side shows through (counter.unitsmm's disc, a few long
    triangles beside 75k tiny ones on its screws' threads, looked full of holes when every
    second face was dropped)."""
    f = np.asarray(faces)
    if len(f) <= max_faces:
        return np.arange(len(f))
    t = np.asarray(vertices, dtype=float)[f]
    area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return np.sort(np.argsort(-area, kind="stable")[:max_faces])


def _mesh_collection(vertices, faces, max_faces=12000, light=(0.3, -0.5, 0.8), alpha=0.35,
                     rgb=None, face_rgb=None):
    """A shaded Poly3DCollection; ``rgb`` tints every face, ``face_rgb`` (m, 3) each face."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    f = np.asarray(faces)
    keep = largest_faces(vertices, f, max_faces)
    f = f[keep]
    tri = np.asarray(vertices)[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
    ld = np.asarray(light, dtype=float)
    ld /= np.linalg.norm(ld)
    shade = 0.55 + 0.35 * np.abs(nrm @ ld)
    base = np.ones((len(f), 3))
    if rgb is not None:
        base = base * np.asarray(rgb, dtype=float)[None, :]
    if face_rgb is not None:
        base = np.asarray(face_rgb, dtype=float)[keep]
    col = np.concatenate([base * shade[:, None], np.full((len(f), 1), alpha)], axis=1)
    return Poly3DCollection(tri, facecolors=col, edgecolors="none", linewidths=0)


def _set_view(ax, centre, half: float, elev: float, azim: float, zoom: float) -> None:
    """A cube of side ``2 half`` about ``centre``, seen from (elev, azim), no axes."""
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    try:
        ax.set_box_aspect((1, 1, 1), zoom=zoom)
    except TypeError:  # matplotlib < 3.6 has no zoom
        ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def _split_big_triangles(v, f, max_edge: float, max_faces: int = 30000):
    """Triangles cut in four until their edges are shorter than ``max_edge`` (matplotlib's
    painter's sort draws a CAD tessellation's long triangles in the wrong order), the longest
    first while the ``max_faces`` budget lasts (a tessellation already near it, such as the
    tray's 12k faces, used to get none cut: its plate's far side showed through)."""
    tri = np.asarray(v, dtype=float)[np.asarray(f, dtype=np.int64)]
    while len(tri):
        edge = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).max(axis=1)
        allow = (max_faces - len(tri)) // 3
        big = np.flatnonzero(edge > max_edge)
        if not len(big) or allow <= 0:
            break
        big = big[np.argsort(-edge[big])[:allow]]
        mask = np.zeros(len(tri), dtype=bool)
        mask[big] = True
        big = mask
        t = tri[big]
        m01, m12, m20 = (t[:, 0] + t[:, 1]) / 2, (t[:, 1] + t[:, 2]) / 2, (t[:, 2] + t[:, 0]) / 2
        new = np.concatenate([np.stack([t[:, 0], m01, m20], 1), np.stack([m01, t[:, 1], m12], 1),
                              np.stack([m20, m12, t[:, 2]], 1), np.stack([m01, m12, m20], 1)])
        tri = np.concatenate([tri[~big], new])
    return tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3)


#: Most faces drawn per surface in :func:`plot_comparison` (beyond, every k-th face).
COMPARISON_MAX_FACES = 60000


def plot_comparison(mesh_v, mesh_f, model_v, model_f, path, unexplained_faces=(), title="",
                    views=((22, -60), (22, 120)), dpi=100):
    """The mesh (grey, unexplained faces red) above the built model (blue), same views; PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mv = np.asarray(mesh_v, dtype=float)
    lo, hi = mv.min(axis=0), mv.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
    face_rgb = np.full((len(mesh_f), 3), 0.85)
    bad = np.asarray(list(unexplained_faces), dtype=np.int64)
    if len(bad):
        face_rgb[bad] = (0.9, 0.15, 0.1)
    fig = plt.figure(figsize=(5.2 * len(views), 10.0), dpi=dpi)
    model_v, model_f = _split_big_triangles(model_v, model_f, 0.04 * 2 * half)
    # every face drawn (up to COMPARISON_MAX_FACES): an opaque surface with every k-th face
    # dropped shows its far side through the gaps, which reads as holes in the part
    cap = COMPARISON_MAX_FACES
    rows = ((mv, mesh_f, dict(face_rgb=face_rgb, alpha=1.0, max_faces=cap),
             "mesh (red: not explained)"),
            (model_v, model_f, dict(rgb=(0.45, 0.65, 1.0), alpha=1.0, max_faces=cap), "model"))
    for r, (v, f, style, label) in enumerate(rows):
        for k, (elev, azim) in enumerate(views):
            ax = fig.add_subplot(2, len(views), r * len(views) + k + 1, projection="3d")
            if len(f):
                ax.add_collection3d(_mesh_collection(v, f, **style))
            _set_view(ax, centre, half, elev, azim, zoom=1.3)
            if k == 0:
                ax.set_title(label, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.subplots_adjust(left=0.0, right=1.0, top=0.94, bottom=0.0, wspace=0.0, hspace=0.02)
    fig.savefig(path, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    return path


def plot_sections(vertices, faces, curves, path, title="", legend=None, views=((22, -60),
                  (22, 120)), dpi=110, mesh_alpha=0.35):
    """Draw the mesh in grey and each curve in its colour; save a PNG.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    curves : list of (points (k, 3), closed: bool, color: str, linewidth: float)
    legend : list of (label, color), optional
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    v = np.asarray(vertices, dtype=float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
    fig = plt.figure(figsize=(6.2 * len(views), 6.4), dpi=dpi)
    for k, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1, projection="3d")
        ax.add_collection3d(_mesh_collection(v, faces, alpha=mesh_alpha))
        for pts, closed, color, lw in curves:
            p = np.asarray(pts, dtype=float)
            if closed and len(p) > 2:
                p = np.vstack([p, p[:1]])
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, linewidth=lw)
        _set_view(ax, centre, half, elev, azim, zoom=1.35)
    if title:
        fig.suptitle(title, fontsize=11)
    if legend:
        handles = [Line2D([0], [0], color=c, lw=3) for _, c in legend]
        ncol = 1 if len(legend) <= 12 else 2
        fig.legend(handles, [lab for lab, _ in legend], loc="center right", fontsize=8,
                   ncol=ncol, frameon=False)
        fig.subplots_adjust(left=0.0, right=0.84 if ncol == 1 else 0.76, top=0.93, bottom=0.0,
                            wspace=0.0)
    else:
        fig.subplots_adjust(left=0.0, right=1.0, top=0.93, bottom=0.0, wspace=0.0)
    fig.savefig(path, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    return path


def plot_pcs(model, sections, path, title=""):
    """Sections stage picture: full PCS in blue, partial PCS in brown (as the paper's Fig. 2)."""
    full, partial = "#1f5fbf", "#b5651d"
    lw = 0.9 if len(sections) < 300 else 0.5
    curves = [(s.points, s.closed, full if s.closed else partial, lw) for s in sections]
    nf = sum(1 for s in sections if s.closed)
    legend = [(f"full PCS ({nf})", full), (f"partial PCS ({len(sections) - nf})", partial)]
    return plot_sections(model.vertices, model.faces, curves, path, title=title, legend=legend)


def plot_sets(model, result, path, title=""):
    """Sets picture: the mesh grey, each set's sections in its colour, outliers thin black."""
    curves = []
    legend = []
    for st in result.sets:
        color = st.get("color") or set_color(st["id"])
        for sid in st["section_ids"]:
            s = result.sections[sid]
            curves.append((s.points, s.closed, color, 1.1))
        label = f"set {st['id']}: {len(st['section_ids'])}"
        if st.get("kind") and st["kind"] != "unknown":
            label += f" {st['kind']}"
        legend.append((label, color))
    n_out = int(np.sum(result.outlier))
    if n_out:
        for i in np.flatnonzero(result.outlier):
            s = result.sections[i]
            curves.append((s.points, s.closed, "#00000055", 0.5))
        legend.append((f"outliers: {n_out}", "#888888"))
    return plot_sections(model.vertices, model.faces, curves, path, title=title, legend=legend)
