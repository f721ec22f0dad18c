"""Tests of the generated sample parts (freecad_pcs.engine.samples)."""

import functools
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from freecad_pcs.engine.samples import (
    KINDS,
    SAMPLES,
    Sample,
    make_benchmark_mesh,
    make_sample,
)

NAMES = sorted(SAMPLES)


@functools.cache
def _sample(name: str, cad: bool = False) -> Sample:
    """Default build, shared between tests (they must not modify it)."""
    return make_sample(name, cad_triangles=cad)


def _min_angles(mesh) -> np.ndarray:
    """Smallest interior angle of every face, degrees."""
    t = mesh.triangles
    out = []
    for i in range(3):
        u = t[:, (i + 1) % 3] - t[:, i]
        v = t[:, (i + 2) % 3] - t[:, i]
        cos = (u * v).sum(1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.min(out, axis=0)


def test_all_samples_registered():
    assert set(NAMES) == {
        "cylinder", "box", "torus", "torus_arc", "cone_frustum", "spring", "tee",
        "stepped_shaft", "plate_boss", "box_cylinders", "mug", "airfoil", "curved_sweep"}


@pytest.mark.parametrize("name", NAMES)
def test_mesh_is_closed_outward_solid(name):
    s = _sample(name)
    m = s.mesh
    assert m.is_watertight
    assert m.is_winding_consistent
    assert m.volume > 0
    assert len(m.split(only_watertight=False)) == 1
    # consistent winding and a positive signed volume: every normal points outward


@pytest.mark.parametrize("name", NAMES)
def test_default_face_count_and_quality(name):
    m = _sample(name).mesh
    assert 5_000 <= len(m.faces) <= 20_000
    # well-shaped triangles: a regression guard against slivers along boolean cuts
    angles = _min_angles(m)
    assert np.mean(angles < 10.0) < 0.005
    assert np.median(angles) > 30.0
    edges = m.edges_unique_length
    assert edges.max() < 4.0 * np.median(edges)


@pytest.mark.parametrize("name", [n for n in NAMES if n != "mug"])
def test_volume_matches_analytic(name):
    s = _sample(name)
    assert s.volume > 0
    # vertices lie on the analytic surface, so the mesh is a little smaller
    assert abs(s.mesh.volume - s.volume) / s.volume < 0.015


def test_known_volumes():
    assert_allclose(_sample("cylinder").volume, math.pi * 100 * 100)
    assert_allclose(_sample("box").volume, 40 * 20 * 100)
    assert_allclose(_sample("stepped_shaft").volume, math.pi * (225 * 40 + 100 * 50 + 36 * 30))
    assert_allclose(_sample("torus").volume, 2 * math.pi**2 * 30 * 64)
    assert_allclose(_sample("box_cylinders").volume, 60**3 + 2 * math.pi * 144 * 80)
    assert _sample("mug").volume is None


@pytest.mark.parametrize("name", NAMES)
def test_deterministic(name):
    a = make_sample(name, resolution=3.0, noise=0.002, random_state=7)
    b = make_sample(name, resolution=3.0, noise=0.002, random_state=7)
    assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert_array_equal(a.mesh.faces, b.mesh.faces)


def test_noise_is_gaussian_of_requested_size_and_seeded():
    clean = make_sample("cylinder")
    noisy = make_sample("cylinder", noise=0.001, random_state=3)
    other = make_sample("cylinder", noise=0.001, random_state=4)
    assert_array_equal(clean.mesh.faces, noisy.mesh.faces)
    d = noisy.mesh.vertices - clean.mesh.vertices
    sigma = 0.001 * np.linalg.norm(clean.mesh.extents)
    assert_allclose(d.std(), sigma, rtol=0.05)
    assert abs(d.mean()) < 0.1 * sigma
    assert not np.array_equal(noisy.mesh.vertices, other.mesh.vertices)
    assert noisy.mesh.is_watertight and noisy.mesh.volume > 0
    assert noisy.options["noise"] == 0.001


@pytest.mark.parametrize("name", ["cylinder", "tee", "airfoil"])
def test_resolution_controls_face_count(name):
    coarse = make_sample(name, resolution=2 * SAMPLES[name].default_resolution)
    fine = _sample(name)
    ratio = len(fine.mesh.faces) / len(coarse.mesh.faces)
    assert 3.0 < ratio < 5.0
    assert coarse.mesh.is_watertight


@pytest.mark.parametrize("name", NAMES)
def test_components_are_described(name):
    s = _sample(name)
    assert s.components
    assert s.description
    for comp in s.components:
        assert comp.kind in KINDS
        assert comp.material in ("added", "removed")
        json.dumps(comp.params)  # analytic description is plain data
    json.dumps(s.caps)
    assert len(set(s.component_names)) == len(s.components)


def test_expected_kinds():
    kinds = {n: [c.kind for c in _sample(n).components] for n in NAMES}
    assert kinds["cylinder"] == ["extrusion"]
    assert kinds["torus"] == kinds["torus_arc"] == ["revolve"]
    assert kinds["cone_frustum"] == ["loft"]
    assert kinds["spring"] == ["helical"]
    assert kinds["airfoil"] == ["loft"]
    assert kinds["curved_sweep"] == ["sweep"]
    assert kinds["tee"] == ["extrusion", "extrusion"]
    assert kinds["stepped_shaft"] == ["extrusion"] * 3
    assert kinds["mug"] == ["extrusion", "extrusion", "revolve"]
    assert [c.material for c in _sample("mug").components] == ["added", "removed", "added"]


@pytest.mark.parametrize("name", NAMES)
def test_component_of_points_on_each_analytic_surface(name):
    s = _sample(name)
    for i, comp in enumerate(s.components):
        p = comp.surface_points(400, random_state=i)
        assert p.shape == (400, 3)
        d = s.component_distances(p)
        assert d.shape == (400, len(s.components))
        assert d[:, i].max() < 1e-6 * s.size
        # where no other lateral surface and no cap is as near, the label is this component
        others = np.delete(d, i, axis=1)
        clear = np.ones(len(p), dtype=bool)
        if others.shape[1]:
            clear &= others.min(axis=1) > s.tolerance
        if s.caps:
            clear &= s.cap_distances(p).min(axis=1) > 1e-3 * s.size
        assert clear.mean() > 0.5
        assert_array_equal(s.component_of(p[clear]), i)


@pytest.mark.parametrize("name", NAMES)
def test_component_of_far_points_and_caps(name):
    s = _sample(name)
    centre = s.mesh.bounds.mean(axis=0)
    rng = np.random.default_rng(0)
    far = centre + 2 * s.size * (rng.normal(size=(50, 3)) + 3.0)
    assert_array_equal(s.component_of(far), -1)
    for cap in s.caps:
        if cap["surface"] == "disc":
            n = np.asarray(cap["normal"])
            e = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            e /= np.linalg.norm(e)
            point = np.asarray(cap["center"]) + 0.5 * (cap["radius"] + cap["inner_radius"]) * e
        else:
            assert cap["surface"] == "polygon"
            prof = np.asarray(cap["profile"]).mean(axis=0)
            n = np.asarray(cap["normal"])
            e1 = np.asarray(cap["e1"])
            point = np.asarray(cap["origin"]) + prof[0] * e1 + prof[1] * np.cross(n, e1)
        assert s.component_of(point)[0] == -1, cap


@pytest.mark.parametrize("name", NAMES)
def test_every_component_appears_on_the_mesh(name):
    s = _sample(name)
    labels = s.vertex_labels()
    assert labels.shape == (len(s.mesh.vertices),)
    counts = np.bincount(labels + 1, minlength=len(s.components) + 1)
    assert (counts[1:] > 100).all(), dict(zip(["none", *s.component_names], counts, strict=True))
    assert_array_equal(s.face_labels(), s.component_of(s.mesh.triangles_center))


def test_component_of_geometry():
    s = _sample("cylinder")
    # points at a known distance from the lateral surface of r=10, z 0..100
    p = np.array([[11.0, 0, 50], [0, -9.5, 10], [10, 0, 103], [0, 0, 50], [3, 0, 0]])
    assert_allclose(s.components[0].distance(p), [1.0, 0.5, 3.0, 10.0, 7.0])
    assert_array_equal(s.component_of(p), [0, 0, -1, -1, -1])
    assert_array_equal(s.component_of(p, tol=5.0), [0, 0, 0, -1, -1])  # (3, 0, 0) is on a cap
    tee = _sample("tee")
    q = np.array([[-40, 0, 10], [0, 8, 40], [0, 0, 60], [0, 0, -10], [60, 0, 0]])
    assert_array_equal(tee.component_of(q), [0, 1, -1, 0, -1])
    mug = _sample("mug")
    q = np.array([[30, 0, 70], [-26, 0, 40], [0, 0, 6], [28 + 26, 0, 40], [28, 0, 80]])
    assert_array_equal(mug.component_of(q), [0, 1, -1, 2, -1])


def test_component_of_rejects_bad_points():
    s = _sample("cylinder")
    with pytest.raises(ValueError, match="shape"):
        s.component_of(np.zeros((4, 2)))
    assert s.component_of(np.zeros((0, 3))).shape == (0,)


def test_box_cad_triangles_is_minimal():
    s = make_sample("box", cad_triangles=True)
    assert len(s.mesh.faces) == 12
    assert len(s.mesh.vertices) == 8
    assert_allclose(s.mesh.volume, 80_000)
    assert_allclose(s.mesh.extents, [40, 20, 100])


@pytest.mark.parametrize("name", NAMES)
def test_cad_triangles(name):
    s = _sample(name, cad=True)
    m = s.mesh
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert len(m.faces) < len(_sample(name).mesh.faces)
    assert s.options["cad_triangles"] is True


@pytest.mark.parametrize("name", ["cylinder", "tee", "plate_boss", "stepped_shaft"])
def test_cad_triangles_are_long_slivers(name):
    m = _sample(name, cad=True).mesh
    assert np.mean(_min_angles(m) < 10.0) > 0.3


@pytest.mark.parametrize("target", [10_000, 50_000, 200_000])
def test_benchmark_mesh_face_count(target):
    m = make_benchmark_mesh(target)
    assert abs(len(m.faces) - target) <= 0.15 * target
    assert m.is_watertight and m.volume > 0
    assert np.mean(_min_angles(m) < 10.0) < 0.005


def test_benchmark_mesh_noise_is_seeded():
    a = make_benchmark_mesh(10_000, random_state=1, noise=0.001)
    b = make_benchmark_mesh(10_000, random_state=1, noise=0.001)
    c = make_benchmark_mesh(10_000, random_state=2, noise=0.001)
    assert_array_equal(a.vertices, b.vertices)
    assert not np.array_equal(a.vertices, c.vertices)


@pytest.mark.parametrize("kwargs, match", [
    ({"name": "sphere"}, "unknown sample"),
    ({"name": "cylinder", "resolution": -1.0}, "resolution"),
    ({"name": "cylinder", "resolution": float("nan")}, "resolution"),
    ({"name": "cylinder", "resolution": 1e-3}, "too many faces"),
    ({"name": "cylinder", "noise": -0.1}, "noise"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_sample(**kwargs)


def test_benchmark_bad_target():
    with pytest.raises(ValueError, match="n_faces_target"):
        make_benchmark_mesh(10)
