"""The machine's primitive meshes in numpy: trimesh's shapes without importing trimesh (~0.5 s).

:func:`annulus` and :func:`box` are ``trimesh.creation``'s (the same vertices and triangles in the
same order), :func:`stl` its binary STL export (the same bytes: the MuJoCo model compiled from them
is the same; tests/test_meshes.py holds all of them to trimesh's). :func:`icosphere` and :func:`cylinder`
(the recording's spheres and joints) are its surfaces (the same vertices and triangles, numbered
otherwise). Each returns ``(V (n, 3) float64, F (m, 3) int64)``; :func:`box` also its faces' normals.
"""

from __future__ import annotations

import numpy as np

__all__ = ["annulus", "box", "cylinder", "icosphere", "stl"]

# trimesh's unit box (creation._data["box"]): corners, triangles, and the normals it stores
_BOX_VERTICES = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0], [0, 1, 1], [1, 0, 0], [1, 0, 1], [1, 1, 0], [1, 1, 1]],
                         dtype=np.float64)
_BOX_FACES = np.array([[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4], [5, 7, 1], [3, 7, 2],
                       [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]], dtype=np.int64)
_BOX_NORMALS = np.array([[-1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0],
                         [0, 0, -1], [0, 1, 0], [1, 0, 0], [1, 0, 0]], dtype=np.float64)


def box(extents):
    """A box centred at the origin with edges ``extents`` (3,): (V, F, face normals)."""
    v = (_BOX_VERTICES - 0.5) * np.asarray(extents, dtype=np.float64)
    return v, _BOX_FACES.copy(), _BOX_NORMALS.copy()


def annulus(r_min: float, r_max: float, height: float, sections: int):
    """A tube along z centred at the origin (``trimesh.creation.annulus``, r_min > 0): the closed
    rectangle (r, z) = (r_min, -h/2), (r_max, -h/2), (r_max, h/2), (r_min, h/2) revolved in
    ``sections`` steps (trimesh's ``revolve``: its vertices, its triangles in its order; the
    rectangle's repeated first point merged as trimesh merges it)."""
    r_min, r_max = abs(float(r_min)), abs(float(r_max))
    half = abs(float(height)) / 2.0
    line = np.array([[r_min, -half], [r_max, -half], [r_max, half], [r_min, half], [r_min, -half]], dtype=np.float64)
    theta = np.linspace(0, np.pi * 2.0, int(sections) + 1)
    points = np.column_stack((np.cos(theta), np.sin(theta)))
    per = len(line)
    vertices = np.column_stack((np.tile(points, (1, per)).reshape((-1, 2)) * np.tile(line[:, 0], len(points)).reshape((-1, 1)),
                                np.tile(line[:, 1], len(points))))[:-per]
    slices = len(theta) - 1
    single = np.tile(np.array([0, per, 1, 1, per, per + 1]), per - 1).reshape((-1, 3))
    single += np.tile(np.arange(per - 1), (2, 1)).T.reshape((-1, 1))  # no side of the rectangle is zero: no triangle dropped
    offset = np.tile(np.arange(slices) * per, (len(single), 1)).T.reshape((-1, 1))
    faces = (np.tile(single.ravel(), slices).reshape((-1, 3)) + offset) % len(vertices)
    # the rectangle's last point is its first: each slice's copy taken as the first's (the triangles unchanged)
    keep = np.arange(len(vertices)) % per != per - 1
    index = np.cumsum(keep) - 1
    index[~keep] = index[np.flatnonzero(~keep) - (per - 1)]
    return vertices[keep], index[faces].astype(np.int64)


def icosphere(subdivisions: int, radius: float):
    """A sphere's surface: trimesh's icosahedron (its vertices on the unit sphere) with each
    triangle split into four at its edges' midpoints ``subdivisions`` times, every vertex moved
    onto the sphere after each split (``trimesh.creation.icosphere``'s vertices and triangles, outward)."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    a, b = 1.0 / (1.0 + t * t) ** 0.5, t / (1.0 + t * t) ** 0.5
    v = np.array([[-a, b, 0], [a, b, 0], [-a, -b, 0], [a, -b, 0], [0, -a, b], [0, a, b], [0, -a, -b],
                  [0, a, -b], [b, 0, -a], [b, 0, a], [-b, 0, -a], [-b, 0, a]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    for _ in range(int(subdivisions)):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = 0.5 * (v[unique[:, 0]] + v[unique[:, 1]])
        ab, bc, ca = len(v) + inverse.reshape(3, -1)  # the midpoints of each face's edges ab, bc, ca
        f = np.concatenate([np.stack([f[:, 0], ab, ca], -1), np.stack([ab, f[:, 1], bc], -1),
                            np.stack([ca, bc, f[:, 2]], -1), np.stack([ab, bc, ca], -1)])
        v = np.concatenate([v, mid])
        v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return v * float(radius), f


def cylinder(radius: float, height: float, sections: int):
    """A closed cylinder along z centred at the origin (``trimesh.creation.cylinder``'s surface): the
    caps' centres, ``sections`` points on each rim (at 2 pi k / sections from +x), the caps as fans
    and the side as quads split in two (each by its diagonal from the bottom rim's next point to the
    top rim's point), outward."""
    n = int(sections)
    ang = np.linspace(0.0, 2.0 * np.pi, n + 1)[:-1]
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang)], -1)
    h = 0.5 * abs(float(height))
    v = np.concatenate([[[0.0, 0.0, -h], [0.0, 0.0, h]], np.c_[ring, np.full(n, -h)], np.c_[ring, np.full(n, h)]])
    k = np.arange(n)
    lo, hi, lo1, hi1 = 2 + k, 2 + n + k, 2 + (k + 1) % n, 2 + n + (k + 1) % n
    f = np.concatenate([np.stack([np.zeros(n, np.int64), lo1, lo], -1), np.stack([lo, lo1, hi], -1),
                        np.stack([hi, lo1, hi1], -1), np.stack([np.ones(n, np.int64), hi, hi1], -1)])
    return v, f.astype(np.int64)


def stl(vertices, faces, normals=None) -> bytes:
    """The binary STL of a mesh as trimesh exports it: an 80-byte zero header, the triangle count,
    then per triangle its unit normal (trimesh's: the cross product of its edges b - a and c - b,
    scaled by the inverse of its norm; or ``normals`` if given, as trimesh keeps a box's) and its
    corners, float32, and a zero attribute."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    if normals is None:
        edges = tri[:, 1:, :] - tri[:, :2, :]
        cross = np.cross(edges[:, 0], edges[:, 1])
        norm = np.sqrt(np.dot(cross * cross, [1.0] * 3))
        valid = norm > 1e-13  # trimesh's zero (util.TOL_ZERO); a degenerate triangle's normal 0
        norm[valid] **= -1
        normals = np.where(valid[:, None], cross * norm.reshape((-1, 1)), 0.0)
    header = np.zeros(1, dtype=[("header", "V80"), ("face_count", "<u4")])
    header["face_count"] = len(tri)
    packed = np.zeros(len(tri), dtype=[("normals", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attributes", "<u2")])
    packed["normals"] = normals
    packed["vertices"] = tri
    return header.tobytes() + packed.tobytes()
