"""Whole-part composition: occupancy, whole slices, candidates, selection (engine/compose.py)."""

import json
import pickle

import manifold3d as mf
import numpy as np
import pytest
import trimesh
from conftest import shared_mesh
from numpy.testing import assert_allclose

from freecad_pcs.engine import compose, occupancy, slices


def arrays(m):
    mesh = m.to_mesh()
    return np.asarray(mesh.vert_properties)[:, :3].astype(float), np.asarray(mesh.tri_verts)


def plate_part():
    """100 x 60 x 10 plate, four 8 mm through-holes, a 40 x 20 x 5 pocket, a 12 mm boss."""
    m = mf.Manifold.cube([100, 60, 10])
    for x, y in [(10, 10), (90, 10), (10, 50), (90, 50)]:
        m = m - mf.Manifold.cylinder(30, 4, 4, 32).translate([x, y, -10])
    m = m - mf.Manifold.cube([40, 20, 10]).translate([45, 20, 5])
    m = m + mf.Manifold.cylinder(15, 6, 6, 32).translate([22, 30, 10])
    return arrays(m)


def cup_part():
    prof = [[0, 0], [20, 0], [25, 40], [22, 40], [18, 3], [0, 3]]
    return arrays(mf.Manifold.revolve(mf.CrossSection([prof]), 48))


def composed(v, f, **kw):
    v, f = compose.prepare_for_compose(v, f)
    return compose.compose(v, f, params=compose.ComposeParams(**kw))


# -- occupancy ------------------------------------------------------------------------------


@pytest.mark.parametrize("make, volume", [
    (lambda: trimesh.creation.box((10, 20, 3)), 600.0),
    (lambda: trimesh.creation.cylinder(5, 12, sections=64), None),
    (lambda: trimesh.creation.icosphere(4, radius=2.0), None),
])
def test_occupancy_volume(make, volume):
    m = make()
    grid = occupancy.make_grid(m.bounds[0], m.bounds[1], 400_000)
    occ = occupancy.mesh_occupancy(m.vertices, m.faces, grid)
    expected = m.volume if volume is None else volume
    assert_allclose(occ.sum() * grid.cell_volume, expected, rtol=0.06)


def test_occupancy_thin_plate_has_cells_through_its_thickness():
    # a 356 x 3 x 356 tray: every axis gets at least min_cells cells
    m = trimesh.creation.box((356, 3, 356))
    grid = occupancy.make_grid(m.bounds[0], m.bounds[1], 100_000, min_cells=12)
    assert min(grid.shape) >= 12
    occ = occupancy.mesh_occupancy(m.vertices, m.faces, grid)
    assert_allclose(occ.sum() * grid.cell_volume, 356 * 3 * 356, rtol=0.1)


def test_occupancy_survives_a_hole_in_the_mesh():
    # one triangle missing spoils the rays of one axis only: the 2-of-3 vote keeps the answer
    m = trimesh.creation.box((10, 10, 10))
    grid = occupancy.make_grid(m.bounds[0], m.bounds[1], 50_000)
    full = occupancy.mesh_occupancy(m.vertices, m.faces, grid)
    holed = occupancy.mesh_occupancy(m.vertices, m.faces[1:], grid)
    assert occupancy.iou(full, holed) > 0.97


def test_nested_shells_count_by_parity():
    outer = trimesh.creation.cylinder(10, 20, sections=48)
    inner = trimesh.creation.cylinder(6, 30, sections=48)  # a bore shell through it, outward
    v = np.vstack([outer.vertices, inner.vertices])
    f = np.vstack([outer.faces, inner.faces + len(outer.vertices)])
    shells = compose.face_components(f, len(v))
    grid = occupancy.make_grid(v.min(axis=0), v.max(axis=0), 200_000)
    occ = occupancy.mesh_occupancy(v, f, grid, shells)
    tube = np.pi * (10 ** 2 - 6 ** 2) * 20
    # the bore shell is longer than the tube: where it sticks out it counts as material
    stub = np.pi * 6 ** 2 * 10
    assert_allclose(occ.sum() * grid.cell_volume, tube + stub, rtol=0.06)


def test_agreement_of_two_boxes():
    a = trimesh.creation.box((10, 10, 10))
    b = trimesh.creation.box((10, 10, 11))
    r = occupancy.agreement(a.vertices, a.faces, b.vertices, b.faces)
    assert_allclose(r["iou"], 10 / 11, atol=0.01)
    assert_allclose(r["mesh_to_model"]["max"], 0.5, atol=1e-6)
    assert_allclose(r["model_to_mesh"]["max"], 0.5, atol=1e-6)
    # top and bottom of the mesh (1/3 of its area) are 0.5 from the model: unexplained
    assert_allclose(r["unexplained_share"], 1 / 3, atol=0.03)
    same = occupancy.agreement(a.vertices, a.faces, a.vertices, a.faces)
    assert same["iou"] == pytest.approx(1.0)
    assert same["mesh_to_model"]["max"] < 1e-9 and same["unexplained_share"] == 0.0


def test_point_triangle_distance_against_brute_force(rng):
    tri = rng.normal(size=(200, 3, 3))
    p = rng.normal(size=(200, 3)) * 2
    d = occupancy._point_triangle_distance(p, tri[:, 0], tri[:, 1], tri[:, 2])
    # brute force: a fine barycentric grid over each triangle
    s = np.linspace(0, 1, 161)
    u, w = np.meshgrid(s, s)
    ok = u + w <= 1
    u, w = u[ok], w[ok]
    for k in range(0, 200, 20):
        a, b, c = tri[k]
        pts = a + u[:, None] * (b - a) + w[:, None] * (c - a)
        brute = np.linalg.norm(pts - p[k], axis=1).min()
        assert d[k] <= brute + 1e-12
        assert d[k] >= brute - 0.02 * np.linalg.norm(b - a)


# -- slices ---------------------------------------------------------------------------------


def test_slice_loops_of_an_annulus_and_a_box():
    ring = trimesh.creation.annulus(2, 5, 10, sections=64)
    loops, chains = slices.MeshSlicer(ring.vertices, ring.faces).loops([0, 0, 0], [0, 0, 1])
    assert len(loops) == 2 and not chains
    areas = sorted(abs(slices.loop_area(q[:, :2])) for q in loops)
    assert_allclose(areas, [np.pi * 4 * 0.9984, np.pi * 25 * 0.9984], rtol=2e-3)
    # on a consistently wound mesh the material is on the same side of every loop's direction
    # of travel: the outline and the hole run opposite ways round
    signs = [np.sign(slices.loop_area(q[:, :2])) for q in loops]
    assert signs[0] == -signs[1]
    box = trimesh.creation.box((2, 3, 4))
    loops, _ = slices.MeshSlicer(box.vertices, box.faces).loops([0, 0, 0.3], [0, 0, 1])
    assert len(loops) == 1
    assert_allclose(abs(slices.loop_area(loops[0][:, :2])), 6.0, rtol=1e-9)


def test_windowed_slices_equal_whole_mesh_slices():
    # a direction's slices look only at the faces whose span holds the plane (the long faces
    # of a CAD export every time): the same loops, in the same order, as the whole mesh gives
    v, f = compose.prepare_for_compose(*plate_part())
    body = compose._Body(v, f, compose.face_components(f, len(v)), compose.ComposeParams())
    n = 0
    for d in ([0, 0, 1], [1, 0, 0], [0.3, 0.2, 0.93]):
        D = compose._Direction(0, np.asarray(d) / np.linalg.norm(d), body, compose.ComposeParams())
        long_faces = []
        for short in (D._short, 0.01 * D._short):  # as built, and most faces "long"
            D._index_spans(short)
            long_faces.append(len(D._long))
            for t in np.linspace(D.tmin, D.tmax, 23):
                whole = body.slicer.loops_from_distances(D.t_all - t)
                fast = body.slicer.loops_from_distances(D.t_all, faces=D._crossing_faces(t),
                                                        level=t)
                for a, b in zip(whole, fast):
                    assert len(a) == len(b)
                    assert all(np.array_equal(x, y) for x, y in zip(a, b))
                n += len(whole[0])
                # exactly the crossed faces, increasing, whatever the span classes
                crossed = np.flatnonzero((D._fmin < t) & (D._fmax >= t))
                assert np.array_equal(D._crossing_faces(t), crossed)
            assert len(D._classes) >= (2 if short < D._short else 1)
        assert long_faces[1] > long_faces[0]
    assert n > 80


def test_raster_even_odd_fill():
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    hole = np.array([[3, 3], [3, 7], [7, 7], [7, 3]], float)
    r = slices.Raster.frame([-1, -1], [11, 11], 600).filled([sq, hole])
    assert_allclose(r.area, 100 - 16, rtol=0.01)
    assert r.contains([[1, 1]])[0] and not r.contains([[5, 5]])[0]
    assert not r.contains([[50, 50]])[0]


# -- the composition ------------------------------------------------------------------------


