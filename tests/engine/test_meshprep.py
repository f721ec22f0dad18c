import os

import numpy as np
import pytest
import trimesh

from freecad_pcs.engine import meshprep
from freecad_pcs.engine.types import MeshError


def _write(mesh, path, **kw):
    mesh.export(path, **kw)
    return path


@pytest.mark.parametrize("ext,kw", [(".stl", {"file_type": "stl"}),
                                    (".stl", {"file_type": "stl_ascii"}),
                                    (".obj", {}), (".ply", {}), (".off", {})])
def test_load_formats(tmp_path, ext, kw):
    box = trimesh.creation.box((40, 20, 100))
    path = _write(box, str(tmp_path / f"box{ext}"), **kw)
    m = meshprep.load_mesh(path)
    assert m.input_faces == 12
    assert m.n_components == 1 and m.n_boundary_edges == 0
    # refined: every working edge is at most diag/60 long, faces map back to the 12 input faces
    assert m.max_edge_length <= m.bbox_diagonal / 60 + 1e-9
    assert set(np.unique(m.face_map)) == set(range(12))
    # outward normals: the mesh volume is positive and normals point away from the centre
    v = m.vertices[m.faces]
    vol = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6
    assert vol == pytest.approx(40 * 20 * 100, rel=1e-9)


def test_ascii_and_binary_stl_agree(tmp_path):
    cyl = trimesh.creation.cylinder(radius=5, height=20, sections=24)
    a = meshprep.load_mesh(_write(cyl, str(tmp_path / "a.stl"), file_type="stl_ascii"))
    b = meshprep.load_mesh(_write(cyl, str(tmp_path / "b.stl"), file_type="stl"))
    assert a.n_faces == b.n_faces and a.n_vertices == b.n_vertices
    np.testing.assert_allclose(np.sort(a.vertices, axis=0), np.sort(b.vertices, axis=0),
                               atol=1e-5)


def test_missing_empty_and_garbage(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        meshprep.load_mesh(str(tmp_path / "nope.stl"))
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(MeshError, match="empty"):
        meshprep.load_mesh(str(empty))
    junk = tmp_path / "junk.obj"
    junk.write_text("this is not a mesh\nat all\n")
    with pytest.raises(MeshError):
        meshprep.load_mesh(str(junk))
    pts = tmp_path / "points.ply"
    pts.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    with pytest.raises(MeshError, match="no faces|no triangle|holds no"):
        meshprep.load_mesh(str(pts))
    txt = tmp_path / "x.txt"
    txt.write_text("x")
    with pytest.raises(MeshError, match="unsupported"):
        meshprep.load_mesh(str(txt))


def test_nan_and_degenerate():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0]], float)
    with pytest.raises(MeshError, match="NaN"):
        meshprep.prepare_arrays(v, [[0, 1, 2], [1, 2, 3]])
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(MeshError, match="degenerate"):
        meshprep.prepare_arrays(v, [[0, 1, 2], [0, 0, 1]])
    with pytest.raises(MeshError, match="no faces"):
        meshprep.prepare_arrays(v, np.zeros((0, 3), int))
    with pytest.raises(MeshError, match="out of range"):
        meshprep.prepare_arrays(v, [[0, 1, 5]])


def test_clean_merges_duplicates_and_reports_open_components():
    box = trimesh.creation.box((2, 2, 2))
    # unmerged soup + a duplicated face + a degenerate face + a second, open component
    soup_v = box.vertices[box.faces].reshape(-1, 3)
    soup_f = np.arange(len(soup_v)).reshape(-1, 3)
    extra_v = np.array([[5, 0, 0], [6, 0, 0], [5, 1, 0]], float)
    v = np.vstack([soup_v, extra_v])
    n0 = len(soup_v)
    f = np.vstack([soup_f, soup_f[:1], [[0, 0, 1]], [[n0, n0 + 1, n0 + 2]]])
    m = meshprep.prepare_arrays(v, f, refine=False)
    assert m.n_vertices == 8 + 3
    assert m.n_faces == 12 + 1
    assert m.n_components == 2
    assert m.n_boundary_edges == 3
    assert any("open mesh" in w for w in m.warnings)
    assert any("2 connected components" in w for w in m.warnings)
    # face_map points back at input faces
    assert m.face_map.max() == len(f) - 1


def test_orientation_fixed_for_flipped_faces():
    box = trimesh.creation.box((3, 2, 1))
    f = box.faces.copy()
    f[::3] = f[::3, ::-1]  # break the winding of every third face
    m = meshprep.prepare_arrays(box.vertices, f, refine=False)
    c = m.vertices.mean(axis=0)
    cent = m.vertices[m.faces].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", m.face_normals, cent - c) > 0)


