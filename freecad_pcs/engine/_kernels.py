"""numba kernels (imported only through :func:`freecad_pcs.engine.accel.numba_kernels`).

Each kernel computes what a numpy function computes, in the same order of floating-point
operations where a result depends on it, so the two give the same arrays:

* :func:`slice_batch` -- :func:`freecad_pcs.engine.sections.slice_batch` plane by plane:
  the plane's coarse and fine cells, its crossed faces in the same (coarse, fine, slot)
  order, their links through the last face entering (leaving) by each edge, the start
  nearest the plane's point and the chain walked from it.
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
def _slice_batch(P, N, coarse_c, coarse_h, coarse_ptr, fine_c, fine_h, fine_ptr, xyz, gface,
                 gfv, gcent, face_edges, face_rank, V, VN, n_edges, slot_a, slot_b):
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
    last_en = np.full(n_edges, -1, dtype=np.int64)
    last_ex = np.full(n_edges, -1, dtype=np.int64)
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
                    face = gface[s]
                    c_slot[m] = s
                    c_d[m, 0] = d0
                    c_d[m, 1] = d1
                    c_d[m, 2] = d2
                    c_sx[m] = sx
                    c_se[m] = se
                    c_ex[m] = face_edges[face, sx]
                    c_en[m] = face_edges[face, se]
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
        for r in range(m):
            last_en[c_en[r]] = r
        for r in range(m):
            nxt[r] = last_en[c_ex[r]]
        for r in range(m):
            last_ex[c_ex[r]] = r
        for r in range(m):
            prv[r] = last_ex[c_en[r]]
        for r in range(m):
            last_en[c_en[r]] = -1
            last_ex[c_ex[r]] = -1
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
            rk = face_rank[gface[s]]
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
                pa = V[va, j]
                pts[o, j] = pa + t * (V[vb, j] - pa)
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


def slice_batch(index, P, N):
    """:func:`freecad_pcs.engine.sections.slice_batch` compiled (the same six arrays)."""
    g = index.batch_grid()
    return _slice_batch(np.ascontiguousarray(P, dtype=np.float64),
                        np.ascontiguousarray(N, dtype=np.float64),
                        g.coarse_c, g.coarse_h, g.coarse_ptr, g.fine_c, g.fine_h, g.fine_ptr,
                        g.xyz, g.face, g.fv, g.centroid, index.face_edges, index.face_rank,
                        index.vertices, index.normals, len(index._edge_slot), _SLOT_A, _SLOT_B)