def test_plate_is_a_base_pad_with_holes_a_pocket_and_a_boss():
    m = composed(*plate_part())
    (body,) = m["bodies"]
    feats = body["features"]
    assert body["iou"] > 0.95
    base = feats[0]
    assert base["name"] == "Pad base" and base["role"] == "add" and base["type"] == "extrude"
    assert_allclose(base["length"], 10, rtol=1e-6)
    # the four through-holes are holes of the base sketch, as a designer draws them
    circles = [lp for lp in base["loops"] if (lp["primitive"] or {}).get("type") == "circle"]
    assert len(circles) == 4
    assert_allclose(sorted(c["primitive"]["radius"] for c in circles), [4] * 4, rtol=0.01)
    cuts = [f for f in feats if f["role"] == "cut"]
    adds = [f for f in feats[1:] if f["role"] == "add"]
    assert len(cuts) == 1 and len(adds) == 1
    # the pocket is 5 deep (plus the run-out into the air above it)
    assert 5.0 <= cuts[0]["length"] <= 5.0 + 0.02 * 25
    assert adds[0]["name"] == "Pad boss"


def test_cup_is_one_revolution():
    m = composed(*cup_part())
    (body,) = m["bodies"]
    assert body["iou"] > 0.95
    assert len(body["features"]) == 1
    rev = body["features"][0]
    assert rev["type"] == "revolve" and rev["role"] == "add"
    pts = np.vstack([lp["points2d"] for lp in rev["loops"]])
    assert pts[:, 0].min() >= 0  # (r, z): the half profile
    assert_allclose(pts[:, 0].max(), 25 * np.cos(np.pi / 48), rtol=0.01)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_gives_the_same_features_scaled(scale):
    v, f = plate_part()
    a = composed(v, f)
    b = composed(v * scale, f)
    fa, fb = a["bodies"][0]["features"], b["bodies"][0]["features"]
    assert [x["name"] for x in fa] == [x["name"] for x in fb]
    assert [len(x["loops"]) for x in fa] == [len(x["loops"]) for x in fb]
    assert_allclose([x.get("length", 0) * scale for x in fa], [x.get("length", 0) for x in fb],
                    rtol=1e-6)
    assert_allclose(a["iou"], b["iou"], atol=1e-9)


def test_two_separate_parts_are_two_bodies():
    v1, f1 = arrays(mf.Manifold.cube([10, 10, 10]))
    v2, f2 = arrays(mf.Manifold.cylinder(10, 3, 3, 32).translate([30, 0, 0]))
    m = composed(np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)]))
    assert len(m["bodies"]) == 2
    assert all(b["iou"] > 0.9 for b in m["bodies"])


def test_same_input_same_model():
    v, f = plate_part()
    a, b = composed(v, f), composed(v, f)
    a.pop("seconds")
    b.pop("seconds")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_open_shell_gives_a_body_without_features():
    # a single square sheet encloses nothing: no feature, a note, no crash
    sheet = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    m = compose.compose(sheet.vertices, sheet.faces)
    assert m["bodies"][0]["features"] == [] and "note" in m["bodies"][0]


@pytest.mark.parametrize("name, min_iou", [("real/1002_tray_bottom.STL", 0.95),
                                           ("real/ADIS16480.STL", 0.95),
                                           ("real/round.stl", 0.95)])
def test_real_cad_exports(name, min_iou):
    from freecad_pcs.engine.meshprep import load_mesh_arrays

    m = composed(*load_mesh_arrays(shared_mesh(name)))
    assert m["iou"] >= min_iou
    assert m["bodies"][0]["features"][0]["name"] in ("Pad base", "Revolution body")


def test_agreement_of_a_model_whose_faces_share_no_vertices():
    # a CAD tessellation (MeshPart) may repeat the vertices of every BRep face: the model is
    # counted as one outward solid (non-zero winding), not shell by shell (regression: IoU 0.31
    # for a model that matched its mesh within 0.6 % of the diagonal)
    a = trimesh.creation.box((10, 10, 10))
    tri = a.vertices[a.faces]
    v = tri.reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    r = occupancy.agreement(a.vertices, a.faces, v, f)
    assert r["iou"] == pytest.approx(1.0)


def test_cap_heights_are_kept_as_measured():
    # regression (review): breakpoints were rounded to a grid of 0.1 % of the extent, so a
    # 10 mm plate under a boss reaching z = 24.3 became a 10.0116 Pad
    m = mf.Manifold.cube([40, 40, 10]) + mf.Manifold.cube([10, 10, 14.3]).translate([15, 15, 10])
    model = composed(*arrays(m))
    base = model["bodies"][0]["features"][0]
    assert base["name"] == "Pad base"
    assert base["length"] == pytest.approx(10.0, abs=1e-9)


def test_residual_directions_are_not_crowded_out_by_set_directions():
    # regression (review): the sets' directions came first and used up the extra places
    sets = [{"id": k, "kind": "extrusion", "n_sections": 10,
             "params": {"direction": list(d)}}
            for k, d in enumerate([(1, 0.3, 0), (0.3, 1, 0.2), (0.2, 0.1, 1), (1, 1, 1)])]
    resid = np.array([1.0, -1.0, 0.5]) / 1.5
    v, f = compose.prepare_for_compose(*plate_part())
    m = compose.compose(v, f, sets=sets, extra_directions=[(resid, "residual round 1")])
    sources = [d["source"] for d in m["bodies"][0]["directions"]]
    assert any("residual round 1" in s for s in sources)


