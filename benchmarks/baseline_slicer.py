"""The baseline the sections stage is measured against: whole-mesh slicing with trimesh.

Every Gauss-map iteration slices the *whole* mesh with
``trimesh.intersections.mesh_plane`` (unordered segments), then assembles the chain through
the seed in Python and interpolates the vertex normals. Same answers as the fast path (the
benchmark checks the sections agree), different cost: O(mesh) per slice instead of O(section).
"""

from __future__ import annotations

import numpy as np
import trimesh


class WholeMeshSlicer:
    def __init__(self, model):
        self.model = model
        self.mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
        self.normals = model.smooth_normals
        self.vertices = model.vertices
        self.faces = model.faces

    def slice(self, p, n):
        segs, fidx = trimesh.intersections.mesh_plane(self.mesh, n, p, return_faces=True)
        if len(segs) == 0:
            return None
        scale = 1e-9 * self.model.bbox_diagonal
        keys = np.round(segs.reshape(-1, 3) / scale).astype(np.int64)
        _, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = inv.reshape(-1, 2)
        pts_u = np.zeros((inv.max() + 1, 3))
        pts_u[inv.ravel()] = segs.reshape(-1, 3)
        # adjacency of points through segments
        adj = [[] for _ in range(len(pts_u))]
        for a, b in inv.tolist():
            if a != b:
                adj[a].append(b)
                adj[b].append(a)
        start = int(np.argmin(((pts_u - p) ** 2).sum(axis=1)))

        def walk(first):
            out, prev, cur = [], start, first
            while cur != start and len(out) <= len(pts_u):
                out.append(cur)
                nxt = [x for x in adj[cur] if x != prev]
                if not nxt:
                    return out, False
                prev, cur = cur, nxt[0]
            return out, cur == start

        if not adj[start]:
            return None
        side1, closed = walk(adj[start][0])
        if closed:
            chain, pos = [start] + side1, 0
        else:
            side2 = walk(adj[start][1])[0] if len(adj[start]) > 1 else []
            chain, pos = side2[::-1] + [start] + side1, len(side2)
        pts = pts_u[chain]
        if closed and len(pts) > 1 and np.linalg.norm(pts[-1] - pts[0]) < scale:
            pts = pts[:-1]
        # normals: barycentric interpolation in the nearest crossing face
        cent = self.mesh.triangles_center[fidx]
        near = np.argmin(((pts[:, None, :] - cent[None, :, :]) ** 2).sum(axis=2), axis=1)
        tri = self.vertices[self.faces[fidx[near]]]
        bary = trimesh.triangles.points_to_barycentric(tri, pts)
        nr = np.einsum("ij,ijk->ik", bary, self.normals[self.faces[fidx[near]]])
        nr /= np.maximum(np.linalg.norm(nr, axis=1), 1e-300)[:, None]
        return pts, nr, np.zeros(len(pts), dtype=np.int64), pos, closed
