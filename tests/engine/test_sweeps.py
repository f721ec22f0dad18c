"""From sets of sections to sweep features (issue 4): kind, parameters, material, ambiguity.

The sets are built from ground truth, not by the clustering stage: every section is labelled by
the component most of its points lie on (``Sample.component_of``), one set per component, and
``describe_sets`` is called exactly as the pipeline calls it.
"""

import functools
import json
import math

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from freecad_pcs.engine import meshprep, samples, sweeps
from freecad_pcs.engine.pipeline import build_sets
from freecad_pcs.engine.profiles import bspline_to_scipy, from_plane
from freecad_pcs.engine.resultio import PcsResult
from freecad_pcs.engine.sections import compute_sections
from freecad_pcs.engine.seeds import select_seeds
from freecad_pcs.engine.types import Section

N_SEEDS = 200
SET_KEYS = ("kind", "params", "material", "ambiguous_with", "ambiguity_score", "order")


@functools.cache
def _sections(name, cad=False, noise=0.0, n_seeds=N_SEEDS):
    """(sample, model, sections, labels) of a sample; labels by majority component."""
    s = samples.make_sample(name, cad_triangles=cad, noise=noise)
    m = meshprep.from_trimesh(s.mesh)
    # one BLAS/OpenMP thread: k-means seeding oversubscribes a loaded machine (10x slower)
    with threadpool_limits(1):
        secs = compute_sections(m, select_seeds(m, n_seeds, 0))
    labels = np.full(len(secs), -1, dtype=np.int64)
    for i, sec in enumerate(secs):
        lab = s.component_of(sec.points)
        lab = lab[lab >= 0]
        if len(lab):
            labels[i] = np.bincount(lab).argmax()
    return s, m, secs, labels


def result_with_sets(sections, labels, model=None):
    """A PcsResult whose sets are the given labels, described as the pipeline does."""
    r = PcsResult(mesh={}, params={}, sections=list(sections),
                  labels=np.asarray(labels, dtype=np.int64))
    r.sets = build_sets(r, r.labels)
    sweeps.describe_sets(r, model)
    return r


@functools.cache
def _described(name, cad=False, noise=0.0):
    s, m, secs, labels = _sections(name, cad, noise)
    return s, m, result_with_sets(secs, labels, m)


def _set_of(result, component):
    for st in result.sets:
        if st["id"] == component:
            return st
    raise AssertionError(f"no set for component {component}")


def _angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b)
    return math.degrees(math.acos(min(1.0, c)))


def _profile(params):
    return params["profile"] if "profile" in params else params["profiles"][0]


# ---------------------------------------------------------------------------- known answers


def test_cylinder_is_an_extrusion_with_length_and_radius():
    s, _m, r = _described("cylinder")
    g = s.components[0].params
    st = _set_of(r, 0)
    assert st["kind"] == "extrusion"
    p = st["params"]
    assert _angle(p["direction"], g["axis"]) < 0.5
    assert p["length"] == pytest.approx(g["length"], rel=0.02)
    prim = p["profile"]["primitive"]
    assert prim["type"] == "circle"
    assert prim["radius"] == pytest.approx(g["radius"], rel=0.01)
    # the profile plane passes through start with normal = direction; the circle is centred
    # on the axis
    centre = from_plane([prim["center2d"]], p["start"], p["direction"],
                        p["profile"]["plane"]["xdir"])[0]
    radial = centre - np.dot(centre, g["axis"]) * np.asarray(g["axis"])
    assert np.linalg.norm(radial) < 0.05 * g["radius"]
    assert st["material"] == "added"


@pytest.mark.parametrize("name", ["cylinder", "box", "airfoil", "spring"])
def test_profile_bsplines_evaluate_to_the_stored_points(name):
    _, _, r = _described(name)
    p = r.sets[0]["params"]
    for prof in p.get("profiles") or [p["profile"]]:
        pts = np.asarray(prof["points2d"])
        bs = prof["bspline"]
        n = len(pts)
        t = np.arange(n) / n if bs["periodic"] else np.linspace(0, 1, n)
        err = np.sqrt(((bspline_to_scipy(bs)(t) - pts) ** 2).sum(1).mean())
        assert err == pytest.approx(bs["fit_error"], rel=1e-6, abs=1e-9)
        size = np.sqrt(((pts - pts.mean(0)) ** 2).sum(1).mean())
        assert err < 0.02 * size