def test_a_residual_direction_goes_to_the_body_its_sections_are_in():
    """Two blocks 100 apart: a residual direction found at the first is the first's only (the
    counter's screws were sliced along its disc's residual directions: 40 % of its stage)."""
    a = trimesh.creation.box((10, 10, 10))
    b = trimesh.creation.box((10, 10, 12))  # not the first moved (that would be its copy)
    b.apply_translation([100.0, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    v, f = compose.prepare_for_compose(both.vertices, both.faces)
    d = np.array([1.0, -1.0, 0.5]) / 1.5
    at_a = np.array([[1.0, 2.0, 0.0], [-2.0, 1.0, 3.0]])
    m = compose.compose(v, f, extra_directions=[(d, "residual round 1", at_a)])
    sources = [[x["source"] for x in bd["directions"]] for bd in m["bodies"]]
    def x_of(bd):  # the first loop's centre, in the model (on its plane: a face of the box)
        ft = bd["features"][0]
        pl = ft["plane"]
        o, n, xd = (np.asarray(pl[k], dtype=float) for k in ("origin", "normal", "xdir"))
        q = np.asarray(ft["loops"][0]["points2d"], dtype=float)
        u, w = 0.5 * (q.min(axis=0) + q.max(axis=0))
        return float((o + u * xd + w * np.cross(n, xd))[0])

    centres = [x_of(bd) for bd in m["bodies"]]
    assert abs(abs(centres[0] - centres[1]) - 100.0) < 1e-6  # one body each
    first, second = (0, 1) if centres[0] < centres[1] else (1, 0)
    assert any("residual round 1" in s for s in sources[first])
    assert not any("residual round 1" in s for s in sources[second])
    # without points it is everyone's, as before
    m = compose.compose(v, f, extra_directions=[(d, "residual round 1")])
    assert all(any("residual round 1" in s for s in [x["source"] for x in bd["directions"]])
               for bd in m["bodies"])


def test_agreement_counts_overlapping_bodies_as_their_union():
    # regression (review): every shell was combined by parity, so two overlapping solids
    # cancelled where they meet
    a = trimesh.creation.box((10, 10, 10))
    b = trimesh.creation.box((10, 10, 10))
    b.apply_translation((5, 0, 0))
    v = np.vstack([a.vertices, b.vertices])
    f = np.vstack([a.faces, b.faces + len(a.vertices)])
    union = trimesh.creation.box((15, 10, 10))
    union.apply_translation((2.5, 0, 0))
    r = occupancy.agreement(v, f, union.vertices, union.faces)
    assert r["iou"] > 0.97


def test_free_form_loops_are_simplified_to_a_fraction_of_a_grid_cell():
    # a wavy (neither lines nor arcs) 400-point profile, extruded: its Pad's loop is thinned
    # to within a quarter cell, which the agreement cannot see
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    r = 30 + 3 * np.sin(7 * t) + 1.5 * np.sin(13 * t)
    prof = np.column_stack([r * np.cos(t), r * np.sin(t)])
    v, f = arrays(mf.Manifold.extrude(mf.CrossSection([prof]), 10))
    fine = composed(v, f, free_simplify=0.0)
    coarse = composed(v, f)
    n_fine = [len(lp["points2d"]) for ft in fine["bodies"][0]["features"] for lp in ft["loops"]]
    n_coarse = [len(lp["points2d"]) for ft in coarse["bodies"][0]["features"]
                for lp in ft["loops"]]
    assert len(n_fine) == len(n_coarse) == 1
    assert n_coarse[0] < 0.6 * n_fine[0]
    assert coarse["iou"] > 0.97
    assert abs(coarse["iou"] - fine["iou"]) < 0.005
    # the thinned loop stays within the tolerance of the exact profile
    loop = np.asarray(coarse["bodies"][0]["features"][0]["loops"][0]["points2d"])
    area = 0.5 * abs(np.dot(loop[:, 0], np.roll(loop[:, 1], -1))
                     - np.dot(loop[:, 1], np.roll(loop[:, 0], -1)))
    exact = 0.5 * abs(np.dot(prof[:, 0], np.roll(prof[:, 1], -1))
                      - np.dot(prof[:, 1], np.roll(prof[:, 0], -1)))
    assert abs(area - exact) < 0.01 * exact


@pytest.mark.parametrize("seed", [0, 2])
def test_a_wobbly_scan_outline_is_lines_and_arcs(seed):
    # a scanned outline wobbles (here 0.25 % of its size, at 37 and 53 waves a turn) more than
    # its point-to-point noise says: no chain fits within that noise, and the Pad's loop was
    # left a polyline of ~70 edges; now lines and arcs within the quarter cell the thinning
    # accepts anyway, the points thinned as before
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    r = (30 + 4 * np.sin(3 * t + rng.uniform(0, 6)) + 2 * np.cos(5 * t)
         + 0.1 * np.sin(37 * t) + 0.08 * np.sin(53 * t + 1))
    prof = np.column_stack([r * np.cos(t), r * np.sin(t)]) + rng.normal(0, 0.02, (600, 2))
    v, f = arrays(mf.Manifold.extrude(mf.CrossSection([prof]), 10))
    m = composed(v, f)
    (ft,) = m["bodies"][0]["features"]
    (lp,) = ft["loops"]
    prim = lp["primitive"]
    assert prim is not None and prim["type"] == "polygon"
    assert 6 <= len(prim["segments"]) <= 24
    assert {sg["type"] for sg in prim["segments"]} <= {"line", "arc"}
    assert len(lp["points2d"]) < 150  # thinned, not the 600 points
    size = float(np.ptp(prof, axis=0).max())
    assert prim["fit_error"] < 0.003 * size
    assert m["iou"] > 0.99


def test_a_cache_shared_by_calls_gives_the_same_model():
    v, f = compose.prepare_for_compose(*plate_part())
    params = compose.ComposeParams()
    plain = compose.compose(v, f, params=params)
    cache = {}
    first = compose.compose(v, f, params=params, cache=cache)
    assert any(k[0] == "direction" for k in cache) and ("body", 0) in cache
    # a second call with one more direction reuses the others (and their candidates)
    extra = [(np.array([0.0, 0.6, 0.8]), "residual round 1")]
    again = compose.compose(v, f, params=params, cache=cache, extra_directions=extra)
    fresh = compose.compose(v, f, params=params, extra_directions=extra)
    for a, b in ((plain, first), (again, fresh)):
        a, b = dict(a), dict(b)
        a.pop("seconds"), b.pop("seconds")
        assert json.dumps(a, sort_keys=True, default=str) == json.dumps(
            b, sort_keys=True, default=str)


def test_loop_checks_in_the_engine():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    bowtie = np.array([[0, 0], [10, 10], [10, 0], [0, 10]], float)
    assert not slices.self_intersects(square) and slices.self_intersects(bowtie)
    inner = square * 0.5 + 2.5
    assert not slices.loops_cross(square, inner)
    assert slices.loops_cross(square, inner + 5.0)
    # a wavy loop thinned well below its waves' size stays a simple loop
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    r = 20 + 3 * np.sin(9 * t)
    blob = np.column_stack([r * np.cos(t), r * np.sin(t)])
    assert not slices.self_intersects(compose.simplify_loop(blob, 0.05))


def test_comparison_picture_splits_the_longest_triangles_within_its_budget(tmp_path):
    from freecad_pcs.engine import plot

    # 13,000 triangles: 12,000 small, 1,000 long slivers across the part
    rng = np.random.default_rng(0)
    small = rng.uniform(0, 1, size=(12_000, 1, 3)) + rng.uniform(0, 0.01, size=(12_000, 3, 3))
    long_ = np.zeros((1000, 3, 3))
    long_[:, 1, 0] = 100.0
    long_[:, 2, 1] = rng.uniform(0.1, 1.0, 1000)
    tri = np.concatenate([small, long_])
    v, f = tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3)
    sv, sf = plot._split_big_triangles(v, f, max_edge=10.0)
    assert len(tri) < len(sf) <= 30_000  # split although 4x the count is over the budget
    edges = np.linalg.norm(sv[sf] - np.roll(sv[sf], -1, axis=1), axis=2).max(axis=1)
    assert edges.max() < 100.0  # every long sliver was cut at least once
    path = plot.plot_comparison(v, f, sv, sf, str(tmp_path / "c.png"))
    assert (tmp_path / "c.png").stat().st_size > 10_000 and path


def test_a_picture_over_its_face_budget_keeps_the_largest_faces():
    from freecad_pcs.engine import plot

    # 100 large triangles among 5,000 slivers: with room for 1,000 faces every large one stays
    rng = np.random.default_rng(1)
    tiny = rng.uniform(0, 1, size=(5000, 1, 3)) + rng.uniform(0, 1e-3, size=(5000, 3, 3))
    big = rng.uniform(0, 1, size=(100, 1, 3)) + rng.uniform(0, 1.0, size=(100, 3, 3))
    tri = np.concatenate([tiny[:2500], big, tiny[2500:]])
    v, f = tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3)
    keep = plot.largest_faces(v, f, 1000)
    assert len(keep) == 1000 and np.all(np.diff(keep) > 0)
    assert set(range(2500, 2600)) <= set(keep.tolist())
    assert_allclose(plot.largest_faces(v, f, 10**6), np.arange(len(f)))


def test_contour_loops_of_a_sampled_ring():
    # a ring (radii 4 and 10) sampled every 0.5 as the share of each cell inside it
    x = np.arange(-15, 15.01, 0.5)
    X, Y = np.meshgrid(x, x, indexing="ij")
    R = np.hypot(X, Y)
    share = np.clip(10 - R + 0.5, 0, 1) * np.clip(R - 4 + 0.5, 0, 1)
    loops = slices.contour_loops(share, [-15, -15], [0.5, 0.5])
    areas = sorted(slices.loop_area(q) for q in loops)
    # the outline counter-clockwise, the hole clockwise, both within a fraction of a cell
    assert len(loops) == 2 and areas[0] < 0 < areas[1]
    assert_allclose(areas, [-np.pi * 16, np.pi * 100], rtol=0.01)
    for q, r in zip(sorted(loops, key=slices.loop_area), (4.0, 10.0)):
        assert_allclose(np.hypot(q[:, 0], q[:, 1]), r, atol=0.01)
    # a saddle (two inside samples touching at a corner) is one region, not two
    two = np.zeros((4, 4))
    two[1, 1] = two[2, 2] = 1.0
    assert len(slices.contour_loops(two, [0, 0], [1, 1])) == 1
    assert slices.contour_loops(np.zeros((3, 3)), [0, 0], [1, 1]) == []
    # the region reaches the array's edge: the loop closes along it
    edge = slices.contour_loops(np.ones((3, 2)), [0, 0], [1, 1])
    assert len(edge) == 1 and slices.loop_area(edge[0]) > 0


def screw_part(twist=360.0 * 10):
    """A crude single-start thread (a circle 0.6 off the axis, twisted ten turns over 20 mm:
    pitch 2, right-handed for a positive twist) under a round head: every section is a circle,
    none about the axis."""
    circle = mf.CrossSection.circle(3.0, 48).translate([0.6, 0.0])
    shank = mf.Manifold.extrude(circle, 20.0, 320, twist)
    head = mf.Manifold.cylinder(3.0, 5.0, 5.0, 48).translate([0, 0, 20.0])
    return arrays(shank + head)


def _z_direction(v, f):
    p = compose.ComposeParams()
    body = compose._Body(v, f, compose.group_bodies(v, f, compose.face_components(f, len(v)),
                                                    p.min_body_share)[0], p)
    D = compose._Direction(0, np.array([0, 0, 1.0]), body, p, "z")
    D.build_layers()
    return body, D, p


