"""Set post-processing after the clustering (engine/merging.py)."""

import numpy as np

from freecad_pcs.engine import merging


def _chain_graph(n, k=4, change=0.05, t=0.2):
    """A straight chain of n sections, each linked to its k nearest along the chain."""
    nb = np.zeros((n, k), dtype=np.int64)
    vec = np.zeros((n, k, 5))
    for i in range(n):
        cand = sorted((j for j in range(n) if j != i), key=lambda j: (abs(j - i), j))[:k]
        nb[i] = cand
        for q, j in enumerate(cand):
            vec[i, q] = [t * abs(j - i), change, 0, 0, 0]
    return nb, vec


def test_pieces_of_one_chain_merge_but_a_change_of_sweep_does_not():
    nb, vec = _chain_graph(40)
    lab = np.repeat([0, 1, 2, 3], 10)
    assert merging.merge_adjacent_sets(lab, nb, vec).max() == 0
    # sections 20.. change size at once (a step): links across 19|20 carry S = 0.6
    for i in range(40):
        for q, j in enumerate(nb[i]):
            if (i < 20) != (j < 20):
                vec[i, q, 2] = 0.6
    out = merging.merge_adjacent_sets(lab, nb, vec)
    assert out.max() == 1 and len(set(out[:20])) == 1 and out[0] != out[-1]


def test_split_disconnected_and_renumber():
    nb, vec = _chain_graph(20)
    for i in range(20):
        for q, j in enumerate(nb[i]):
            if (i < 10) != (j < 10):
                vec[i, q, 3] = 5.0  # shape jumps between the halves
    out = merging.split_disconnected(np.zeros(20, dtype=np.int64), nb, vec)
    assert out[:10].tolist() == [0] * 10 and out[10:].tolist() == [1] * 10
    np.testing.assert_array_equal(merging.renumber([7, 7, -1, 3]), [0, 0, -1, 1])


def test_split_by_material_and_dissolve():
    lab = np.zeros(10, dtype=np.int64)
    mat = np.array([1] * 6 + [-1] * 4, float)
    out = merging.split_by_material(lab, mat)
    assert out[:6].tolist() == [0] * 6 and out[6:].tolist() == [1] * 4
    small = merging.dissolve_small_sets(np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 2]), 3)
    assert small.tolist() == [0, 0, 0, -1, -1, 1, 1, 1, 1, 1]


def test_incoherent_set_is_rejected():
    nb, _ = _chain_graph(12)
    rng = np.random.RandomState(0)
    good = np.tile([0.0, 0.0, 1.0], (12, 1))
    bad = rng.normal(size=(12, 3))
    bad /= np.linalg.norm(bad, axis=1)[:, None]
    lab = np.zeros(12, dtype=np.int64)
    assert merging.reject_incoherent_sets(lab, nb, good)[0].max() == 0
    out, rej = merging.reject_incoherent_sets(lab, nb, bad)
    assert out.max() == -1 and rej and rej[0]["median_turn_deg"] > 20
    # judged by the spatially next section, random normals are still rejected
    nb6, vec6 = _chain_graph(12, k=6)
    out, rej = merging.reject_incoherent_sets(lab, nb6, bad, translations=vec6[:, :, 0])
    assert out.max() == -1 and rej


def test_sparsely_seeded_bend_is_coherent():
    # a sweep bending 12 degrees from one section to the next (a mug's handle seeded sparsely):
    # links three sections on turn by 36 degrees, but the next section continues it
    nb, vec = _chain_graph(12, k=6)
    a = np.radians(12.0) * np.arange(12)
    nrm = np.column_stack([np.cos(a), np.sin(a), np.zeros(12)])
    lab = np.zeros(12, dtype=np.int64)
    assert merging.reject_incoherent_sets(lab, nb, nrm)[0].max() == -1  # all links: rejected
    out, rej = merging.reject_incoherent_sets(lab, nb, nrm, translations=vec[:, :, 0])
    assert out.max() == 0 and not rej


def _circle(i, c, normal, r=5.0, n=60):
    from freecad_pcs.engine.similarity import plane_basis
    from freecad_pcs.engine.types import Section

    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    u, v = plane_basis(normal)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.asarray(c, float) + r * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
    return Section(id=i, seed_vertex=i, origin=pts[0], normal=normal, points=pts,
                   normals=(pts - c) / r, closed=True, gauss_fit_error=0.0)


def test_coaxial_stubs_merge_despite_one_tilted_section():
    from freecad_pcs.engine.similarity import describe_sections

    tilt = [1.0, 0.0, np.tan(np.radians(25.0))]
    secs, lab = [], []
    # set 0: four circles on the x axis left of an obstacle, one of them tilted by 25 degrees
    for k, x in enumerate([-40.0, -35.0, -30.0, -25.0]):
        secs.append(_circle(len(secs), [x, 0, 0], tilt if k == 1 else [1, 0, 0]))
        lab.append(0)
    # set 1: the same cylinder right of it
    for x in [25.0, 30.0, 35.0, 40.0]:
        secs.append(_circle(len(secs), [x, 0, 0], [1, 0, 0]))
        lab.append(1)
    # set 2: a parallel cylinder beside it (off the axis): another extrusion
    for x in [-40.0, -30.0, -20.0, -10.0]:
        secs.append(_circle(len(secs), [x, 30.0, 0], [1, 0, 0]))
        lab.append(2)
    # set 3: circles turning about z (a bend, not straight) on the axis's far end
    for k in range(4):
        a = np.radians(20.0 * k)
        secs.append(_circle(len(secs), [60 + 10 * np.sin(a), 10 - 10 * np.cos(a), 0],
                            [np.cos(a), np.sin(a), 0]))
        lab.append(3)
    out = merging.merge_coaxial_sets(np.array(lab), describe_sections(secs), min_size=3)
    assert out[0] == out[4]  # the two stubs are one extrusion
    assert len({out[0], out[8], out[12]}) == 3  # the side cylinder and the bend stay apart


def test_coaxial_share_is_weighed_by_the_copies_each_section_stands_for():
    from freecad_pcs.engine.similarity import describe_sections

    tilt = [1.0, 0.0, np.tan(np.radians(25.0))]
    secs, lab = [], []
    for k, x in enumerate([-40.0, -35.0, -30.0, -25.0]):  # half of the stub's rows tilted
        secs.append(_circle(len(secs), [x, 0, 0], tilt if k % 2 else [1, 0, 0]))
        lab.append(0)
    for x in [25.0, 30.0, 35.0, 40.0]:
        secs.append(_circle(len(secs), [x, 0, 0], [1, 0, 0]))
        lab.append(1)
    desc = describe_sections(secs)
    plain = merging.merge_coaxial_sets(np.array(lab), desc, min_size=2)
    assert plain[0] != plain[4]  # half tilted: not straight
    # the straight rows stand for 6 sections each, the tilted ones for one: straight
    w = np.array([6, 1, 6, 1, 1, 1, 1, 1])
    weighed = merging.merge_coaxial_sets(np.array(lab), desc, min_size=2, weights=w)
    assert weighed[0] == weighed[4]