def test_cylinder_order_follows_the_axis_and_normals_are_oriented():
    _s, _m, r = _described("cylinder")
    st = _set_of(r, 0)
    d = np.asarray(st["params"]["direction"])
    t = [r.sections[i].centroid @ d for i in st["order"]]
    assert np.all(np.diff(t) >= -1e-9)
    assert len(st["order"]) >= 0.8 * st["n_sections"]
    assert not set(st["order"]) & set(st["params"]["evidence"]["rejected"])
    # a straight trajectory is a degree-1 B-spline from start to end
    tr = st["trajectory"]
    assert tr["degree"] == 1 and not tr["closed"]
    assert np.allclose(tr["poles"][0], st["params"]["start"])


def test_torus_arc_is_a_revolve_with_axis_and_angle():
    s, _m, r = _described("torus_arc")
    g = s.components[0].params
    st = _set_of(r, 0)
    assert st["kind"] == "revolve"
    p = st["params"]
    assert _angle(p["axis_direction"], g["axis"]) < 1.0
    assert p["angle"] == pytest.approx(g["angle"], abs=3.0)
    # the axis passes through the torus centre
    off = np.subtract(p["axis_point"], g["center"])
    assert np.linalg.norm(np.cross(off, g["axis"])) < 0.02 * g["major_radius"]
    # the profile plane contains the axis: normal perpendicular to the axis, origin on it
    plane = p["profile"]["plane"]
    assert abs(np.dot(plane["normal"], g["axis"])) < 0.02
    prim = p["profile"]["primitive"]
    assert prim["type"] == "circle"
    assert prim["radius"] == pytest.approx(g["minor_radius"], rel=0.01)
    # its centre is at the major radius from the axis
    assert prim["center2d"][1] == pytest.approx(g["major_radius"], rel=0.01)
    # the profile sits at start_angle: rotating its centre by `angle` about the axis lands on
    # the other end of the arc, which the positive turn must reach through the torus
    c0 = from_plane([prim["center2d"]], plane["origin"], plane["normal"], plane["xdir"])[0]
    mid = _rotate(c0, p["axis_point"], p["axis_direction"], math.radians(p["angle"] / 2))
    assert s.components[0].distance(mid[None])[0] == pytest.approx(g["minor_radius"], abs=0.3)


def _rotate(x, a, d, ang):
    d = np.asarray(d, float) / np.linalg.norm(d)
    v = np.asarray(x, float) - a
    return (a + v * math.cos(ang) + np.cross(d, v) * math.sin(ang)
            + d * (d @ v) * (1 - math.cos(ang)))


def test_full_torus_is_a_closed_revolve():
    _s, _m, r = _described("torus")
    st = _set_of(r, 0)
    assert st["kind"] == "revolve"
    assert st["params"]["angle"] == 360.0
    assert st["params"]["evidence"]["closed_path"]
    assert st["trajectory"]["periodic"] and st["trajectory"]["closed"]
    assert st["trajectory"]["length"] == pytest.approx(2 * math.pi * 30.0, rel=0.02)


def test_spring_is_helical_with_pitch():
    s, _m, r = _described("spring")
    g = s.components[0].params
    st = _set_of(r, 0)
    assert st["kind"] == "helical"
    p = st["params"]
    assert p["pitch"] == pytest.approx(g["pitch"], rel=0.02)
    assert p["radius"] == pytest.approx(g["coil_radius"], rel=0.01)
    assert p["handedness"] == g["handedness"]
    assert p["turns"] == pytest.approx(g["turns"], abs=0.15)
    assert _angle(p["axis_direction"], g["axis"]) < 1.0
    assert _profile(p)["primitive"]["radius"] == pytest.approx(g["tube_radius"], rel=0.02)