def test_a_thread_is_a_core_and_a_helix():
    v, f = compose.prepare_for_compose(*screw_part())
    body, D, p = _z_direction(v, f)
    cands = D.revolve_candidates(p)
    assert [c.what for c in cands] == ["revolution", "revolution", "threaded revolution"]
    assert cands[1].source.startswith("cells inside over half a turn")

    def iou(c):
        st = np.zeros(len(body.occ), dtype=bool)
        st[c.idx] = True
        return occupancy.iou(st, body.occ)

    meridian, majority, threaded = (iou(c) for c in cands)
    # the majority profile beats one meridian; the core with its helix beats both
    assert majority > meridian + 0.02 and majority > 0.8
    assert threaded > majority + 0.08 and threaded > 0.93
    # the majority profile is a plain shank under the head, at about the radius the thread
    # fills half of the turn at (sqrt(3^2 - 0.6^2) = 2.94), from the axis (r = 0) out
    pts = np.vstack(cands[1].loops2d)
    assert pts[:, 0].min() == 0.0
    shank = pts[(pts[:, 1] > 2) & (pts[:, 1] < 18), 0]
    assert_allclose(np.median(shank[shank > 0]), 2.94, atol=0.25)
    hx = cands[2].helix
    assert_allclose(hx["pitch"], 2.0, rtol=0.005)
    assert hx["left_handed"] is False
    tooth = hx["loops2d"][0]
    # the tooth reaches out to the crest (3.6) and into the core; narrower than the pitch
    assert_allclose(tooth[:, 0].max(), 3.6, atol=0.3)
    assert tooth[:, 0].min() < 2.4 and np.ptp(tooth[:, 1]) < hx["pitch"]
    assert hx["height"] > 15
    # the composition: Revolution body (the core), then its Helix thread, pitch snapped
    m = composed(*screw_part())
    feats = m["bodies"][0]["features"]
    assert [ft["type"] for ft in feats[:2]] == ["revolve", "helix"]
    assert feats[1]["name"] == "Helix thread" and feats[1]["pitch"] == 2.0
    assert feats[1]["left_handed"] is False and m["iou"] > 0.93


def test_a_left_handed_thread():
    v, f = compose.prepare_for_compose(*screw_part(twist=-360.0 * 8))
    body, D, p = _z_direction(v, f)
    (thread,) = [c for c in D.revolve_candidates(p) if c.helix is not None]
    assert thread.helix["left_handed"] is True
    assert_allclose(thread.helix["pitch"], 2.5, rtol=0.005)


def test_a_turned_part_keeps_its_meridian_profile():
    # the cup's meridian is its profile: no majority revolution, no thread
    v, f = compose.prepare_for_compose(*cup_part())
    body, D, p = _z_direction(v, f)
    assert [c.source.split(" about")[0] for c in D.revolve_candidates(p)] == [
        "concentric circles"]


def test_a_small_body_pays_more_for_a_feature():
    big = trimesh.creation.box((100, 100, 10))
    mid = trimesh.creation.box((50, 50, 10)).apply_translation((200, 0, 0))
    tiny = trimesh.creation.box((8, 8, 10)).apply_translation((400, 0, 0))
    m = trimesh.util.concatenate([big, mid, tiny])
    v, f = compose.prepare_for_compose(np.asarray(m.vertices), np.asarray(m.faces))
    p = compose.ComposeParams()
    groups = compose.group_bodies(v, f, compose.face_components(f, len(v)), p.min_body_share)
    vols = [abs(trimesh.Trimesh(v, f[np.concatenate(g)]).volume) for g in groups]
    costs = dict(zip(np.round(vols).astype(int), compose._feature_costs(v, f, groups, p)))
    # sqrt of the volume ratio: 1 for the largest, 2 for a quarter of it, at most 10
    assert_allclose(costs[100000], p.feature_cost)
    assert_allclose(costs[25000], 2 * p.feature_cost)
    assert_allclose(costs[640], compose.SMALL_BODY_COST * p.feature_cost)  # 12.5x: clipped


def test_a_boss_on_a_shaft_is_not_in_its_meridian():
    # the tee: a cylinder along x with a boss up z; a meridian through the boss made the
    # cylinder's revolution a disc three times its volume (and agreed better on the grid
    # than the cylinder's own profile, which leaves the boss out)
    from freecad_pcs.engine.samples import make_sample

    s = make_sample("tee")
    v, f = compose.prepare_for_compose(np.asarray(s.mesh.vertices), np.asarray(s.mesh.faces))
    p = compose.ComposeParams()
    body = compose._Body(v, f, compose.group_bodies(v, f, compose.face_components(f, len(v)),
                                                    p.min_body_share)[0], p)
    D = compose._Direction(0, np.array([1.0, 0, 0]), body, p, "x")
    D.build_layers()
    (rev,) = D.revolve_candidates(p)
    r = np.vstack(rev.loops2d)[:, 0]
    assert_allclose(r.max(), 10.0, rtol=0.01)  # the shaft's radius, not the boss's height


def test_two_workers_give_the_same_model(monkeypatch):
    """The directions' layers and candidates over two forked processes
    (``compose(workers=2)``): the same model, byte for byte, as in one."""
    v, f = plate_part()
    v, f = compose.prepare_for_compose(v, f)
    one = compose.compose(v, f)
    calls = []
    real = compose.fork_map

    def counting(fn, n, workers, **kw):
        calls.append((getattr(fn, "func", fn).__name__, n, workers))
        return real(fn, n, workers, **kw)

    monkeypatch.setattr(compose, "fork_map", counting)
    two = compose.compose(v, f, workers=2)
    # the directions and the selected loops did go to two workers
    jobs = {name: (n, w) for name, n, w in calls}
    assert jobs["_direction_job"][0] >= 3 and jobs["_direction_job"][1] == 2
    assert jobs["_loop_job"][0] >= 2 and jobs["_loop_job"][1] == 2
    one.pop("seconds")
    two.pop("seconds")
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)


def test_own_directions_computed_ahead_give_the_same_model():
    """The mesh's own directions' layers and candidates computed ahead
    (:func:`compose.own_direction_jobs`, the pipeline's work in a child while the sections are
    found): the same model byte for byte, the directions' evidence brought up to date when a
    set found one too ("normals, set 7"), and none computed again."""
    v, f = compose.prepare_for_compose(*plate_part())
    sets = [{"id": 7, "kind": "extrusion", "n_sections": 12,
             "params": {"direction": [0.0, 0.0, 1.0]}}]
    p = compose.ComposeParams(set_features=False)
    plain = compose.compose(v, f, sets, p)
    ahead = compose.own_direction_jobs(v, f, p)
    assert len(ahead) >= 2
    sources = [D.evidence for D, _ in ahead.values()]
    assert not any("set 7" in s for s in sources)
    # sent back from a child: pickled and loaded, without their body
    ahead = pickle.loads(pickle.dumps(ahead))
    computed = []
    real = compose._Direction.build_layers

    def counting(self):
        computed.append(self.evidence)
        return real(self)

    cache = {}
    compose._Direction.build_layers = counting
    try:
        got = compose.compose(v, f, sets, p, cache=cache, ahead=ahead)
    finally:
        compose._Direction.build_layers = real
    assert computed == []  # every direction came from ahead (the set's is the plate's normal)
    assert any("set 7" in D.evidence for D, _ in
               (val for key, val in cache.items() if key[0] == "direction"))
    assert any("set 7" in ft["source"] for b in got["bodies"] for ft in b["features"])
    plain.pop("seconds")
    got.pop("seconds")
    assert json.dumps(plain, sort_keys=True) == json.dumps(got, sort_keys=True)
    # the raw arrays prepared in the child give the same jobs
    raw = compose.own_direction_jobs(*plate_part(), p, prepare=True)
    assert set(raw) == set(compose.own_direction_jobs(v, f, p))


def _turned(v, angle_deg, move):
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    return v @ rot.T + np.asarray(move, dtype=float), rot


def test_a_part_placed_again_is_composed_once_and_moved():
    """Three plates with holes, the second and third the first's triangles turned and moved
    (as a CAD export of one part placed three times): the first is composed; the others are
    ``copy_of`` it, their features its features moved (planes turned, lengths alike)."""
    v0, f0 = plate_part()
    v1, rot1 = _turned(v0, 30.0, [250.0, 0.0, 0.0])
    v2, _ = _turned(v0, -90.0, [0.0, 300.0, 20.0])
    v = np.vstack([v0, v1, v2])
    f = np.vstack([f0, f0 + len(v0), f0 + 2 * len(v0)])
    m = composed(v, f)
    b0, b1, b2 = m["bodies"]
    assert "copy_of" not in b0 and b1["copy_of"] == b0["id"] and b2["copy_of"] == b0["id"]
    assert len(b1["features"]) == len(b0["features"]) >= 3
    # each copy's move takes the composed plate's vertices onto another plate's
    from scipy.spatial import cKDTree

    parts = (v0, v1, v2)
    pairs = []
    for b in (b1, b2):
        rot = np.asarray(b["transform"]["rotation"])
        move = np.asarray(b["transform"]["translation"])
        pairs += [(i, k) for i in range(3) for k in range(3) if i != k and cKDTree(
            parts[k]).query(parts[i] @ rot.T + move)[0].max() < 1e-6]
        for a, c in zip(b0["features"], b["features"]):
            assert (a["name"], a["type"], a["role"]) == (c["name"], c["type"], c["role"])
            assert a.get("length") == c.get("length") and a["loops"] == c["loops"]
            np.testing.assert_allclose(c["plane"]["normal"],
                                       rot @ np.asarray(a["plane"]["normal"]), atol=1e-12)
            np.testing.assert_allclose(c["plane"]["origin"],
                                       rot @ np.asarray(a["plane"]["origin"]) + move, atol=1e-9)
    # one source plate (the composed one) onto each of the two others
    assert len(pairs) == 2 and pairs[0][0] == pairs[1][0] and pairs[0][1] != pairs[1][1]
    ids = [ft["id"] for b in m["bodies"] for ft in b["features"]]
    assert len(set(ids)) == len(ids)
    assert m["iou"] == pytest.approx(b0["iou"], abs=1e-9)  # three times the same agreement


