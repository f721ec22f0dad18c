"""From sections to sweep sets (issue 3): the whole engine on generated parts and real meshes."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from freecad_pcs.engine.outliers import find_outliers, neighbourhood_frequency
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh
from freecad_pcs.engine.resultio import PcsResult
from freecad_pcs.engine.similarity import (SimilarityParams, describe_sections, pair_vectors,
                                           resample_polyline, similarity_graph)
from freecad_pcs.engine.types import Cancelled, Section

from conftest import REPO, shared_mesh

sys.path.insert(0, os.path.join(REPO, "benchmarks"))
import eval_samples  # noqa: E402

# every generated part meets the bar (purity, coverage, set count) at the default seeds
PARTS = ["airfoil", "box", "box_cylinders", "cone_frustum", "curved_sweep", "cylinder", "mug",
         "plate_boss", "spring", "stepped_shaft", "tee", "torus", "torus_arc"]


@pytest.fixture(scope="module")
def analysed(sample_cache):
    cache = {}

    def get(name, seeds=400, random_state=0):
        key = (name, seeds, random_state)
        if key not in cache:
            s = sample_cache(name)
            res, model = analyze_mesh(s.mesh, AnalysisParams(n_seeds=seeds,
                                                             random_state=random_state))
            cache[key] = (s, res, model)
        return cache[key]
    return get


@pytest.mark.parametrize("name", PARTS)
def test_sets_are_pure_cover_components_and_are_few(analysed, name):
    s, res, _ = analysed(name)
    ev = eval_samples.evaluate(s, res)
    assert ev["min_purity"] >= 0.9, ev
    assert ev["covered"], ev["coverage"]
    assert ev["sets"] <= 3 * ev["components"], ev


@pytest.mark.parametrize("name,random_state", [("mug", 3), ("mug", 6), ("plate_boss", 6),
                                               ("plate_boss", 7), ("box_cylinders", 3)])
def test_bar_holds_for_other_random_seeds(analysed, name, random_state):
    # seeds that once failed (the mug's handle rejected, the plate's stubs not joined); the
    # whole sweep over random seeds 0-9 is in docs/quality.md
    s, res, _ = analysed(name, random_state=random_state)
    ev = eval_samples.evaluate(s, res)
    assert ev["min_purity"] >= 0.9, ev
    assert ev["covered"], ev["coverage"]
    assert ev["sets"] <= 3 * ev["components"], ev


def test_kinds_of_the_main_sets(analysed):
    expect = {"cylinder": "extrusion", "torus_arc": "revolve", "spring": "helical",
              "curved_sweep": "sweep", "cone_frustum": "loft", "tee": "extrusion"}
    for name, kind in expect.items():
        _, res, _ = analysed(name)
        biggest = max(res.sets, key=lambda st: st["n_full"])
        assert biggest["kind"] == kind, (name, biggest["kind"])


def test_default_selection_builds_one_set_per_region(analysed):
    _, res, _ = analysed("stepped_shaft")
    on = [st for st in res.sets if st["enabled"]]
    assert len(on) == 3
    assert all(st["params"]["profile"]["primitive"]["type"] == "circle" for st in on)
    radii = sorted(st["params"]["profile"]["primitive"]["radius"] for st in on)
    np.testing.assert_allclose(radii, [6, 10, 15], rtol=0.02)


def _ring(c, normal, r=5.0, n=60, phase=0.0):
    from freecad_pcs.engine.similarity import plane_basis

    u, v = plane_basis(normal)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + phase
    pts = np.asarray(c) + r * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
    nrm = (pts - c) / r
    return pts, nrm


def _section(i, c, normal, **kw):
    pts, nrm = _ring(c, normal, **kw)
    return Section(id=i, seed_vertex=i, origin=pts[0], normal=np.asarray(normal, float),
                   points=pts, normals=nrm, closed=True, gauss_fit_error=0.0)


def test_similarity_is_zero_for_same_section_from_another_start_point():
    # regression: the paper's D depends on where each polyline starts; aligned it does not
    a = _section(0, [0, 0, 0], [0, 0, 1])
    b = _section(1, [0, 0, 0], [0, 0, -1], phase=1.234)  # other start, reversed normal
    d = describe_sections([a, b])
    v = pair_vectors(d, [0], [1], SimilarityParams())[0]
    np.testing.assert_allclose(v, 0, atol=1e-6)
    c = _section(2, [0, 0, 3], [0, 0, 1], r=10.0)
    d = describe_sections([a, c])
    v = pair_vectors(d, [0], [1], SimilarityParams())[0]
    assert v[2] == pytest.approx(1.0)  # twice the size: S = 1 doubling
    assert v[3] == pytest.approx(0, abs=1e-6)  # same shape


def _polygon_section(i, corners, start=0, reverse=False):
    """A closed planar polygon (z = 0) densely sampled, from corner ``start``."""
    c = np.asarray(corners, float)
    c = np.roll(c, -start, axis=0)
    if reverse:
        c = c[::-1]
    pts = []
    for a, b in zip(c, np.roll(c, -1, axis=0)):
        t = np.linspace(0, 1, 40, endpoint=False)[:, None]
        pts.append(a + t * (b - a))
    p2 = np.vstack(pts)
    p3 = np.column_stack([p2, np.zeros(len(p2))])
    rad = p3 - p3.mean(axis=0)
    nrm = rad / np.linalg.norm(rad, axis=1)[:, None]
    return Section(id=i, seed_vertex=i, origin=p3[0], normal=np.array([0.0, 0, 1]),
                   points=p3, normals=nrm, closed=True, gauss_fit_error=0.0)


RECT = [(-30, 0), (30, 0), (30, 10), (-30, 10)]
TEE = [(-30, 0), (30, 0), (30, 10), (12, 10), (12, 40), (-12, 40), (-12, 10), (-30, 10)]
SQUARE = [(-5, -5), (5, -5), (5, 5), (-5, 5)]


def _brute_force_d(desc, i, j):
    """1 - max |<z_i, variant(z_j) shifted>|^2 over every cyclic shift, by plain loops."""
    zi = desc.z[i, 0]
    best = 0.0
    for v in range(4):
        for s in range(len(zi)):
            best = max(best, abs(np.vdot(np.roll(desc.z[j, v], s), zi)))
    return 1.0 - best ** 2


def test_shape_term_of_closed_sections_matches_brute_force():
    # regression: the FFT correlation was n times too large, so D was clipped to 0 for every
    # closed pair and a T-profile looked like the plate's rectangle
    secs = [_polygon_section(0, RECT), _polygon_section(1, TEE), _polygon_section(2, SQUARE),
            _polygon_section(3, RECT, start=2, reverse=True)]
    secs.append(_section(4, [0, 0, 0], [0, 0, 1], r=5.0))
    d = describe_sections(secs)
    sp = SimilarityParams()
    pairs = [(0, 1), (1, 0), (0, 2), (2, 4), (1, 3), (0, 3)]
    v = pair_vectors(d, [a for a, _ in pairs], [b for _, b in pairs], sp)
    for (a, b), row in zip(pairs, v):
        assert row[3] * sp.d_scale == pytest.approx(_brute_force_d(d, a, b), abs=1e-9)
    assert v[0, 3] * sp.d_scale > 0.2  # rectangle vs T: clearly another shape
    assert v[0, 3] == pytest.approx(v[1, 3])  # symmetric
    assert 0.005 < v[3, 3] * sp.d_scale < 0.1  # square vs circle: close, not equal
    assert v[5, 3] == pytest.approx(0, abs=1e-6)  # same rectangle, other start and direction


def test_similarity_graph_equals_every_pair_computed(rng):
    # the graph computes the shape term only where it can matter: same answer as all pairs
    secs = []
    for i in range(60):
        nrm = rng.normal(size=3) if i % 3 else [0, 0, 1]
        if i % 2:
            secs.append(_section(i, rng.uniform(-20, 20, 3), nrm, r=rng.uniform(3, 6)))
        else:
            w, h = rng.uniform(2, 8, 2)
            sec = _polygon_section(i, [(-w, -h), (w, -h), (w, h), (-w, h)])
            secs.append(dataclasses.replace(sec, points=sec.points + rng.uniform(-20, 20, 3)))
    sp = SimilarityParams(k=6, n_candidates=80)  # every section is a candidate of every other
    g = similarity_graph(secs, sp)
    d = describe_sections(secs)
    for i in range(len(secs)):
        others = np.array([j for j in range(len(secs)) if j != i])
        full = np.linalg.norm(pair_vectors(d, np.full(len(others), i), others, sp), axis=1)
        np.testing.assert_allclose(g.distances[i], np.sort(full)[:6], rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(g.vectors[i], axis=1), g.distances[i])


def test_degenerate_sections_never_list_themselves():
    # five zero-size sections leave rows with fewer than k finite candidates: the pruned
    # graph once let a section back in as its own neighbour
    secs = []
    for i in range(5):  # all points of a section coincide: size 0, every bound infinite
        p = np.repeat([[0.0, 0.0, float(i)]], 4, axis=0)
        secs.append(Section(id=i, seed_vertex=i, origin=p[0], normal=np.array([0, 0, 1.0]),
                            points=p, normals=np.tile([1.0, 0, 0], (4, 1)), closed=True,
                            gauss_fit_error=0.0))
    with np.errstate(all="ignore"):
        g = similarity_graph(secs, SimilarityParams(k=3))
    assert not any(i in g.neighbors[i] for i in range(len(secs)))


def test_descriptors_resample_each_section_as_resample_polyline(rng):
    # describe_sections resamples all sections in one interpolation; same as one at a time
    secs = []
    for i in range(12):
        pts = np.cumsum(rng.normal(size=(int(rng.randint(3, 40)), 3)), axis=0)
        secs.append(Section(id=i, seed_vertex=i, origin=pts[0], normal=rng.normal(size=3),
                            points=pts, normals=rng.normal(size=pts.shape), closed=bool(i % 2),
                            gauss_fit_error=0.0))
    d = describe_sections(secs, 50)
    for i, sec in enumerate(secs):
        np.testing.assert_allclose(d.resampled[i], resample_polyline(sec.points, 50, sec.closed),
                                   atol=1e-9)
    assert d.closed.tolist() == [bool(i % 2) for i in range(12)]


def test_resample_equal_spacing():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 3, 0]], float)
    r = resample_polyline(pts, 5, closed=False)
    np.testing.assert_allclose(r, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0], [1, 3, 0]],
                               atol=1e-12)
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    rc = resample_polyline(square, 8, closed=True)  # spacing L/n, no repeated end point
    np.testing.assert_allclose(rc[:3], [[0, 0, 0], [0.5, 0, 0], [1, 0, 0]], atol=1e-12)
    assert len(rc) == 8 and not np.allclose(rc[-1], rc[0])


def test_planted_random_sections_are_outliers(rng):
    # 200 sections along a straight tube plus 20 planted with random orientation and size
    secs = [_section(i, [0, 0, 0.5 * i], [0, 0, 1]) for i in range(200)]
    planted = []
    for k in range(20):
        nrm = rng.normal(size=3)
        c = [rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 100)]
        planted.append(len(secs))
        secs.append(_section(len(secs), c, nrm, r=rng.uniform(1, 12)))
    g = similarity_graph(secs, SimilarityParams(k=10))
    out = find_outliers(g.neighbors, 4.0)
    good = np.ones(len(secs), bool)
    good[planted] = False
    assert out[planted].mean() >= 0.9
    assert out[good].mean() <= 0.05
    f = neighbourhood_frequency(g.neighbors)
    assert f.sum() == g.neighbors.size


def test_frequency_counts_the_copies_a_representative_stands_for():
    nb = np.array([[1, 2], [0, 2], [0, 1], [0, 1]])
    np.testing.assert_array_equal(neighbourhood_frequency(nb), [3, 3, 2, 0])
    # row 0 stands for 3 coinciding sections, row 3 for 2 (K = 2): 0's copies list it twice,
    # and a listing by a row counts as many sections as it stands for, but only in the
    # K - (m - 1) slots its own copies leave free (row 0: none, row 3: its first)
    np.testing.assert_array_equal(neighbourhood_frequency(nb, [3, 1, 1, 2]),
                                  [1 + 1 + 2 + 2, 0 + 1 + 0 + 0, 0 + 1 + 0, 0 + 1])
    with pytest.raises(ValueError, match="copies"):
        neighbourhood_frequency(nb, [1, 1, 0, 1])


def test_planted_sections_are_outliers_with_copies_grouped(rng):
    # as the pipeline runs it: a short tube whose rings were each found by three seeds (the
    # copies are grouped into one representative), plus planted random sections
    from freecad_pcs.engine.similarity import duplicate_groups

    secs = []
    for i in range(100):  # a tube of 100 distinct rings: 300 sections
        for _ in range(3):
            secs.append(_section(len(secs), [0, 0, 0.5 * i], [0, 0, 1]))
    stub = []
    for i in range(4):  # a short stub elsewhere (the plate beside a boss): 4 rings, 12 seeds each
        stub.append(len(secs))
        for _ in range(12):
            secs.append(_section(len(secs), [200.0, 0, 2.0 * i], [1, 0, 0], r=8.0))
    planted = []
    for _ in range(8):
        planted.append(len(secs))
        c = [rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 50)]
        secs.append(_section(len(secs), c, rng.normal(size=3), r=rng.uniform(1, 12)))
    sp = SimilarityParams(k=10)
    d = describe_sections(secs)
    rep = duplicate_groups(d, sp, 0.05)
    reps = np.unique(rep)
    assert len(reps) == 100 + 4 + 8
    copies = np.bincount(rep, minlength=len(secs))[reps]
    g = similarity_graph([secs[i] for i in reps], sp)
    out = dict(zip(reps.tolist(), find_outliers(g.neighbors, 4.0, copies)))
    assert all(out[i] for i in planted)
    assert not any(out[int(r)] for r in reps if r not in planted)
    # without the copies counted, the stub (each ring listed by its 3 fellows) would go
    plain = dict(zip(reps.tolist(), find_outliers(g.neighbors, 4.0)))
    assert all(plain[i] for i in stub)


def test_result_json_round_trip(analysed, tmp_path):
    _, res, _ = analysed("tee")
    path = tmp_path / "r.json"
    res.to_json(str(path))
    back = PcsResult.from_json(str(path))
    assert len(back.sections) == len(res.sections)
    assert back.sets == json.loads(path.read_text())["sets"]
    np.testing.assert_array_equal(back.labels, res.labels)
    np.testing.assert_array_equal(back.outlier, res.outlier)
    np.testing.assert_allclose(back.sections[5].points, res.sections[5].points, rtol=1e-7)
    doc = json.loads(path.read_text())
    for key in ("schema_version", "mesh", "params", "sections", "sets", "alternatives",
                "timings"):
        assert key in doc
    for key in ("load", "curvature", "seeds", "sections", "similarity", "outliers",
                "embedding", "clustering", "sweeps", "total"):
        assert key in doc["timings"]
    assert doc["params"]["random_state"] == 0
    assert set(doc["sets"][0]) >= {"id", "section_ids", "kind", "params", "material",
                                   "ambiguous_with"}


def test_alternatives_are_other_labelings(analysed):
    found = 0
    for name in ("mug", "box_cylinders", "tee", "stepped_shaft", "cone_frustum", "airfoil"):
        _, res, _ = analysed(name)
        found += len(res.alternatives)
        chosen = res.labels.tolist()
        for alt in res.alternatives:
            assert alt["labels"] != chosen
            assert len(alt["labels"]) == len(res.sections)
            assert alt["n_sets"] == max(alt["labels"]) + 1
    assert found >= 1


def test_progress_and_cancel(sample_cache):
    s = sample_cache("cylinder")
    seen = []
    analyze_mesh(s.mesh, AnalysisParams(n_seeds=60), progress=lambda st, f, m: seen.append(f))
    assert seen and seen[-1] == 1.0 and all(b >= a for a, b in zip(seen, seen[1:]))
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3
    with pytest.raises(Cancelled):
        analyze_mesh(s.mesh, AnalysisParams(n_seeds=200), cancel=cancel)


def test_rocker_arm_runs_to_4_to_20_sets():
    path = shared_mesh("rocker-arm.obj")
    res, _ = analyze_mesh(path, AnalysisParams(n_seeds=600))
    assert 4 <= len(res.sets) <= 20
    assert res.summary["sections"] >= 550


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "freecad_pcs", *args], capture_output=True,
                          text=True, cwd=cwd or REPO, timeout=600)


def test_cli_sections_and_determinism(tmp_path, sample_cache):
    s = sample_cache("tee")
    mesh = tmp_path / "tee.stl"
    s.mesh.export(str(mesh))
    outs = []
    for k in range(2):
        out = tmp_path / f"s{k}.json"
        r = _cli("sections", str(mesh), "--out", str(out), "--seeds", "60", "--random-seed",
                 "7", *(["--plot", str(tmp_path / "s.png")] if k == 0 else []))
        assert r.returncode == 0, r.stderr
        assert len(r.stdout.strip().splitlines()) == 1 and "sections" in r.stdout
        doc = json.loads(out.read_text())
        doc.pop("timings")
        outs.append(doc)
    assert outs[0] == outs[1]
    assert (tmp_path / "s.png").stat().st_size > 10_000
    assert outs[0]["params"]["random_state"] == 7 and len(outs[0]["sections"]) >= 50


def test_cli_analyze(tmp_path, sample_cache):
    s = sample_cache("stepped_shaft")
    mesh = tmp_path / "shaft.obj"
    s.mesh.export(str(mesh))
    out, png = tmp_path / "r.json", tmp_path / "sets.png"
    r = _cli("analyze", str(mesh), "--out", str(out), "--plot", str(png), "--seeds", "300")
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert len(text.strip().splitlines()) == 1  # written compact (one line)
    doc = json.loads(text)
    assert 3 <= len(doc["sets"]) <= 9
    assert png.stat().st_size > 10_000
    assert doc["model"]["bodies"] and "compose" in doc["timings"]
    # --no-compose: the same sections and sets, no whole-part model
    bare = tmp_path / "bare.json"
    r = _cli("analyze", str(mesh), "--out", str(bare), "--seeds", "300", "--no-compose")
    assert r.returncode == 0, r.stderr
    plain = json.loads(bare.read_text())
    assert "model" not in plain and "compose" not in plain["timings"]
    assert plain["sets"] == doc["sets"] and len(plain["sections"]) == len(doc["sections"])


@pytest.mark.parametrize("content,suffix,msg", [
    (None, ".stl", "not found"),
    (b"", ".stl", "empty"),
    (b"hello world\n", ".obj", "cannot read|holds no|no faces|no vertices"),
    (b"v 0 0 0\nv 1 0 0\nv nan 0 0\nf 1 2 3\n", ".obj", "NaN"),
    (b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", ".obj", "degenerate"),
    (b"x", ".txt", "unsupported"),
    # random bytes: no binary STL (the triangle count does not fit), nor text
    (bytes(np.random.default_rng(5).integers(0, 256, 3000, dtype=np.uint8)), ".stl",
     "cannot read .* as a mesh"),
])
def test_cli_bad_input_exit_2_one_line(tmp_path, content, suffix, msg):
    import re

    path = tmp_path / f"bad{suffix}"
    if content is not None:
        path.write_bytes(content)
    for cmd in ("sections", "analyze"):
        r = _cli(cmd, str(path), "--out", str(tmp_path / "o.json"))
        assert r.returncode == 2, (cmd, r.returncode, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and re.search(msg, lines[0]), r.stderr
        assert "Traceback" not in r.stderr


def test_cli_bad_arguments_exit_2(tmp_path):
    r = _cli("sections", "x.stl", "--seeds", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = _cli("analyze", "x.stl", "--min-set-percent", "120")
    assert r.returncode == 2 and "0..100" in r.stderr


def test_compact_result_json_holds_the_same_numbers(analysed):
    import json

    _, result, _ = analysed("tee")
    compact, indented = result.to_json(indent=None), result.to_json()
    assert len(compact) < len(indented)
    assert json.loads(compact) == json.loads(indented)
    # the one-pass row formatter gives the numbers the per-number one gives
    from freecad_pcs.engine import resultio

    rows = np.array([[1.23456789123, -0.000123456789, 5e-12], [1e20, 3.0, -7.25]])
    assert resultio._rows(rows, 8) == [resultio._vec(r, 8) for r in rows]
    assert resultio._rows(np.array([[np.nan, 1.0]]), 5) == [[None, 1.0]]
    # the compact writer's text rows: the same numbers, NaN as null, empty as []
    for a in (rows, np.array([[np.nan, 1.0]]), np.zeros((0, 3)), np.array([[-0.0, 1e-300, 2.5]])):
        assert json.loads(resultio._rows_json(a, 8)) == resultio._rows(a, 8)
    assert "NaN" not in compact and "\n" not in compact.strip()


def test_the_engine_runs_on_one_blas_thread_and_gives_the_setting_back():
    # threads fighting busy cores cost most on a loaded machine (busted's embedding took
    # 0.5-2.3 s with two OpenBLAS threads, 0.04 s with one): the run limits them, and the
    # caller (FreeCAD's GUI) gets its own setting back
    import sklearn.cluster  # noqa: F401 - its OpenMP runtime is a pool to limit too
    import trimesh
    from threadpoolctl import threadpool_info, threadpool_limits

    def threads():
        # every pool threadpoolctl sees: OpenBLAS on Debian 12; on Debian 13 numpy's BLAS is
        # the generic libblas.so.3, which it does not recognise, and only OpenMP shows
        return [i["num_threads"] for i in threadpool_info()]

    seen = []
    with threadpool_limits(2):
        before = threads()
        analyze_mesh(trimesh.creation.box((10.0, 6.0, 4.0)), AnalysisParams(n_seeds=40),
                     progress=lambda *a: seen.append(threads()))
        after = threads()
    assert before  # a BLAS or OpenMP pool is there to limit
    assert seen and all(t == [1] * len(before) for t in seen)
    assert after == before


def test_residual_directions_build_the_face_tree_once(sample_cache):
    # the compose stage's residual rounds look up the faces near the disagreeing points in
    # one KD-tree of face centres, kept on the model: the second round reuses it and finds
    # what a model without it finds
    from freecad_pcs.engine import meshprep
    from freecad_pcs.engine.pipeline import _residual_directions

    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    rng = np.random.default_rng(3)
    pts = m.vertices[rng.choice(len(m.vertices), 60, replace=False)]
    params = AnalysisParams(n_seeds=100, random_state=0)
    first = _residual_directions(m, [pts[:30], pts[30:]], params, 0, None)
    tree = m.derived["face_centre_tree"][2]
    again = _residual_directions(m, [pts], params, 0, None)
    assert m.derived["face_centre_tree"][2] is tree
    fresh = _residual_directions(dataclasses.replace(m, derived={}), [pts], params, 0, None)
    assert first[1] == again[1] == fresh[1] > 10
    assert len(again[0]) == len(fresh[0]) == len(first[0]) > 0
    for (d1, s1, w1), (d2, s2, w2) in zip(again[0], fresh[0]):
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(w1, w2)
        assert s1 == s2


def test_compose_work_ahead_gives_the_same_result(sample_cache, monkeypatch):
    # with two workers the mesh's own compose directions are computed in a child while the
    # sections are found (pipeline._start_early); the stage takes them and gives the result
    # it gives without them
    from freecad_pcs.engine import compose, pipeline

    mesh = sample_cache("tee").mesh
    taken = []
    real = compose._take_ahead

    def recording(plan, cache, ahead):
        taken.append(len(ahead or {}))
        return real(plan, cache, ahead)

    monkeypatch.setattr(compose, "_take_ahead", recording)
    ahead, _ = analyze_mesh(mesh, AnalysisParams(n_seeds=150, workers=2))
    assert taken and taken[0] >= 1
    monkeypatch.setattr(pipeline, "EARLY_MAX_FACES", 0)
    taken.clear()
    plain, _ = analyze_mesh(mesh, AnalysisParams(n_seeds=150, workers=2))
    assert taken and taken[0] == 0
    a, b = json.loads(ahead.to_json()), json.loads(plain.to_json())
    for r in (a, b):
        r.pop("timings", None)
        r.get("model", {}).pop("seconds", None)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # nothing ahead for the sections command, which stops before composing
    from freecad_pcs.engine import parallel

    started = []
    monkeypatch.setattr(pipeline, "EARLY_MAX_FACES", 10**9)
    monkeypatch.setattr(parallel, "Later", lambda fn: started.append(fn))
    analyze_mesh(mesh, AnalysisParams(n_seeds=60, workers=2), stop_after="sections")
    assert started == []
    analyze_mesh(mesh, AnalysisParams(n_seeds=60, workers=2, compose=False))
    assert started == []