@pytest.mark.parametrize("name", ["cone_frustum", "airfoil"])
def test_lofts(name):
    s, _m, r = _described(name)
    st = _set_of(r, 0)
    assert st["kind"] == "loft", st["params"]["evidence"]
    profs = st["params"]["profiles"]
    assert 3 <= len(profs) <= sweeps.MAX_PROFILES
    # one shared knot vector, same count of points, start points aligned
    knots = {tuple(q["bspline"]["knots"]) for q in profs}
    assert len(knots) == 1
    assert len({len(q["points2d"]) for q in profs}) == 1
    axis = np.asarray(s.components[0].params["axis"])
    ends = [np.dot(q["plane"]["origin"], axis) for q in profs]
    assert np.all(np.diff(ends) > 0) or np.all(np.diff(ends) < 0)
    # the loft reaches the caps: its end profiles lie at the mesh's extent along the axis
    # (within 1% of it), although no seed fell that far out
    h = np.asarray(s.mesh.vertices) @ axis
    length = float(h.max() - h.min())
    assert abs(min(ends) - h.min()) < 0.01 * length and abs(max(ends) - h.max()) < 0.01 * length
    assert st["params"]["evidence"]["extent"]["source"] == "mesh"
    assert all(0 < off < 0.2 * length for off in st["params"]["evidence"]["extent"]["cap_offsets"])
    assert st["trajectory"]["length"] > 0.97 * length  # the path spans the extended loft


def test_cone_loft_profiles_are_circles_with_iso_parameters_lined_up():
    s, _m, r = _described("cone_frustum")
    g = s.components[0].params
    profs = _set_of(r, 0)["params"]["profiles"]
    heights, radii, starts = [], [], []
    for q in profs:
        pl = q["plane"]
        prim = q["primitive"]
        assert prim["type"] == "circle"
        c = from_plane([prim["center2d"]], pl["origin"], pl["normal"], pl["xdir"])[0]
        heights.append(c[2])
        radii.append(prim["radius"])
        p0 = from_plane(q["points2d"][:1], pl["origin"], pl["normal"], pl["xdir"])[0]
        starts.append(math.atan2(p0[1] - c[1], p0[0] - c[0]))
    expect = g["radius0"] + (g["radius1"] - g["radius0"]) * np.array(heights) / g["length"]
    np.testing.assert_allclose(radii, expect, rtol=0.02)
    # start points at one angle about the axis: iso-parameter lines are straight rulings
    spread = np.degrees(np.ptp(np.unwrap(starts)))
    assert spread < 5.0


def test_curved_sweep_is_a_sweep_along_its_path():
    s, _m, r = _described("curved_sweep")
    comp = s.components[0]
    st = _set_of(r, 0)
    assert st["kind"] == "sweep"
    p = st["params"]
    path = np.asarray(p["path"])
    # path points on the tube's centre line: at the tube radius from its surface
    assert np.abs(comp.distance(path) - comp.params["radius"]).max() < 0.1 * comp.params[
        "radius"]
    prim = p["profile"]["primitive"]
    assert prim["radius"] == pytest.approx(comp.params["radius"], rel=0.02)
    # the profile plane is at the path start, normal = path tangent
    pl = p["profile"]["plane"]
    assert np.allclose(pl["origin"], path[0])
    tangent = path[1] - path[0]
    assert _angle(pl["normal"], tangent) < 5.0
    assert np.dot(pl["normal"], tangent) > 0
    # the trajectory B-spline (FreeCAD form) evaluates to the same path
    spl = bspline_to_scipy(st["trajectory"])
    k = st["trajectory"]["knots"]
    pts = spl(np.linspace(k[0], k[-1], 50))
    np.testing.assert_allclose(pts, path, atol=1e-6 * s.size)


@pytest.mark.parametrize("cad", [False, True])
def test_box_profile_is_a_dimensioned_rectangle(cad):
    s, _m, r = _described("box", cad=cad)
    g = s.components[0].params
    st = _set_of(r, 0)
    assert st["kind"] == "extrusion"
    prim = st["params"]["profile"]["primitive"]
    assert prim is not None and prim["type"] == "polygon"
    assert prim["name"] == "rectangle"
    assert [seg["type"] for seg in prim["segments"]] == ["line"] * 4
    w, h = sorted([prim["width"], prim["height"]], reverse=True)
    assert w == pytest.approx(g["width"], rel=0.01)
    assert h == pytest.approx(g["depth"], rel=0.01)
    assert st["params"]["length"] == pytest.approx(g["length"], rel=0.02)
    # the chain is closed: each segment ends where the next starts
    segs = prim["segments"]
    for a, b in zip(segs, segs[1:] + segs[:1], strict=True):
        assert np.allclose(a["end"], b["start"])


def test_mug_bore_removes_material_and_body_adds_it():
    s, _m, r = _described("mug")
    names = s.component_names
    assert _set_of(r, names.index("bore"))["material"] == "removed"
    assert _set_of(r, names.index("body"))["material"] == "added"
    assert _set_of(r, names.index("handle"))["material"] == "added"
    assert _set_of(r, names.index("bore"))["params"]["evidence"]["material_score"] < -0.8