def test_a_mirror_image_or_another_part_is_not_a_copy():
    v0, f0 = plate_part()
    mirrored = v0 * np.array([-1.0, 1.0, 1.0]) + [300.0, 0.0, 0.0]
    bigger = v0 * 1.01 + [0.0, 200.0, 0.0]
    v = np.vstack([v0, mirrored, bigger])
    f = np.vstack([f0, f0[:, ::-1] + len(v0), f0 + 2 * len(v0)])
    m = composed(v, f)
    assert len(m["bodies"]) == 3
    assert all("copy_of" not in b for b in m["bodies"])


def test_a_copy_of_a_body_without_inside_is_one_too():
    """An open shell (half a tube's wall: no inside) placed twice, and a box: the copy of the
    shell is a copy without features too (its master had no entry to copy: KeyError)."""
    w = trimesh.creation.cylinder(20.0, 60.0, sections=64)
    keep = (np.abs(w.face_normals[:, 2]) < 0.5) & (w.triangles_center[:, 0] > 0)
    w = trimesh.Trimesh(w.vertices, w.faces[keep], process=False)
    w.remove_unreferenced_vertices()
    box = trimesh.creation.box((10, 10, 10))
    wv, wf = np.asarray(w.vertices), np.asarray(w.faces)
    bv, bf = np.asarray(box.vertices), np.asarray(box.faces)
    v = np.vstack([bv, wv - [200.0, 0.0, 0.0], wv + [200.0, 0.0, 0.0]])
    f = np.vstack([bf, wf + len(bv), wf + len(bv) + len(wv)])
    m = compose.compose(v, f)  # already one winding per shell: no clean-up reorders them
    assert len(m["bodies"]) == 3
    empty = [b for b in m["bodies"] if not b["features"]]
    assert len(empty) == 2 and sum(b.get("copy_of") is not None for b in empty) == 1
    assert all(b.get("note") == "no enclosed volume found" for b in empty)
    assert any(b["features"] for b in m["bodies"])  # the box


def test_rigid_map_refuses_a_mirror_image():
    v0, _ = plate_part()
    assert compose._rigid_map(v0, v0 @ np.diag([1.0, -1.0, 1.0]).T + 5.0) is None
    got = compose._rigid_map(v0, v0 + [5.0, 0.0, 0.0])
    assert got is not None and np.allclose(got[0], np.eye(3)) and np.allclose(got[1], [5, 0, 0])


def test_a_revolved_circle_is_fitted_to_the_vertices_of_its_torus():
    # an elbow (R 39, r 8, 90 degrees about z from the xz plane) as a CAD export's vertices in
    # float32, its set's profile the section's circle on the facets' chords (r 7.96, R 38.95,
    # the axis 0.05 degrees off): the torus fitted to the vertices gives the designed tube and
    # bend radii, the axis and sketch plane the world's, and the sweep 90 degrees
    from types import SimpleNamespace

    th, ph = np.meshgrid(np.radians(np.linspace(0.0, 90.0, 25)),
                         np.linspace(0, 2 * np.pi, 32, endpoint=False))
    rho = 39.0 + 8.0 * np.cos(ph)
    v = np.column_stack([(rho * np.cos(th)).ravel(), (rho * np.sin(th)).ravel(),
                         (8.0 * np.sin(ph) + 5.0).ravel()]).astype(np.float32)
    tilt = np.radians(0.05)
    feat = {"type": "revolve", "angle": 90.03,
            "plane": {"origin": [0.01, 0.0, 5.0], "normal": [0.0, -np.cos(tilt), np.sin(tilt)],
                      "xdir": [1.0, 0.0, 0.0]},
            "loops": [{"points2d": [], "primitive": {"type": "circle", "center2d": [38.95, 0.0],
                                                     "radius": 7.96, "fit_error": 0.03}}]}
    feat["plane"]["normal"] = list(np.cross(feat["plane"]["xdir"],
                                            [0.0, np.sin(tilt), np.cos(tilt)]))
    compose._fit_revolved_circle(feat, SimpleNamespace(v=v.astype(float)))
    prim = feat["loops"][0]["primitive"]
    assert prim["radius"] == pytest.approx(8.0, abs=1e-5)
    assert prim["center2d"][0] == pytest.approx(39.0, abs=1e-5)
    assert feat["plane"]["origin"][2] + prim["center2d"][1] == pytest.approx(5.0, abs=1e-5)
    assert prim["fit_error"] < 1e-5
    assert feat["plane"]["xdir"] == [1.0, 0.0, 0.0]
    assert feat["plane"]["normal"] == [0.0, -1.0, 0.0]  # right-handed: n x xdir = the axis
    assert np.cross(feat["plane"]["normal"], feat["plane"]["xdir"]).tolist() == [0, 0, 1]
    assert len(feat["loops"][0]["points2d"]) == 64
    assert feat["angle"] == pytest.approx(90.0, abs=1e-4)
    compose.snap_features([feat], 100.0)
    assert feat["angle"] == 90.0 and prim["radius"] == 8.0
    # a circle the vertices do not fit better (a scan's noise larger than its sections'
    # error) is left as it was
    noisy = v + np.random.default_rng(0).normal(0, 0.5, v.shape)
    feat2 = {"type": "revolve", "angle": 90.0, "plane": {"origin": [0.0, 0.0, 5.0],
             "normal": [0.0, -1.0, 0.0], "xdir": [1.0, 0.0, 0.0]},
             "loops": [{"points2d": [], "primitive": {"type": "circle", "center2d": [39.0, 0.0],
                                                      "radius": 8.0, "fit_error": 0.01}}]}
    compose._fit_revolved_circle(feat2, SimpleNamespace(v=noisy))
    assert feat2["loops"][0]["primitive"]["radius"] == 8.0
    # the elbow on the other side of its profile's plane (-90 to 0 degrees: the Revolution
    # would turn away from it) is not fitted, nor is its plane moved
    mirrored = v.astype(float) * np.array([1.0, -1.0, 1.0])
    feat3 = {"type": "revolve", "angle": 90.0, "plane": {"origin": [0.0, 0.0, 5.0],
             "normal": [0.0, -1.0, 0.0], "xdir": [1.0, 0.0, 0.0]},
             "loops": [{"points2d": [], "primitive": {"type": "circle", "center2d":
                                                      [38.95, 0.0], "radius": 7.96,
                                                      "fit_error": 0.03}}]}
    compose._fit_revolved_circle(feat3, SimpleNamespace(v=mirrored))
    assert feat3["loops"][0]["primitive"]["radius"] == 7.96
    assert feat3["plane"]["origin"] == [0.0, 0.0, 5.0]


@pytest.mark.parametrize("hand", [1.0, -1.0])
def test_a_coils_profile_is_the_circle_of_its_wire(hand):
    # a spring's wire (coil radius 30, wire 3, pitch 13, three turns, either hand) as the
    # vertices of a circle swept along the helix; the set's profile is its sections' mean,
    # wobbling by 3 % of the wire's radius (drawn as 40 lines): unwound along the helix the
    # vertices give the wire's circle, and the loop becomes that circle
    from types import SimpleNamespace

    th, ph = np.meshgrid(np.linspace(0.0, 6 * np.pi, 400), np.linspace(0, 2 * np.pi, 24,
                                                                          endpoint=False))
    rho = 30.0 + 3.0 * np.cos(ph)
    h = 3.0 * np.sin(ph) + hand * 13.0 * th / (2 * np.pi)
    v = np.column_stack([(rho * np.cos(th)).ravel(), (rho * np.sin(th)).ravel(), h.ravel()])
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    wob = 3.0 * (1 + 0.04 * np.sin(5 * t))
    prof = np.column_stack([30.0 + wob * np.cos(t), wob * np.sin(t)])
    # the sketch plane holds the axis (its V axis, +z) and the profile at +x
    plane = {"origin": [0.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0], "xdir": [1.0, 0.0, 0.0]}
    feat = {"type": "helix", "pitch": 13.0, "height": 39.0, "left_handed": hand < 0,
            "plane": plane, "loops": [{"points2d": prof.tolist(), "primitive": None}]}
    compose._fit_helix_circle(feat, SimpleNamespace(v=v))
    prim = feat["loops"][0]["primitive"]
    assert prim["type"] == "circle"
    assert prim["radius"] == pytest.approx(3.0, abs=1e-9)
    assert prim["center2d"] == pytest.approx([30.0, 0.0], abs=1e-9)
    assert len(feat["loops"][0]["points2d"]) == 64
    # vertices off any wire (noise of 5 % of its radius) leave the profile as it was
    noisy = v + np.random.default_rng(1).normal(0, 0.15, v.shape)
    feat["loops"] = [{"points2d": prof.tolist(), "primitive": None}]
    compose._fit_helix_circle(feat, SimpleNamespace(v=noisy))
    assert feat["loops"][0]["primitive"] is None


