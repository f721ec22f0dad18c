"""numba kernels (imported only through :func:`freecad_pcs.engine.accel.numba_kernels`).

Each kernel computes what a numpy function computes, in the same order of floating-point
operations where a result depends on it, so the two give the same arrays:

* :func:`slice_batch` -- :func:`freecad_pcs.engine.sections.slice_batch` plane by plane:
  the plane's coarse and fine cells, its crossed faces in the same (coarse, fine, slot)
  order, their links through the last face entering (leaving) by each edge, the start
  nearest the plane's point and the chain walked from it;
* :func:`cut_chains` -- the cut of :func:`freecad_pcs.engine.sections.cut_and_fit_batch`
  (which nodes of each chain are kept, in which order; its angles and fits stay numpy);
* :func:`loops_from_faces` -- :meth:`freecad_pcs.engine.slices.MeshSlicer.loops_from_distances`
  over candidate faces (None where a crossed edge has two successors: the numpy fallback);
* :func:`fill_window` -- the even-odd window of :meth:`freecad_pcs.engine.slices.Raster.filled`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SLOT_A = np.array([-1, -1, -1, 0, -1, 2, 1, -1], dtype=np.int64)
_SLOT_B = np.array([-1, -1, -1, 1, -1, 0, 2, -1], dtype=np.int64)


@njit(cache=True)
def _grow_i(a, n):
    b = np.empty(max(2 * len(a), n), dtype=a.dtype)
    b[:len(a)] = a
    return b


@njit(cache=True)
def _grow_f(a, n):
    b = np.empty((max(2 * a.shape[0], n), a.shape[1]), dtype=a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _link_last(keys, want, out, tk, tv):
    """``out[r]``: the last ``r'`` with ``keys[r'] == want[r]``, or -1, through an open-addressing
    table (``tk``, ``tv``: scratch of a power-of-two size >= 2 * len(keys), ``tk`` all -1; left
    so again). A table the size of the plane's faces stays in the cache, where a scratch over
    all edges missed it at every write (1 ms a plane at 2M faces)."""
    mask = np.int64(len(tk) - 1)
    mult = np.uint64(11400714819323198485)
    n = len(keys)
    slots = np.empty(n, dtype=np.int64)
    for r in range(n):
        k = keys[r]
        h = np.int64((np.uint64(k) * mult) >> np.uint64(20)) & mask
        while tk[h] != -1 and tk[h] != k:
            h = (h + 1) & mask
        tk[h] = k
        tv[h] = r  # the last write wins
        slots[r] = h
    for r in range(len(want)):
        k = want[r]
        h = np.int64((np.uint64(k) * mult) >> np.uint64(20)) & mask
        res = -1
        while tk[h] != -1:
            if tk[h] == k:
                res = tv[h]
                break
            h = (h + 1) & mask
        out[r] = res
    for r in range(n):  # clear exactly the slots written (probe chains stay whole until now)
        tk[slots[r]] = -1


@njit(cache=True)
def _slice_batch(P, N, coarse_c, coarse_h, coarse_ptr, fine_c, fine_h, fine_ptr, xyz, gfv,
                 gcent, sfe, srank, VN, slot_a, slot_b):
    B = P.shape[0]
    ncc = coarse_c.shape[0]
    ptr = np.zeros(B + 1, dtype=np.int64)
    start = np.zeros(B, dtype=np.int64)
    closed = np.zeros(B, dtype=np.bool_)
    odd = np.zeros(B, dtype=np.bool_)
    pts = np.empty((1024, 3))
    nrm = np.empty((1024, 3))
    total = 0
    # one plane's crossed faces
    cap = 256
    c_slot = np.empty(cap, dtype=np.int64)
    c_d = np.empty((cap, 3))
    c_sx = np.empty(cap, dtype=np.int64)
    c_se = np.empty(cap, dtype=np.int64)
    c_ex = np.empty(cap, dtype=np.int64)
    c_en = np.empty(cap, dtype=np.int64)
    nxt = np.empty(cap, dtype=np.int64)
    prv = np.empty(cap, dtype=np.int64)
    walk_f = np.empty(cap, dtype=np.int64)
    walk_b = np.empty(cap, dtype=np.int64)
    emit_n = np.empty(cap + 2, dtype=np.int64)
    emit_s = np.empty(cap + 2, dtype=np.int64)
    # the last face entering (leaving) by each edge, through a table sized to the plane
    tk = np.full(1024, -1, dtype=np.int64)
    tv = np.empty(1024, dtype=np.int64)
    for b in range(B):
        p0, p1, p2 = P[b, 0], P[b, 1], P[b, 2]
        n0, n1, n2 = N[b, 0], N[b, 1], N[b, 2]
        pn = p0 * n0 + p1 * n1 + p2 * n2
        a0, a1, a2 = abs(n0), abs(n1), abs(n2)
        m = 0
        for c in range(ncc):
            dc = abs(n0 * coarse_c[c, 0] + n1 * coarse_c[c, 1] + n2 * coarse_c[c, 2] - pn)
            if dc > a0 * coarse_h[c, 0] + a1 * coarse_h[c, 1] + a2 * coarse_h[c, 2]:
                continue
            for fc in range(coarse_ptr[c], coarse_ptr[c + 1]):
                df = abs(fine_c[fc, 0] * n0 + fine_c[fc, 1] * n1 + fine_c[fc, 2] * n2 - pn)
                if df > fine_h[fc, 0] * a0 + fine_h[fc, 1] * a1 + fine_h[fc, 2] * a2:
                    continue
                for s in range(fine_ptr[fc], fine_ptr[fc + 1]):
                    # measured from P as slice_chain measures them: a vertex at P is at 0
                    d0 = ((xyz[s, 0] - p0) * n0 + (xyz[s, 1] - p1) * n1) + (xyz[s, 2] - p2) * n2
                    d1 = ((xyz[s, 3] - p0) * n0 + (xyz[s, 4] - p1) * n1) + (xyz[s, 5] - p2) * n2
                    d2 = ((xyz[s, 6] - p0) * n0 + (xyz[s, 7] - p1) * n1) + (xyz[s, 8] - p2) * n2
                    g0, g1, g2 = d0 >= 0.0, d1 >= 0.0, d2 >= 0.0
                    code = (1 if g0 != g1 else 0) + (2 if g1 != g2 else 0) \
                        + (4 if g2 != g0 else 0)
                    if code == 0:
                        continue
                    if m >= len(c_slot):
                        c_slot = _grow_i(c_slot, m + 1)
                        c_d = _grow_f(c_d, m + 1)
                        c_sx = _grow_i(c_sx, m + 1)
                        c_se = _grow_i(c_se, m + 1)
                        c_ex = _grow_i(c_ex, m + 1)
                        c_en = _grow_i(c_en, m + 1)
                    sa = slot_a[code]
                    sb = slot_b[code]
                    ga = g0 if sa == 0 else (g1 if sa == 1 else g2)
                    sa1 = (sa + 1) % 3
                    gn = g0 if sa1 == 0 else (g1 if sa1 == 1 else g2)
                    if ga and not gn:
                        sx, se = sa, sb
                    else:
                        sx, se = sb, sa
                    c_slot[m] = s
                    c_d[m, 0] = d0
                    c_d[m, 1] = d1
                    c_d[m, 2] = d2
                    c_sx[m] = sx
                    c_se[m] = se
                    c_ex[m] = sfe[s, sx]
                    c_en[m] = sfe[s, se]
                    m += 1
        if m == 0:
            ptr[b + 1] = total
            continue
        if len(nxt) < m:
            nxt = np.empty(len(c_slot), dtype=np.int64)
            prv = np.empty(len(c_slot), dtype=np.int64)
            walk_f = np.empty(len(c_slot), dtype=np.int64)
            walk_b = np.empty(len(c_slot), dtype=np.int64)
            emit_n = np.empty(len(c_slot) + 2, dtype=np.int64)
            emit_s = np.empty(len(c_slot) + 2, dtype=np.int64)
        # successor: the last face entering by this face's exit edge; predecessor: the last
        # face leaving by its entry edge (the numpy path's scratch keeps the last write)
        if len(tk) < 2 * m:
            size = len(tk)
            while size < 2 * m:
                size *= 2
            tk = np.full(size, -1, dtype=np.int64)
            tv = np.empty(size, dtype=np.int64)
        _link_last(c_en[:m], c_ex[:m], nxt, tk, tv)
        _link_last(c_ex[:m], c_en[:m], prv, tk, tv)
        bad = False
        for r in range(m):
            if nxt[r] >= 0 and prv[nxt[r]] != r:
                bad = True
            if prv[r] >= 0 and nxt[prv[r]] != r:
                bad = True
        if bad:
            odd[b] = True
            ptr[b + 1] = total
            continue
        # start: the crossed face whose centroid is nearest P, then the lowest face rank,
        # then the first in order
        best = -1
        bd = 0.0
        br = 0
        for r in range(m):
            s = c_slot[r]
            dx = gcent[s, 0] - p0
            dy = gcent[s, 1] - p1
            dz = gcent[s, 2] - p2
            dist = (dx * dx + dy * dy) + dz * dz
            rk = srank[s]
            if best < 0 or dist < bd or (dist == bd and rk < br):
                best, bd, br = r, dist, rk
        s0 = best
        nf = 0
        cur = nxt[s0]
        while not (cur < 0 or cur == s0 or nf >= m):
            walk_f[nf] = cur
            cur = nxt[cur]
            nf += 1
        back = cur == s0
        closed[b] = back
        nb = 0
        k = 0
        if not back:
            cur = prv[s0]
            while not (cur < 0 or cur == s0 or nb >= m):
                walk_b[nb] = cur
                cur = prv[cur]
                nb += 1
            first = walk_b[nb - 1] if nb > 0 else s0
            emit_n[k] = first
            emit_s[k] = c_se[first]
            k += 1
            for q in range(nb - 1, -1, -1):
                emit_n[k] = walk_b[q]
                emit_s[k] = c_sx[walk_b[q]]
                k += 1
            start[b] = nb + 1
        emit_n[k] = s0
        emit_s[k] = c_sx[s0]
        k += 1
        for q in range(nf):
            emit_n[k] = walk_f[q]
            emit_s[k] = c_sx[walk_f[q]]
            k += 1
        if total + k > pts.shape[0]:
            pts = _grow_f(pts, total + k)
            nrm = _grow_f(nrm, total + k)
        for q in range(k):
            r = emit_n[q]
            sl = emit_s[q]
            sl2 = (sl + 1) % 3
            s = c_slot[r]
            va = gfv[s, sl]
            vb = gfv[s, sl2]
            da = c_d[r, sl]
            db = c_d[r, sl2]
            t = da / (da - db)
            o = total + q
            for j in range(3):
                # the vertices' coordinates from the slot's own copy (xyz holds v[f], the same
                # numbers, read where the face is rather than across the vertex array)
                pa = xyz[s, 3 * sl + j]
                pts[o, j] = pa + t * (xyz[s, 3 * sl2 + j] - pa)
                na = VN[va, j]
                nrm[o, j] = na + t * (VN[vb, j] - na)
            ln = math.sqrt((nrm[o, 0] * nrm[o, 0] + nrm[o, 1] * nrm[o, 1])
                           + nrm[o, 2] * nrm[o, 2])
            ln = max(ln, 1e-300)
            for j in range(3):
                nrm[o, j] = nrm[o, j] / ln
        total += k
        ptr[b + 1] = total
    return pts[:total].copy(), nrm[:total].copy(), ptr, start, closed, odd


def prepare_index(index):
    """The index's batch grid, and its faces' edge ids and ranks in slot order (made once, so
    that the slicer reads them where it reads the faces)."""
    g = index.batch_grid()
    slot = getattr(g, "_kernel_slot", None)
    if slot is None:
        slot = (np.ascontiguousarray(index.face_edges[g.face], dtype=np.int64),
                np.ascontiguousarray(index.face_rank[g.face], dtype=np.int64))
        g._kernel_slot = slot
    return g, slot


def slice_batch(index, P, N):
    """:func:`freecad_pcs.engine.sections.slice_batch` compiled (the same six arrays)."""
    g, slot = prepare_index(index)
    c = np.ascontiguousarray
    return _slice_batch(c(P, dtype=np.float64), c(N, dtype=np.float64),
                        c(g.coarse_c), c(g.coarse_h), c(g.coarse_ptr), c(g.fine_c), c(g.fine_h),
                        c(g.fine_ptr), c(g.xyz), c(g.fv), c(g.centroid),
                        slot[0], slot[1], c(index.normals), _SLOT_A, _SLOT_B)


@njit(cache=True)
def _loops_faces(d, level, f, fe, faces, ea, eb, V, min_points):
    """:meth:`freecad_pcs.engine.slices.MeshSlicer.loops_from_distances` with ``faces``:
    status 1 and the loops' points (node order, per-loop pointers, closed flags), 0 when the
    plane crosses nothing, -1 when a crossed edge has two successors (the caller's fallback)."""
    nf = len(faces)
    e_down = np.empty(nf, dtype=np.int64)
    e_up = np.empty(nf, dtype=np.int64)
    h = 0
    for r in range(nf):
        face = faces[r]
        g0 = (d[f[face, 0]] - level) >= 0
        g1 = (d[f[face, 1]] - level) >= 0
        g2 = (d[f[face, 2]] - level) >= 0
        kd = -1
        ku = -1
        # edge k runs from vertex k to k + 1: down where k is on the plus side and k + 1 not
        if g0 and not g1:
            kd = 0
        elif g1 and not g2:
            kd = 1
        elif g2 and not g0:
            kd = 2
        if kd < 0:
            continue
        if (not g0) and g1:
            ku = 0
        elif (not g1) and g2:
            ku = 1
        elif (not g2) and g0:
            ku = 2
        e_down[h] = fe[face, kd]
        e_up[h] = fe[face, ku]
        h += 1
    empty_p = np.empty((0, 3))
    empty_i = np.empty(0, dtype=np.int64)
    empty_b = np.empty(0, dtype=np.bool_)
    if h == 0:
        return 0, empty_p, empty_i, empty_i, empty_b
    e_down = e_down[:h]
    e_up = e_up[:h]
    ids = np.unique(np.concatenate((e_down, e_up)))
    src = np.searchsorted(ids, e_down)
    dst = np.searchsorted(ids, e_up)
    m = len(ids)
    nxt = np.full(m, -1, dtype=np.int64)
    indeg = np.zeros(m, dtype=np.int64)
    outdeg = np.zeros(m, dtype=np.int64)
    for r in range(h):
        nxt[src[r]] = dst[r]
        indeg[dst[r]] += 1
        outdeg[src[r]] += 1
    for k in range(m):
        if indeg[k] > 1 or outdeg[k] > 1:
            return -1, empty_p, empty_i, empty_i, empty_b
    pts = np.empty((m, 3))
    for k in range(m):
        a = ea[ids[k]]
        b = eb[ids[k]]
        da = d[a] - level
        db = d[b] - level
        t = da / (da - db)
        for j in range(3):
            pts[k, j] = V[a, j] + t * (V[b, j] - V[a, j])
    seen = np.zeros(m, dtype=np.bool_)
    order = np.empty(m, dtype=np.int64)
    pptr = np.zeros(m + 1, dtype=np.int64)
    pclosed = np.zeros(m, dtype=np.bool_)
    n_paths = 0
    used = 0
    # chains first: start where nothing leads in, then every node in order
    n_starts = 0
    for k in range(m):
        if indeg[k] == 0 and outdeg[k] == 1:
            n_starts += 1
    starts = np.empty(n_starts + m, dtype=np.int64)
    q = 0
    for k in range(m):
        if indeg[k] == 0 and outdeg[k] == 1:
            starts[q] = k
            q += 1
    for k in range(m):
        starts[q] = k
        q += 1
    for s0 in starts:
        if seen[s0]:
            continue
        begin = used
        cur = s0
        while cur >= 0 and not seen[cur]:
            seen[cur] = True
            order[used] = cur
            used += 1
            cur = nxt[cur]
        if used - begin < min_points:
            used = begin
            continue
        pclosed[n_paths] = cur == s0
        n_paths += 1
        pptr[n_paths] = used
    return 1, pts, order[:used].copy(), pptr[:n_paths + 1].copy(), pclosed[:n_paths].copy()


def slicer_arrays(slicer):
    """The slicer's arrays as :func:`loops_from_faces` takes them: contiguous copies, made
    once per slicer (one compiled specialization). Made before forking workers, the workers
    share them instead of each making its own (170 MB at 2M faces)."""
    arr = getattr(slicer, "_kernel_arrays", None)
    if arr is None:
        arr = (np.ascontiguousarray(slicer.f, dtype=np.int64),
               np.ascontiguousarray(slicer.face_edges, dtype=np.int64),
               np.ascontiguousarray(slicer.edges[:, 0], dtype=np.int64),
               np.ascontiguousarray(slicer.edges[:, 1], dtype=np.int64),
               np.ascontiguousarray(slicer.v, dtype=np.float64))
        slicer._kernel_arrays = arr
    return arr


def loops_from_faces(slicer, d, level, faces, min_points):
    """``(loops, chains)`` as ``loops_from_distances(d, min_points, faces, level)`` gives
    them, or None where that code must run (a crossed edge with two successors)."""
    f, fe, ea, eb, v = slicer_arrays(slicer)
    status, pts, order, pptr, pclosed = _loops_faces(
        np.ascontiguousarray(d, dtype=np.float64), float(level), f, fe,
        np.ascontiguousarray(faces, dtype=np.int64), ea, eb, v, int(min_points))
    if status < 0:
        return None
    loops, chains = [], []
    for k in range(len(pclosed)):
        (loops if pclosed[k] else chains).append(pts[order[pptr[k]:pptr[k + 1]]])
    return loops, chains


@njit(cache=True)
def _fill_window(allp, lptr, lo0, lo1, st0, st1, i_lo, i_hi, j_lo, j_hi):
    wu = i_hi - i_lo
    wv = j_hi - j_lo
    acc = np.zeros((wu + 1, wv), dtype=np.int64)
    for L in range(len(lptr) - 1):
        a = lptr[L]
        b = lptr[L + 1]
        for e in range(a, b):
            nx = e + 1 if e + 1 < b else a
            y0 = allp[e, 1]
            y1 = allp[nx, 1]
            lo_y = min(y0, y1)
            hi_y = max(y0, y1)
            # rows whose v lies in [lo_y, hi_y): half-open so shared vertices count once
            j0 = int(math.ceil((lo_y - lo1) / st1 - 0.5)) - j_lo
            j1 = int(math.ceil((hi_y - lo1) / st1 - 0.5)) - 1 - j_lo
            j0 = max(j0, 0)
            j1 = min(j1, wv - 1)
            for r in range(j0, j1 + 1):
                v = lo1 + (float(j_lo + r) + 0.5) * st1
                s = (v - y0) / (y1 - y0)
                x = allp[e, 0] + s * (allp[nx, 0] - allp[e, 0])
                i = int(math.ceil((x - lo0) / st0 - 0.5)) - i_lo
                i = min(max(i, 0), wu)
                acc[i, r] += 1
    mask = np.zeros((wu, wv), dtype=np.bool_)
    for r in range(wv):
        c = 0
        for i in range(wu):
            c += acc[i, r]
            mask[i, r] = (c & 1) == 1
    return mask


def fill_window(loops, lo, step, i_lo, i_hi, j_lo, j_hi):
    """The even-odd window of :meth:`freecad_pcs.engine.slices.Raster.filled`, compiled."""
    allp = np.ascontiguousarray(np.vstack(loops), dtype=np.float64)
    lptr = np.zeros(len(loops) + 1, dtype=np.int64)
    lptr[1:] = np.cumsum([len(p) for p in loops])
    return _fill_window(allp, lptr, float(lo[0]), float(lo[1]), float(step[0]),
                        float(step[1]), int(i_lo), int(i_hi), int(j_lo), int(j_hi))


@njit(cache=True)
def _dot3(R, i, j):
    return (R[i, 0] * R[j, 0] + R[i, 1] * R[j, 1]) + R[i, 2] * R[j, 2]


@njit(cache=True)
def _cut_chains(dev, nrm, cp, k, s, cl, dev_tol, cj, cos_turn, crease_step, step_scale):
    """The cut part of :func:`freecad_pcs.engine.sections.cut_and_fit_batch`, chain by chain:
    the kept nodes (indices into ``nrm``) in their order, per-chain pointers, whether the
    whole loop is kept closed, whether it could be fitted whole, and whether an open chain
    was cut. ``dev`` is the numpy code's angle to the plane, chain after chain."""
    C = len(k)
    big = np.int64(1) << 40
    T = 0
    for c in range(C):
        T += k[c]
    sel = np.empty(T, dtype=np.int64)
    gptr = np.zeros(C + 1, dtype=np.int64)
    whole = np.zeros(C, dtype=np.bool_)
    whole_ok = np.zeros(C, dtype=np.bool_)
    ocut = np.zeros(C, dtype=np.bool_)
    kmax = 0
    for c in range(C):
        kmax = max(kmax, k[c])
    bad = np.empty(kmax, dtype=np.bool_)
    jump = np.empty(kmax, dtype=np.bool_)
    crease = np.empty(kmax, dtype=np.bool_)
    ad = np.empty(kmax, dtype=np.float64)
    slotq = np.empty(kmax, dtype=np.int64)
    used = 0
    f0 = 0
    for c in range(C):
        kc = k[c]
        n0 = cp[c]
        sc = s[c]
        closed = cl[c]
        # reference angle: the median of the (up to) five points around the start
        vals = np.empty(5)
        nval = 0
        for o5 in range(5):
            o = sc - 2 + o5
            if closed:
                vals[o5] = dev[f0 + o % kc]
                nval += 1
            elif o >= 0 and o < kc:
                vals[o5] = dev[f0 + o]
                nval += 1
            else:
                vals[o5] = np.inf
        vals.sort()
        ref = vals[nval // 2]
        any_bad = False
        any_jump = False
        for q in range(kc):
            bad[q] = abs(dev[f0 + q] - ref) > dev_tol
            any_bad |= bad[q]
            jump[q] = q < kc - 1 and _dot3(nrm, n0 + q, n0 + q + 1) < cj
            any_jump |= jump[q]
        cosw = _dot3(nrm, n0 + kc - 1, n0)
        # the jitter: the median step of the angle to the plane
        for q in range(kc - 1):
            ad[q] = abs(dev[f0 + q + 1] - dev[f0 + q])
        jit = 0.0
        if kc - 1 > 0:
            srt = np.sort(ad[:kc - 1])
            jit = srt[(kc - 1) // 2]
        jitter = 1.4826 * jit / math.sqrt(2.0)
        step_tol = max(crease_step, step_scale * jitter)
        for q in range(kc):
            if closed:
                im2, im1 = (q - 2) % kc, (q - 1) % kc
                i1, i2, i3 = (q + 1) % kc, (q + 2) % kc, (q + 3) % kc
            else:
                im2, im1 = min(max(q - 2, 0), kc - 1), min(max(q - 1, 0), kc - 1)
                i1, i2 = min(max(q + 1, 0), kc - 1), min(max(q + 2, 0), kc - 1)
                i3 = min(max(q + 3, 0), kc - 1)
            left = (dev[f0 + im2] + dev[f0 + im1] + dev[f0 + q]) / 3.0
            right = (dev[f0 + i1] + dev[f0 + i2] + dev[f0 + i3]) / 3.0
            turn = _dot3(nrm, n0 + im2, n0 + i3)
            crease[q] = kc >= 8 and abs(right - left) > step_tol and turn < cos_turn
        whole_ok[c] = closed and not any_bad and not any_jump and cosw >= cj
        if not closed:
            # stop at the first blocked step on either side of the start
            end = kc - 1
            for q in range(sc, kc - 1):
                if jump[q] or crease[q] or bad[q + 1]:
                    end = q
                    break
            beg = 0
            for q in range(min(sc, kc - 1) - 1, -1, -1):
                if jump[q] or crease[q] or bad[q]:
                    beg = q + 1
                    break
            ocut[c] = beg > 0 or end < kc - 1
            for q in range(beg, end + 1):
                sel[used] = n0 + q
                used += 1
        else:
            # the run of unblocked steps through the start
            fst = big
            lst = -big
            for q in range(kc):
                if q < kc - 1:
                    jc = jump[q]
                else:
                    jc = cosw < cj
                if jc or crease[q] or bad[(q + 1) % kc]:
                    rel = (q - sc) % kc
                    fst = min(fst, rel)
                    lst = max(lst, rel)
            wh = fst >= big and not any_bad
            whole[c] = wh
            if wh:
                for q in range(kc):
                    sel[used] = n0 + q
                    used += 1
            else:
                nback = 0 if fst >= big else kc - 1 - lst
                for q in range(kc):
                    slotq[q] = -1
                for q in range(kc):
                    rel = (q - sc) % kc
                    if rel <= fst or rel > lst:
                        slotq[(rel + nback) % kc] = q
                for key in range(kc):
                    if slotq[key] >= 0:
                        sel[used] = n0 + slotq[key]
                        used += 1
        gptr[c + 1] = used
        f0 += kc
    return sel[:used].copy(), gptr, whole, whole_ok, ocut


def cut_chains(dev, nrm, cp, k, s, cl, dev_tol, cj, cos_turn, crease_step, step_scale):
    """:func:`_cut_chains` with its arguments made contiguous and typed."""
    return _cut_chains(np.ascontiguousarray(dev, dtype=np.float64),
                       np.ascontiguousarray(nrm, dtype=np.float64),
                       np.asarray(cp, dtype=np.int64), np.asarray(k, dtype=np.int64),
                       np.asarray(s, dtype=np.int64), np.asarray(cl, dtype=np.bool_),
                       float(dev_tol), float(cj), float(cos_turn), float(crease_step),
                       float(step_scale))