def test_orientation_of_several_shells_with_flips_and_a_moebius_strip():
    rng = np.random.RandomState(3)
    parts = [trimesh.creation.icosphere(2), trimesh.creation.box((2, 3, 4)),
             trimesh.creation.annulus(1, 2, 1, sections=24)]
    for k, p in enumerate(parts):
        p.apply_translation((5 * k, 0, 0))
    # a Moebius strip: no consistent winding, the search tree decides
    u = np.linspace(0, 2 * np.pi, 41)[:-1]
    ring = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], axis=1) * 3 + [0, 8, 0]
    axis = np.stack([np.cos(u / 2) * np.cos(u), np.cos(u / 2) * np.sin(u), np.sin(u / 2)], 1)
    mv = np.vstack([ring + 0.5 * axis, ring - 0.5 * axis])
    n = len(u)
    mf = [[i, (i + 1) % n, n + i] for i in range(n - 1)]
    mf += [[(i + 1) % n, n + (i + 1) % n, n + i] for i in range(n - 1)]
    mf += [[n - 1, n, 2 * n - 1], [n, 0, 2 * n - 1]]  # the half twist closes the strip
    v = np.vstack([p.vertices for p in parts] + [mv])
    offs = np.cumsum([0] + [len(p.vertices) for p in parts])
    f = np.vstack([p.faces + o for p, o in zip(parts, offs)] + [np.asarray(mf) + offs[-1]])
    f = np.vstack([f, f[:3]])  # non-manifold edges too
    flipped = rng.rand(len(f)) < 0.4
    f[flipped] = f[flipped][:, ::-1]
    got, ncomp = meshprep.orient_faces(v, f.copy())
    assert ncomp >= 4  # three shells and the strip, split further at non-manifold edges
    # every face is its input face, re-wound or not
    assert np.array_equal(np.sort(got, axis=1), np.sort(f, axis=1))
    # each closed shell wound consistently and outward (trimesh's own checks)
    start = 0
    for p in parts:
        rows = slice(start, start + len(p.faces))
        start += len(p.faces)
        shell = trimesh.Trimesh(v, got[rows], process=False)
        assert shell.is_winding_consistent and shell.volume > 0


def test_clean_unique_rows_equal_numpy_unique():
    rng = np.random.RandomState(0)
    a = rng.randint(0, 5, size=(3000, 3)).astype(np.int64)
    a[::7] *= 1_000_000_007
    _, first, inverse = np.unique(a, axis=0, return_index=True, return_inverse=True)
    got_first, got_inverse = meshprep._unique_rows(a)
    assert np.array_equal(got_first, first) and np.array_equal(got_inverse, inverse.ravel())


def test_refinement_is_conforming():
    box = trimesh.creation.box((40, 20, 100))
    m = meshprep.prepare_arrays(box.vertices, box.faces, max_edge=3.0)
    assert m.max_edge_length <= 3.0 + 1e-9
    assert m.n_boundary_edges == 0 and m.n_nonmanifold_edges == 0  # no T-junctions
    area = m.face_areas.sum()
    assert area == pytest.approx(2 * (40 * 20 + 40 * 100 + 20 * 100), rel=1e-9)


def test_principal_directions_on_cylinder(sample_cache):
    s = sample_cache("cylinder")
    m = meshprep.from_trimesh(s.mesh)
    side = (np.abs(m.vertices[:, 2] - m.vertices[:, 2].mean()) < 30) & (
        np.abs(m.vertex_normals[:, 2]) < 0.05)
    assert side.sum() > 100
    # K_max goes around the circumference, K_min along the axis (z)
    assert np.degrees(np.arcsin(np.abs(m.kmax[side, 2]).max())) < 2.0
    assert np.degrees(np.arccos(np.abs(m.kmin[side, 2]).min())) < 2.0
    radial = m.vertices[side, :2] - m.vertices[side, :2].mean(axis=0)
    radial /= np.linalg.norm(radial, axis=1)[:, None]
    assert np.all((m.vertex_normals[side, :2] * radial).sum(axis=1) > 0.999)


def test_mesh_info_counts(tmp_path):
    box = trimesh.creation.box((1, 1, 1))
    path = _write(box, os.path.join(tmp_path, "b.off"))
    info = meshprep.load_mesh(path).info()
    assert info["vertices"] == 8 and info["faces"] == 12
    assert info["bbox_diagonal"] == pytest.approx(np.sqrt(3))


def test_vertex_normals_equal_the_add_at_sums():
    m = trimesh.creation.icosphere(3)
    v, f = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    vn, _, _, _ = meshprep.vertex_normals_area_weighted(v, f)
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    want = np.zeros_like(v)
    for k in range(3):
        np.add.at(want, f[:, k], cr)
    want /= np.maximum(np.linalg.norm(want, axis=1), 1e-300)[:, None]
    assert np.array_equal(vn, want)