def test_a_revolved_or_coiled_circles_distance_from_its_axis_snaps_in_any_plane():
    # a helix's sketch plane turns about the axis with the coil's start (here 0.9 degrees off
    # the world's xz plane): its circle's centre is not a world position, but its distance from
    # the sketch's V axis (the helix's) is the coil radius a designer typed
    a = np.radians(0.9)
    feat = {"type": "helix", "pitch": 13.0, "height": 39.0, "left_handed": False,
            "plane": {"origin": [33.0, 33.0, 3.0], "normal": [np.sin(a), -np.cos(a), 0.0],
                      "xdir": [np.cos(a), np.sin(a), 0.0]},
            "loops": [{"points2d": [], "primitive": {"type": "circle", "center2d":
                                                     [29.99991, -0.00045], "radius": 2.99998,
                                                     "fit_error": 1e-5}}]}
    compose.snap_features([feat], 100.0)
    prim = feat["loops"][0]["primitive"]
    assert prim["center2d"] == [30.0, -0.00045]
    assert prim["radius"] == 3.0
    # an extrusion's circle in such a plane keeps its centre
    feat2 = {**feat, "type": "extrude", "length": 10.0, "plane": dict(feat["plane"]),
             "loops": [{"points2d": [], "primitive": {"type": "circle", "center2d":
                                                      [29.99991, -0.00045], "radius": 2.99998,
                                                      "fit_error": 1e-5}}]}
    compose.snap_features([feat2], 100.0)
    assert feat2["loops"][0]["primitive"]["center2d"] == [29.99991, -0.00045]


def _revolved(prof, n, turn=0.5):
    """A turned part's mesh, its rings of ``n`` vertices turned by ``turn`` of a segment (so
    the meridian plane x = 0 cuts its facets between vertices: on the chords)."""
    m = mf.Manifold.revolve(mf.CrossSection([prof]), n).rotate([0, 0, 360.0 * turn / n])
    return arrays(m)


def _revolve_corners(m):
    (body,) = m["bodies"]
    (rev,) = [ft for ft in body["features"] if ft["type"] == "revolve"]
    (lp,) = rev["loops"]
    segs = lp["primitive"]["segments"]
    assert all(sg["type"] == "line" for sg in segs)
    return np.array([sg["start"] for sg in segs]), lp


def test_a_revolve_profile_is_fitted_to_the_vertices_of_its_turned_faces():
    # a thin tapered cup (wall 1, as the part generator's tapered_cup_1) in 40 segments: its
    # meridian on the chords gave a bottom radius of 19.966 and a rim of 33.94; the lines
    # refitted to the facets' vertices meet at the designed corners, the outer cone's facets
    # not mixed with the inner cone's a millimetre away (they face the other way)
    prof = [[0, 0], [20, 0], [34, 90], [33, 90], [19.7777777778, 5], [0, 5]]
    pts, lp = _revolve_corners(composed(*_revolved(prof, 40)))
    assert len(pts) == 6
    for c in prof:
        assert np.hypot(*(pts - np.abs(c)).T).min() < 1e-5, (c, pts.tolist())
    assert lp["primitive"]["fit_error"] < 1e-5
    assert np.allclose(lp["points2d"], pts)


def test_a_revolve_profile_refit_on_a_noisy_scan_moves_towards_the_surface():
    # a stepped shaft's vertices with 0.05 of noise (a scan's): the facets' median places
    # every line closer to the true surface than the grid's profile did (0.09 off before)
    prof = [[0, 0], [7, 0], [7, 30], [29, 30], [29, 55], [0, 55]]
    v, f = _revolved(prof, 64)
    v = v + np.random.default_rng(0).normal(0, 0.05, v.shape)
    pts, lp = _revolve_corners(composed(v, f))
    assert len(pts) == 6
    err = [np.hypot(*(pts - c).T).min() for c in np.array(prof, dtype=float)]
    assert max(err) < 0.04, err
    assert 0.02 < lp["primitive"]["fit_error"] < 0.08  # the noise, not the chords


def _groove_fit(prof, drawn, n=48, mesh=None, role="add"):
    """``_fit_revolved_lines`` on the turned mesh of ``prof`` with the profile ``drawn``."""
    from freecad_pcs.engine.segment import segment_loop

    v, f = compose.prepare_for_compose(*(_revolved(prof, n) if mesh is None else mesh))
    p = compose.ComposeParams()
    body = compose._Body(v, f, compose.group_bodies(v, f, compose.face_components(f, len(v)),
                                                    p.min_body_share)[0], p)
    pts = np.array(drawn, dtype=float)
    segs = [{"type": "line", "start": pts[i].tolist(), "end": pts[(i + 1) % len(pts)].tolist(),
             "tangent": False} for i in range(len(pts))]
    assert segment_loop(pts) is not None  # a polygon the engine would draw
    feat = {"type": "revolve", "role": role, "angle": 360.0,
            "plane": {"origin": [0.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0],
                      "xdir": [1.0, 0.0, 0.0]},
            "loops": [{"points2d": pts.tolist(),
                       "primitive": {"type": "polygon", "segments": segs, "name": "polygon",
                                     "fit_error": 0.1}}]}
    compose._fit_revolved_lines(feat, body)
    return np.array([sg["start"] for sg in feat["loops"][0]["primitive"]["segments"]])


def test_a_groove_beside_a_long_cylinder_does_not_pull_its_line():
    # a 40 mm shaft with a 1 mm deep, 1.5 mm wide groove, its profile drawn 0.3 inside (a
    # chord mesh's): the cylinder's line takes the vertices of the facets along it weighted
    # by area, and its long facets outweigh the groove's within the band (a plain median
    # over the vertices put the cylinder at the groove's 19)
    prof = [[0, 0], [20, 0], [20, 14], [19, 14], [19, 15.5], [20, 15.5], [20, 105], [0, 105]]
    drawn = [[0, 0], [19.7, 0], [19.7, 14], [18.7, 14], [18.7, 15.5], [19.7, 15.5],
             [19.7, 105], [0, 105]]
    pts = _groove_fit(prof, drawn)
    assert len(pts) == len(prof)
    for c in prof:
        assert np.hypot(*(pts - np.array(c, dtype=float)).T).min() < 1e-5, (c, pts.tolist())


def test_a_revolve_fit_that_would_turn_an_edge_over_is_refused():
    # a step whose drawn corner is cut by a short chord 0.4 inside the surface: the fitted
    # lines meet beyond the chord's ends, which would run backwards (a bow-tie); the
    # profile stays as drawn
    prof = [[0, 0], [20, 0], [20, 50], [30, 50], [30, 100], [0, 100]]
    drawn = [[0, 0.4], [19.6, 0.4], [19.6, 49.9], [19.9, 50.2], [29.6, 50.2], [29.6, 99.6],
             [0, 99.6]]
    pts = _groove_fit(prof, drawn, n=64)
    from freecad_pcs.engine.slices import self_intersects

    assert not self_intersects(pts)
    d = np.diff(np.vstack([pts, pts[:1]]), axis=0)
    dd = np.diff(np.vstack([drawn, drawn[:1]]), axis=0)
    assert np.all(np.einsum("ij,ij->i", d, dd) > 0)  # every edge runs the way it was drawn


def _blob():
    """A free-form lump (an ellipsoid 60 x 40 x 28 with bumps), as a scan of a sculpted part."""
    m = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(m.vertices) * [30.0, 20.0, 14.0]
    v = v * (1 + 0.12 * np.sin(v[:, :1] / 6.0) * np.cos(v[:, 1:2] / 7.0))
    return v, np.asarray(m.faces)


