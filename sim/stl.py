"""The machine's mesh assets as binary STL without trimesh (``import trimesh`` costs ~0.6 s of CPU).

:func:`mesh_assets` gives the bytes of ``{name + ".stl": mesh.export(file_type="stl")}`` over
:func:`sim.mjcf.meshes` (the reference, which builds ``trimesh.Trimesh`` objects), byte for byte:
the annuli as ``trimesh.creation.annulus`` revolves its rectangle (``revolve``), the boxes as
``trimesh.creation.box`` scales its unit cube, the face normals as trimesh computes them
(``triangles.normals``: ``numpy.cross`` of two edges, ``util.unitize``), each step the same numpy
operation in the same order (tests/test_stl.py holds the bytes equal to trimesh's, for the
machine file's geometry and for changed tubes, strokes and radii). A machine whose MJCF is not
the committed file's (a changed tube in the elastic checks, a ``--config`` machine) is compiled
from these.
"""

from __future__ import annotations

import numpy as np

from kinematics import Geometry

__all__ = ["mesh_assets", "annulus_stl", "box_stl"]

_MERGE = 1e-8  # trimesh.tol.merge: a revolved triangle of no more area is dropped
_TOL_ZERO = np.finfo(np.float64).resolution * 100  # trimesh.util.TOL_ZERO
_STL = np.dtype([("normals", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attributes", "<u2")])
#: trimesh.creation's unit cube: vertices, faces, face normals
_BOX_V = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0],
          [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]
_BOX_F = [[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4], [5, 7, 1], [3, 7, 2], [6, 4, 2],
          [2, 7, 6], [6, 5, 4], [7, 5, 6]]
_BOX_N = [[-1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, -1],
          [0, 1, 0], [1, 0, 0], [1, 0, 0]]


def _export(triangles, normals) -> bytes:
    """trimesh.exchange.stl.export_stl: an 80-byte zero header, the face count, the packed faces."""
    header = np.zeros(1, dtype=[("header", "V80"), ("face_count", "<u4")])
    header["face_count"] = len(triangles)
    packed = np.zeros(len(triangles), dtype=_STL)
    packed["normals"] = normals
    packed["vertices"] = triangles
    return header.tobytes() + packed.tobytes()


def _unit_normals(triangles):
    """trimesh.triangles.normals of (n, 3, 3) triangles (all of nonzero area here)."""
    vectors = triangles[:, 1:, :] - triangles[:, :2, :]
    crosses = np.cross(vectors[:, 0], vectors[:, 1])
    norm = np.sqrt(np.dot(crosses * crosses, [1.0] * crosses.shape[1]))
    valid = norm > _TOL_ZERO
    norm[valid] **= -1
    return (crosses * norm.reshape((-1, 1)))[valid]


def _area(triangles):
    """trimesh.triangles.area (its cross product and norm)."""
    vectors = triangles[:, 1:, :] - triangles[:, :2, :]
    crosses = np.cross(vectors[:, 0], vectors[:, 1])
    return np.sqrt((crosses ** 2).sum(axis=1)) / 2.0


def annulus_stl(r_min: float, r_max: float, height: float, sections: int, z: float = 0.0) -> bytes:
    """``trimesh.creation.annulus(r_min=, r_max=, height=, sections=)`` translated by (0, 0, z), as
    STL bytes (``r_min`` above trimesh's merge tolerance: an annulus, not a cylinder)."""
    r_min, r_max = abs(float(r_min)), abs(float(r_max))
    half = abs(float(height)) / 2.0
    line = np.asanyarray([[r_min, -half], [r_max, -half], [r_max, half], [r_min, half], [r_min, -half]],
                         dtype=np.float64)
    theta = np.linspace(0, np.pi * 2.0, sections + 1)
    points = np.column_stack((np.cos(theta), np.sin(theta)))
    per = len(line)
    vertices = np.column_stack((np.tile(points, (1, per)).reshape((-1, 2))
                                * np.tile(line[:, 0], len(points)).reshape((-1, 1)),
                                np.tile(line[:, 1], len(points))))[:-per]
    slices = len(theta) - 1
    single = np.tile(np.array([0, per, 1, 1, per, per + 1]), per - 1).reshape((-1, 3))
    single += np.tile(np.arange(per - 1), (2, 1)).T.reshape((-1, 1))
    single = single[_area(vertices[single]) > _MERGE]
    offset = np.tile(np.arange(slices) * per, (len(single), 1)).T.reshape((-1, 1))
    faces = (np.tile(single.ravel(), slices).reshape((-1, 3)) + offset) % len(vertices)
    # the translation as trimesh applies it (a 4 x 4 matrix on homogeneous points)
    matrix = np.eye(4)
    matrix[:3, 3] = (0.0, 0.0, float(z))
    if np.abs(matrix - np.eye(4)).max() >= 1e-8:
        vertices = np.dot(matrix, np.column_stack((vertices, np.ones(len(vertices)))).T).T[:, :3]
    triangles = vertices[faces]
    return _export(triangles, _unit_normals(triangles))


def box_stl(extents) -> bytes:
    """``trimesh.creation.box(extents)`` as STL bytes (its normals as given)."""
    vertices = np.array(_BOX_V, order="C", dtype=np.float64)
    vertices -= 0.5
    vertices *= np.asanyarray(extents, dtype=np.float64)
    return _export(vertices[np.array(_BOX_F)], np.array(_BOX_N, dtype=np.float64))


def mesh_assets(geometry: Geometry) -> dict:
    """``{name + ".stl": bytes}`` of :func:`sim.mjcf.meshes`, byte for byte (module docstring)."""
    from .mjcf import BASE_THICK, BASE_WIDTH, CARRIAGE_SIZE, RAIL_MARGIN, RAIL_OFFSET, RAIL_SIZE, RUNNER_HALF, RUNNER_WALL

    tube = geometry.physics.legs
    s0, s1 = tube.extent
    r_out = tube.outer_diameter / 2
    lo, hi = geometry.motor_stroke
    radius = float(np.mean(np.linalg.norm(geometry.pivot_home[:, :2], axis=1)))
    r_in = radius + RAIL_OFFSET - BASE_WIDTH / 2
    return {"leg.stl": annulus_stl(r_out - tube.wall, r_out, s1 - s0, 24, (s0 + s1) / 2),
            "runner.stl": annulus_stl(r_out + 0.001, r_out + 0.001 + RUNNER_WALL, 2 * RUNNER_HALF, 24),
            "carriage.stl": box_stl(CARRIAGE_SIZE),
            "rail.stl": box_stl((RAIL_SIZE[0], RAIL_SIZE[1], hi - lo + 2 * RAIL_MARGIN)),
            "base.stl": annulus_stl(r_in, r_in + BASE_WIDTH, BASE_THICK, 48)}