def test_growing_profile_on_a_curved_path_is_a_swept_blend():
    # the curved sweep's sections scaled about their centroids from 1x to 2x along the path
    s, _m, secs, labels = _sections("curved_sweep")
    ctrl = np.asarray(s.components[0].params["control_points"])
    start = ctrl[0]
    grown = []
    for sec in secs:
        c = sec.centroid
        f = 1.0 + min(1.0, np.linalg.norm(c - start) / 150.0)
        grown.append(Section(id=sec.id, seed_vertex=sec.seed_vertex, origin=sec.origin,
                             normal=sec.normal, points=c + f * (sec.points - c),
                             normals=sec.normals, closed=sec.closed,
                             gauss_fit_error=sec.gauss_fit_error))
    r = result_with_sets(grown, labels, None)
    st = r.sets[0]
    assert st["kind"] == "swept_blend", st["params"]["evidence"]["profile"]
    p = st["params"]
    assert len(p["path"]) == sweeps.N_PATH_POINTS
    radii = [q["primitive"]["radius"] for q in p["profiles"]]
    assert radii[-1] > 1.5 * radii[0] or radii[0] > 1.5 * radii[-1]


# ---------------------------------------------------------------------------- all samples


def _param_error(comp, st):
    """One key parameter's relative error (or degrees), as text, for the report table."""
    g, p, kind = comp.params, st["params"], st["kind"]
    try:
        if kind == "extrusion":
            ang = _angle(p["direction"], g["axis"])
            if ang > 5.0:  # a prism extruded along another of its axes: another design intent
                return f"direction {ang:.0f} deg off the modelled axis"
            return f"length {abs(p['length'] - g['length']) / g['length']:.1%}"
        if kind == "revolve":
            return f"angle {abs(p['angle'] - g['angle']):.1f} deg"
        if kind == "helical":
            return f"pitch {abs(p['pitch'] - g['pitch']) / g['pitch']:.1%}"
        if kind in ("loft", "swept_blend"):
            return f"{len(p['profiles'])} profiles"
        if kind == "sweep":
            return f"{len(p['path'])} path points"
    except KeyError:
        pass
    return ""


def kind_table(names=None):
    """Rows (sample, component, expected kind, got kind, key parameter error)."""
    rows = []
    for name in names or sorted(samples.SAMPLES):
        s, _m, r = _described(name)
        for st in r.sets:
            comp = s.components[st["id"]]
            rows.append((name, comp.name, comp.kind, st["kind"], _param_error(comp, st)))
    return rows


def test_kinds_across_all_samples():
    rows = kind_table()
    right = sum(exp == got for _, _, exp, got, _ in rows)
    table = "\n".join(f"{a:14s} {b:16s} {c:10s} {d:11s} {e}" for a, b, c, d, e in rows)
    assert len(rows) >= 20, table
    assert right >= 0.95 * len(rows), f"{right}/{len(rows)} kinds right\n{table}"


# ---------------------------------------------------------------------------- ambiguity


def test_box_cut_in_two_directions_is_ambiguous():
    # two sets explaining the same box: sections along z and sections along x
    _s, m, secs, labels = _sections("box")
    lab = np.full(len(secs), -1)
    for i, sec in enumerate(secs):
        if labels[i] != 0 or not sec.closed:
            continue
        axis = int(np.argmax(np.abs(sec.normal)))
        if abs(sec.normal[axis]) > 0.99 and axis in (0, 2):
            lab[i] = 0 if axis == 2 else 1
    assert (lab == 1).sum() >= 3
    r = result_with_sets(secs, lab, m)
    a, b = r.sets
    assert a["ambiguous_with"] == [b["id"]] and b["ambiguous_with"] == [a["id"]]
    # each covers a share of the other's region; the smaller region is mostly shared
    assert min(a["ambiguity_score"], b["ambiguity_score"]) > 0.3
    assert max(a["ambiguity_score"], b["ambiguity_score"]) > 0.6
    assert a["kind"] == b["kind"] == "extrusion"


@pytest.mark.parametrize("name", ["tee", "mug"])
def test_separate_sweeps_are_not_ambiguous(name):
    s, _m, r = _described(name)
    for st in r.sets:
        assert st["ambiguous_with"] == [], (s.components[st["id"]].name, st["ambiguous_with"])
        assert st["ambiguity_score"] == 0.0