def test_a_free_form_part_is_one_ruled_loft_through_its_slices():
    # stacked Pads along one direction (12 of them, IoU 0.94) give way to one loft through
    # that direction's slices, which agrees better (0.98) and is one feature
    v, f = _blob()
    pads = composed(v, f, loft_stack=0)["bodies"][0]["features"]
    assert len(pads) >= 4 and all(ft["type"] == "extrude" for ft in pads)
    m = composed(v, f)
    (body,) = m["bodies"]
    (ft,) = body["features"]
    assert ft["type"] == "loft" and ft["role"] == "add" and ft["name"] == "Loft body"
    assert ft["ruled"] is True
    assert body["iou"] > 0.97 > composed(v, f, loft_stack=0)["bodies"][0]["iou"]
    n = np.asarray(ft["plane"]["normal"])
    ts = [float(np.asarray(ft["plane"]["origin"]) @ n)]
    for sec in ft["sections"]:
        assert np.allclose(sec["plane"]["normal"], n)  # parallel slices
        ts.append(float(np.asarray(sec["plane"]["origin"]) @ n))
        (lp,) = sec["loops"]
        assert len(lp["points2d"]) == len(ft["loops"][0]["points2d"])  # points correspond
    assert 2 <= len(ts) <= 12 and np.all(np.diff(ts) > 0)
    # the end sections moved out towards the mesh's ends (a cell at a time)
    t = v @ n
    assert ts[0] - t.min() < 0.1 * np.ptp(t) and t.max() - ts[-1] < 0.1 * np.ptp(t)
    # the alternative without the loft stays for the builder (should OCC refuse it)
    assert [x["type"] for x in body["alternative"]["features"]] == ["extrude"] * len(pads)


def test_a_machined_stack_gets_no_loft():
    # a square frustum's slices have four corners each: its Pads stay (a resampled loft would
    # round the corners off differently in every section)
    m = trimesh.creation.box((1, 1, 1))
    v = np.asarray(m.vertices) + [0, 0, 0.5]
    v = np.column_stack([v[:, :2] * (40 - 20 * v[:, 2:3]), 30 * v[:, 2]])
    feats = composed(v, np.asarray(m.faces))["bodies"][0]["features"]
    assert len(feats) >= 4
    assert all(ft["type"] == "extrude" for ft in feats)


def test_a_wire_swept_square_to_its_helix_keeps_its_radius():
    # a spring made as FreeCAD's partgen makes it: a 3 mm circle swept square to the helix
    # (R 30, pitch 13). In the axial plane its section is an ellipse 3 x 3.007; the circle
    # fitted to it was 3.0036. Its extent from the axis is the wire's radius
    from types import SimpleNamespace

    R, r, P = 30.0, 3.0, 13.0
    th, ph = np.meshgrid(np.linspace(0.0, 6 * np.pi, 600),
                         np.linspace(0, 2 * np.pi, 24, endpoint=False))
    th, ph = th.ravel(), ph.ravel()
    C = np.column_stack([R * np.cos(th), R * np.sin(th), P * th / (2 * np.pi)])
    T = np.column_stack([-R * np.sin(th), R * np.cos(th), np.full_like(th, P / (2 * np.pi))])
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    N = np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)])
    v = C + r * np.cos(ph)[:, None] * N + r * np.sin(ph)[:, None] * np.cross(T, N)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    wob = 3.0 * (1 + 0.04 * np.sin(5 * t))
    prof = np.column_stack([30.0 + wob * np.cos(t), wob * np.sin(t)])
    feat = {"type": "helix", "pitch": P, "height": 39.0, "left_handed": False,
            "plane": {"origin": [0.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0],
                      "xdir": [1.0, 0.0, 0.0]},
            "loops": [{"points2d": prof.tolist(), "primitive": None}]}
    compose._fit_helix_circle(feat, SimpleNamespace(v=v))
    prim = feat["loops"][0]["primitive"]
    assert prim["radius"] == pytest.approx(3.0, abs=5e-5)
    compose.snap_features([feat], 70.0)
    assert prim["radius"] == 3.0 and prim["center2d"][0] == 30.0


def test_a_lofts_end_sections_move_onto_the_flat_caps():
    # an elliptic wing (chord 55.55, thickness 6.6 at z = 0; 0.7 of it at z = 75, moved back 3):
    # its loft set's sections lie square to the tilted path and stop short (z 1.1 and 74,
    # tilted 2.6 degrees); on the caps they are the root and tip faces: z = 0 and z = 75 in
    # the world's planes, the chords 55.55 and 38.9
    from types import SimpleNamespace

    from freecad_pcs.engine.slices import MeshSlicer

    n = 96
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    # the trailing half (+x) 2 % longer: its end is the sharper one
    cx = np.cos(t) * np.where(np.cos(t) > 0, 1.02, 1.0)
    root = np.column_stack([27.5 * cx, 3.3 * np.sin(t), np.zeros(n)])
    tip = np.column_stack([3.0 + 0.7 * 27.5 * cx, 0.7 * 3.3 * np.sin(t), np.full(n, 75.0)])
    v = np.vstack([root, tip, [[0.0, 0.0, 0.0], [3.0, 0.0, 75.0]]])
    k = np.arange(n)
    k1 = (k + 1) % n
    f = np.vstack([np.column_stack([k, k1, n + k1]), np.column_stack([k, n + k1, n + k]),
                   np.column_stack([np.full(n, 2 * n), k1, k]),
                   np.column_stack([np.full(n, 2 * n + 1), n + k, n + k1])])
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_volume
    tri = v[f]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    body = SimpleNamespace(v=v, f=f, fa=0.5 * np.linalg.norm(cr, axis=1),
                           fn=cr / np.linalg.norm(cr, axis=1, keepdims=True),
                           fc=tri.mean(axis=1), slicer=MeshSlicer(v, f))
    tilt = np.radians(2.6)
    nrm = [np.sin(tilt), 0.0, np.cos(tilt)]
    xd = [np.cos(tilt), 0.0, -np.sin(tilt)]

    def section(z, s, dx):
        # from the leading end (-x): an ellipse's two ends are as sharp
        q = np.column_stack([dx - s * 27.4 * np.cos(t[::3]), -s * 3.25 * np.sin(t[::3])])
        return {"plane": {"origin": [0.0, 0.0, z], "normal": nrm, "xdir": xd},
                "loops": [{"points2d": q.tolist(), "primitive": None, "smooth": "corner"}]}

    s0 = section(1.1, 0.99, 0.0)
    feat = {"type": "loft", "role": "add", "plane": s0["plane"], "loops": s0["loops"],
            "sections": [section(74.0, 0.71, 3.0)], "ruled": False}
    compose._fit_loft_caps(feat, body)
    secs = [feat] + feat["sections"]
    for sc, z, chord in zip(secs, (0.0, 75.0), (55.55, 38.885)):
        assert np.allclose(sc["plane"]["normal"], [0.0, 0.0, 1.0], atol=1e-9)
        assert sc["plane"]["origin"][2] == pytest.approx(z, abs=1e-9)
        q = np.array(sc["loops"][0]["points2d"])
        assert len(q) == 32
        assert np.ptp(q[:, 0]) == pytest.approx(chord, rel=2e-3)
        assert abs(q[0, 1]) < 1e-6  # from a sharp end ...
        assert q[0, 0] < q[:, 0].mean()  # ... the one the section it replaced started at
    # without a flat cap (an open end) the sections stay
    keep = f[:2 * n]
    body2 = SimpleNamespace(v=v, f=keep, fa=body.fa[:2 * n], fn=body.fn[:2 * n],
                            fc=body.fc[:2 * n], slicer=MeshSlicer(v, keep))
    s0 = section(1.1, 0.99, 0.0)
    feat2 = {"type": "loft", "role": "add", "plane": s0["plane"], "loops": s0["loops"],
             "sections": [section(74.0, 0.71, 3.0)], "ruled": False}
    compose._fit_loft_caps(feat2, body2)
    assert feat2["plane"]["origin"] == [0.0, 0.0, 1.1]


def test_a_grooves_profile_is_fitted_to_the_faces_of_its_void():
    # a Groove's profile is the void: a 1 mm wall's bore (r 20) drawn 0.3 inside; its line
    # takes the bore's facets (facing into the void), not the outside's a band away (r 21)
    outer = mf.Manifold.revolve(mf.CrossSection([[[0, 0], [21, 0], [21, 60], [0, 60]]]), 48)
    bore = mf.Manifold.revolve(mf.CrossSection([[[0, 5], [20, 5], [20, 70], [0, 70]]]), 48)
    mesh = arrays((outer - bore).rotate([0, 0, 360.0 * 0.5 / 48]))
    drawn = [[0, 5.3], [19.7, 5.3], [19.7, 70], [0, 70]]
    pts = _groove_fit(None, drawn, mesh=mesh, role="cut")
    assert np.allclose(np.sort(np.unique(np.round(pts[:, 0], 6))), [0.0, 20.0])
    assert np.isclose(pts[:, 1].min(), 5.0)



def _select_one_by_one(cands, occ, params, cost):
    """:func:`compose.select_features` as it was written before its counts came from one
    sparse product per round: every candidate counted on its own, then the backward pass."""
    n = len(occ)
    state = np.zeros(n, dtype=bool)
    inter, union = 0, int(occ.sum())
    seq, used = [], set()
    for _ in range(params.max_features):
        best = None
        cur = inter / union if union else 1.0
        for ci, c in enumerate(cands):
            if ci in used or len(c.idx) == 0 or (c.role == "cut" and not seq):
                continue
            o, s = occ[c.idx], state[c.idx]
            if c.role == "add":
                ni = inter + int(np.count_nonzero(o & ~s))
                nu = union + int(np.count_nonzero(~o & ~s))
            else:
                ni = inter - int(np.count_nonzero(o & s))
                nu = union - int(np.count_nonzero(~o & s))
            gain = (ni / nu if nu else 1.0) - cur
            if best is None or gain > best[0]:
                best = (gain, ci, ni, nu)
        if best is None or best[0] <= cost:
            break
        gain, ci, inter, union = best
        state[cands[ci].idx] = cands[ci].role == "add"
        seq.append([ci, cands[ci].role, float(gain)])
        used.add(ci)
    changed = True
    while changed and len(seq) > 1:
        changed = False
        full = occupancy.iou(compose._evaluate([(s[0], s[1]) for s in seq], cands, occ, n), occ)
        for k in range(len(seq)):
            rest = [(s[0], s[1]) for j, s in enumerate(seq) if j != k]
            if not rest or cands[rest[0][0]].role != "add":
                continue
            without = occupancy.iou(compose._evaluate(rest, cands, occ, n), occ)
            if full - without < cost:
                seq.pop(k)
                changed = True
                break
    final = compose._evaluate([(s[0], s[1]) for s in seq], cands, occ, n)
    return seq, occupancy.iou(final, occ), final


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_selection_counts_as_the_candidate_by_candidate_loop(seed):
    # random sets of grid points, adds and cuts, some empty, some with repeated points, a tie
    rng = np.random.default_rng(seed)
    n = 4000
    occ = np.zeros(n, dtype=bool)
    occ[rng.integers(0, n, 1500)] = True
    occ[:600] = True
    air = np.flatnonzero(~occ)
    cands = []
    for k in range(60):
        if k % 4 == 3:  # cuts: mostly air, so that they pay once adds have overshot
            idx = np.sort(np.concatenate([rng.choice(air, int(rng.integers(50, 300))),
                                          rng.integers(0, n, 10)]))
        elif k % 7:
            idx = np.sort(rng.integers(0, n, int(rng.integers(0, 1200))))
        else:
            idx = np.arange(100 * (k % 3), 700 + 100 * (k % 3))
        cands.append(compose.Candidate("extrude", "cut" if k % 4 == 3 else "add", "layer", 0,
                                       0.0, 1.0, [], None, idx.astype(np.int64)))
    cands.append(cands[0])  # an exact tie: the first of the two is taken
    params = compose.ComposeParams(max_features=12)
    got = compose.select_features(cands, occ, params, cost=1e-3)
    want = _select_one_by_one(cands, occ, params, 1e-3)
    assert len(want[0]) >= 2 and any(e[1] == "cut" for e in want[0])
    assert got[0] == want[0]  # the same candidates, roles and gains, to the last bit
    assert got[1] == want[1]
    assert np.array_equal(got[2], want[2])
    # by runs of candidates (a direction's), their memberships kept in a memo: the same
    # selection, the blocks made once, and made again when a key's candidates changed
    runs = [("a", 7), (None, 20), ("b", 13)]  # the rest (21) is one more block
    memo = {}
    for _ in range(2):
        by_runs = compose.select_features(cands, occ, params, 1e-3, runs, memo)
        assert by_runs[0] == want[0] and by_runs[1] == want[1]
        assert np.array_equal(by_runs[2], want[2])
    kept = memo["a"]
    compose.select_features(cands, occ, params, 1e-3, runs, memo)
    assert memo["a"] is kept and set(memo) == {"a", "b"}
    other = [compose.Candidate("extrude", "add", "layer", 0, 0.0, 1.0, [], None,
                               np.arange(10 * k, 10 * k + 50)) for k in range(7)]
    mixed = other + cands[7:]
    got_mixed = compose.select_features(mixed, occ, params, 1e-3, runs, memo)
    assert memo["a"] is not kept and memo["a"].holds(other)
    plain = compose.select_features(mixed, occ, params, 1e-3)
    assert got_mixed[0] == plain[0] and got_mixed[1] == plain[1]


def _filled_with_add_at(ras, loops):
    """:meth:`slices.Raster.filled` as written with ``np.add.at`` on an int8 accumulator."""
    nu, nv = ras.mask.shape
    loops = [np.asarray(p, dtype=np.float64) for p in loops if len(p) >= 3]
    mask = np.zeros((nu, nv), dtype=bool)
    allp = np.vstack(loops)
    i_lo = max(int(np.floor((allp[:, 0].min() - ras.lo[0]) / ras.step[0])) - 1, 0)
    i_hi = min(int(np.ceil((allp[:, 0].max() - ras.lo[0]) / ras.step[0])) + 1, nu)
    j_lo = max(int(np.floor((allp[:, 1].min() - ras.lo[1]) / ras.step[1])) - 1, 0)
    j_hi = min(int(np.ceil((allp[:, 1].max() - ras.lo[1]) / ras.step[1])) + 1, nv)
    wu, wv = i_hi - i_lo, j_hi - j_lo
    acc = np.zeros((wu + 1, wv), dtype=np.int8)
    vs = ras.lo[1] + (np.arange(j_lo, j_hi) + 0.5) * ras.step[1]
    p, q = allp, np.vstack([np.roll(lp, -1, axis=0) for lp in loops])
    y0, y1 = p[:, 1], q[:, 1]
    lo_y, hi_y = np.minimum(y0, y1), np.maximum(y0, y1)
    j0 = np.maximum(np.ceil((lo_y - ras.lo[1]) / ras.step[1] - 0.5).astype(np.int64) - j_lo, 0)
    j1 = np.minimum(np.ceil((hi_y - ras.lo[1]) / ras.step[1] - 0.5).astype(np.int64) - 1 - j_lo,
                    wv - 1)
    cnt = np.maximum(j1 - j0 + 1, 0)
    eid = np.repeat(np.arange(len(p)), cnt)
    row = j0[eid] + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    s = (vs[row] - y0[eid]) / (y1[eid] - y0[eid])
    x = p[eid, 0] + s * (q[eid, 0] - p[eid, 0])
    i = np.clip(np.ceil((x - ras.lo[0]) / ras.step[0] - 0.5).astype(np.int64) - i_lo, 0, wu)
    np.add.at(acc, (i, row), 1)
    mask[i_lo:i_hi, j_lo:j_hi] = (np.cumsum(acc[:wu], axis=0) % 2).astype(bool)
    return mask


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filled_counts_crossings_as_add_at_did(seed):
    # star-shaped loops with a hole, one loop of many thin teeth (several crossings a cell)
    rng = np.random.default_rng(seed)
    ras = slices.Raster.frame(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), cells=90)
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    r = 0.6 + 0.3 * rng.random(400)
    star = np.column_stack([r * np.cos(t), r * np.sin(t)])
    hole = 0.2 * np.column_stack([np.cos(t[::8]), -np.sin(t[::8])]) + rng.normal(0, 0.01, 2)
    teeth = np.column_stack([np.linspace(-0.9, 0.9, 300), np.where(np.arange(300) % 2, 0.9, -0.9)])
    teeth = np.vstack([teeth, [[0.9, -0.95], [-0.9, -0.95]]])
    for loops in ([star, hole], [teeth], [star[::3], teeth[::2] * 0.5]):
        got = ras.filled(loops).mask
        assert got.any() and np.array_equal(got, _filled_with_add_at(ras, loops))


def test_shared_counts_and_inside_without_sorts():
    # the meridians' shared grid points by masks give np.intersect1d's counts; a direction's
    # grid points inside an extrusion come back increasing whether sorted or marked
    from types import SimpleNamespace

    rng = np.random.default_rng(2)
    n = 5000
    sets = [np.flatnonzero(rng.random(n) < p) for p in (0.0, 0.01, 0.3, 0.5, 0.9)]
    got = compose.shared_counts(sets, n)
    for a in range(len(sets)):
        for b in range(len(sets)):
            assert got[a, b] == len(np.intersect1d(sets[a], sets[b], assume_unique=True))
    t = rng.random(n)
    order = np.argsort(t, kind="stable")
    raster = slices.Raster(np.zeros(2), np.ones(2), rng.random((30, 40)) < 0.5)
    cell = np.where(rng.random(n) < 0.1, -1, rng.integers(0, 30 * 40, n))
    d = SimpleNamespace(_order=order, _t_sorted=t[order], _cell=cell)
    for t0, t1 in ((0.2, 0.21), (0.0, 1.0), (0.3, 0.9), (0.5, 0.4)):
        sel = order[np.searchsorted(t[order], t0, "left"):np.searchsorted(t[order], t1, "right")]
        flat = np.append(raster.mask.ravel(), False)
        want = np.sort(sel[flat[cell[sel]]])
        out = compose._Direction.inside(d, t0, t1, raster)
        assert out.dtype == np.int64
        np.testing.assert_array_equal(out, want)