# ---------------------------------------------------------------------------- robustness


def test_every_set_has_the_schema_keys_and_round_trips_through_json():
    _s, _m, r = _described("mug")
    for st in r.sets:
        for key in SET_KEYS:
            assert key in st
        assert st["kind"] in sweeps.KINDS
        assert st["material"] in ("added", "removed", "unknown")
        assert 0.0 <= st["ambiguity_score"] <= 1.0
        assert "evidence" in st["params"]
    doc = json.loads(r.to_json())
    back = PcsResult.from_dict(doc)
    assert [x["kind"] for x in back.sets] == [x["kind"] for x in r.sets]


def test_tiny_and_empty_sets_are_unknown():
    _s, m, secs, _labels = _sections("cylinder")
    lab = np.full(len(secs), -1)
    lab[:1] = 0
    lab[1:3] = 1
    r = result_with_sets(secs, lab, m)
    for st in r.sets:
        assert st["kind"] == "unknown"
        assert st["params"]["evidence"]["reason"]
        assert sorted(st["order"]) == sorted(st["section_ids"])
        assert st["material"] == "added"
    # an empty set (a clustering that left a label unused) does not crash
    r = PcsResult(mesh={}, params={}, sections=list(secs))
    r.sets = [{"id": 0, "section_ids": []}]
    sweeps.describe_sets(r, m)
    assert r.sets[0]["kind"] == "unknown" and r.sets[0]["order"] == []


def test_set_naming_missing_sections_raises():
    _s, m, secs, _labels = _sections("cylinder")
    r = PcsResult(mesh={}, params={}, sections=list(secs))
    r.sets = [{"id": 0, "section_ids": [len(secs) + 5]}]
    with pytest.raises(ValueError, match="do not exist"):
        sweeps.describe_sets(r, m)


def test_partial_sections_only():
    # the arcs of a cylinder cut open: no full section in the set
    _s, m, secs, _labels = _sections("cylinder")
    part = []
    for sec in secs[:60]:
        if not sec.closed:
            continue
        k = len(sec.points) // 2
        part.append(Section(id=len(part), seed_vertex=sec.seed_vertex, origin=sec.origin,
                            normal=sec.normal, points=sec.points[:k], normals=sec.normals[:k],
                            closed=False, gauss_fit_error=sec.gauss_fit_error))
    r = result_with_sets(part, np.zeros(len(part), dtype=int), m)
    st = r.sets[0]
    assert st["kind"] == "extrusion"
    assert st["params"]["profile"]["closed"] is False
    assert st["material"] == "added"


def test_without_a_mesh_model():
    _s, _m, secs, labels = _sections("cylinder")
    r = result_with_sets(secs, labels, None)
    st = r.sets[0]
    assert st["kind"] == "extrusion"
    assert st["params"]["evidence"]["extent"]["source"] == "sections"
    assert st["params"]["length"] == pytest.approx(100.0, rel=0.1)


def test_noisy_cylinder_is_still_an_extrusion():
    _s, m, secs, labels = _sections("cylinder", noise=0.002)
    r = result_with_sets(secs, labels, m)
    st = r.sets[0]
    assert st["kind"] == "extrusion"
    assert st["params"]["length"] == pytest.approx(100.0, rel=0.03)
    prim = st["params"]["profile"]["primitive"]
    assert prim is not None and prim["type"] == "circle"
    assert prim["radius"] == pytest.approx(10.0, rel=0.02)


def test_sets_described_in_two_processes_are_the_same():
    # the tee's sets and the mug's (a failing description included: a one-section set)
    for name in ("tee", "mug"):
        _s, m, secs, labels = _sections(name)
        labels = labels.copy()
        labels[np.flatnonzero(labels >= 0)[0]] = labels.max() + 1  # a set of one section
        one = PcsResult(mesh={}, params={}, sections=list(secs), labels=labels)
        one.sets = build_sets(one, one.labels)
        two = PcsResult(mesh={}, params={}, sections=list(secs), labels=labels)
        two.sets = build_sets(two, two.labels)
        sweeps.describe_sets(one, m)
        sweeps.describe_sets(two, m, workers=2)
        assert len(one.sets) >= 3
        assert json.dumps(one.to_dict()["sets"]) == json.dumps(two.to_dict()["sets"])
