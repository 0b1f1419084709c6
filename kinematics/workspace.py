"""The workspace: every tip position the machine reaches within its limits.

The algorithm: a Cartesian grid of candidate tips (pitch ``resolution``) over the box that
the motor strokes can reach, flood-filled from the home cell: each wave solves the unvisited
face neighbours of the cells the last wave reached by :func:`~kinematics.mechanism.inverse`
(each started from a reached neighbour's motors) and keeps a cell if the configuration
exists and breaks no limit: motor stroke, leg length (l_min, l_max), spherical-joint tilt, and
the singular surface of the mechanism (``det(d tip / d motors)`` changing sign from home).
A large grid runs on the compiled kernels (:mod:`kinematics._kernels_mech`: the same
per-point operations, the same waves and starts; the numpy path is their reference and gives
the same grid, tests/test_kinematics_workspace.py).
The kept grid points are the point cloud; the volume is their voxel count times pitch^3,
with half the boundary voxels as its uncertainty. The largest axis-aligned cube is found
on the grid with a summed-volume table and the 100 mm cube of the paper's design goal is
then checked on its faces at a finer pitch.
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

from . import jit
from .exceptions import InputError
from .resources import check_memory
from .geometry import Geometry
from .mechanism import _as_points, forward, home_pose, inverse, limit_violations, singular_margin

_FACE_OFFSETS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64)

__all__ = ["Workspace", "compute_workspace", "reachable", "measuring_points", "largest_cube",
           "random_configurations"]


@dataclasses.dataclass(frozen=True, eq=False)
class Workspace:
    """Result of :func:`compute_workspace` (SI units).

    Attributes
    ----------
    points : (n, 3) m            reachable grid points (the point cloud)
    motors : (n, 3) m            their motor coordinates
    resolution : m               grid pitch
    origin : (3,) m              centre of grid cell (0, 0, 0)
    occupancy : (nx, ny, nz) bool
    volume, volume_uncertainty : m^3
    bbox_min, bbox_max : (3,) m  of the reachable points
    largest_cube_edge : m        conservative (cube between reachable grid centres)
    largest_cube_center : (3,) m
    cube_100mm_fits : bool       confirmed on the cube's faces at a finer pitch
    cube_100mm_center : (3,) m or None
    limits : tuple of str        the limits applied
    rejected : dict              grid points rejected per limit (a point may break several)
    """

    points: np.ndarray
    motors: np.ndarray
    resolution: float
    origin: np.ndarray
    occupancy: np.ndarray
    volume: float
    volume_uncertainty: float
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    largest_cube_edge: float
    largest_cube_center: np.ndarray
    cube_100mm_fits: bool
    cube_100mm_center: np.ndarray | None
    limits: tuple
    rejected: dict

    def to_dict(self) -> dict:
        """JSON-ready summary (SI): ``volume_m3``, ``bbox_min``, ``bbox_max``, ... ."""
        return {
            "volume_m3": self.volume,
            "volume_uncertainty_m3": self.volume_uncertainty,
            "bbox_min": self.bbox_min.tolist(),
            "bbox_max": self.bbox_max.tolist(),
            "largest_cube_edge_m": self.largest_cube_edge,
            "largest_cube_center": self.largest_cube_center.tolist(),
            "cube_100mm_fits": self.cube_100mm_fits,
            "cube_100mm_center": None if self.cube_100mm_center is None else self.cube_100mm_center.tolist(),
            "resolution_m": self.resolution,
            "limits": list(self.limits),
            "rejected_points": {k: int(v) for k, v in self.rejected.items()},
            "points": len(self.points),
        }

    def boundary_mesh(self):
        """The workspace's voxel surface as a ``trimesh.Trimesh`` (imports trimesh lazily)."""
        import trimesh

        transform = np.eye(4)
        transform[:3, :3] *= self.resolution
        transform[:3, 3] = self.origin
        grid = trimesh.voxel.VoxelGrid(trimesh.voxel.encoding.DenseEncoding(self.occupancy), transform)
        return grid.as_boxes()


#: points on which reachable()'s numpy path costs about what loading numba and its kernels does
#: (numpy about 16 us a point, measured at the 5 mm workspace; loading 0.6-0.7 s)
_BREAK_EVEN_REACHABLE = 40_000


def reachable(geometry: Geometry, tips, *, initial=None):
    """Which tips the machine reaches within all its limits.

    Returns ``(ok, motors, rejected)``: ok (...,) bool, motors (..., 3) m (NaN where no
    configuration exists), rejected: dict limit -> (...,) bool.

    The compiled kernel (:mod:`kinematics._kernels_mech`, when :func:`kinematics.jit.use` says so)
    does the same per point, the numpy code below is its reference (the same verdicts, the motors
    to 1e-12 m: tests/test_kinematics_workspace.py).
    """
    x = _as_points(tips, "tip")
    if jit.use(int(np.prod(x.shape[:-1], dtype=np.int64)), _BREAK_EVEN_REACHABLE):
        return _reachable_kernel(geometry, x, initial)
    return _reachable_numpy(geometry, x, initial)


def _reachable_kernel(geometry, x, initial):
    """reachable() by the kernel (the keys of ``rejected`` in the reference's order)."""
    batch = x.shape[:-1]
    xf = np.ascontiguousarray(x.reshape(-1, 3))
    z0 = np.zeros(xf.shape) if initial is None else np.ascontiguousarray(
        np.broadcast_to(_as_points(initial, "initial"), x.shape).reshape(-1, 3))
    motors, flags, names = _reachable_rows(geometry, xf, z0)
    rejected = {name: flags[:, c].reshape(batch) for name, c in names.items()}
    ok = ~np.any(flags[:, list(names.values())], axis=-1)
    return ok.reshape(batch), motors.reshape(batch + (3,)), rejected


_KERNEL_ARGS: "weakref.WeakKeyDictionary[Geometry, tuple]" = weakref.WeakKeyDictionary()


def _reachable_rows(geometry, xf, z0):
    """The kernel on (n, 3) tips and starts: motors (n, 3), flags (n, 5) and {limit: its flags'
    column} in the order of the reference's ``rejected``."""
    from . import mechanism as mech
    from .linalg import det3

    k = jit.kernels("kinematics._kernels_mech")
    args = _KERNEL_ARGS.get(geometry)
    if args is None:  # what every call on this machine shares
        lo, hi = geometry.motor_stroke
        lmin, lmax = geometry.leg_length_limits
        tilt = np.inf if geometry.joint_tilt_max is None else float(geometry.joint_tilt_max)
        args = (np.ascontiguousarray(geometry.pivot_home, dtype=float),
                np.ascontiguousarray(geometry.motor_direction, dtype=float),
                np.ascontiguousarray(np.cos(geometry.leg_angles), dtype=float),
                np.ascontiguousarray(np.linalg.inv(geometry.leg_directions.T)[:, 2]),
                np.ascontiguousarray(mech.home_leg_directions(geometry)),
                float(det3(mech.motor_jacobian(geometry, home_pose(geometry)))),
                np.array([lo, hi, lmin, lmax, tilt], dtype=float),
                np.array([mech._MAX_ITER, mech._INVERSE_ITER, mech._TRUST_START, mech._TRUST_MAX, mech._TIP_TOL,
                          mech._TIP_ACCEPT], dtype=float))
        _KERNEL_ARGS[geometry] = args
    motors = np.empty(xf.shape)
    flags = np.empty((len(xf), len(k.FLAGS)), dtype=bool)
    k.reachable_rows(xf, z0, *args, motors, flags)
    names = {f: c for c, f in enumerate(k.FLAGS) if f != "joint_tilt" or geometry.joint_tilt_max is not None}
    return motors, flags, names


def _reachable_numpy(geometry, tips, initial):
    """reachable() in numpy: the reference of the kernel."""
    motors, found = inverse(geometry, tips, initial=initial, strict=False)
    pose = forward(geometry, np.where(found[..., None], motors, 0.0), strict=False, check_limits=False)
    rejected = limit_violations(geometry, pose)
    rejected["no_solution"] = ~found | ~pose.ok
    with np.errstate(invalid="ignore", divide="ignore"):
        rejected["singularity"] = ~(singular_margin(geometry, pose) > 0) & found
    ok = ~np.any(np.stack(list(rejected.values())), axis=0)
    return ok, motors, rejected


def random_configurations(geometry: Geometry, rng: np.random.Generator, n: int, *, span: float | None = None,
                          max_tilt: float | None = None, min_singular_margin: float | None = None) -> np.ndarray:
    """``n`` random motor configurations (n, 3) m that break no limit of the machine.

    Drawn uniformly in the motor stroke (or in [-span, span]^3 m) in batches of 4 n and kept
    where :func:`~kinematics.mechanism.limit_violations` finds nothing, the joint tilt is at
    most ``max_tilt`` rad and, if given, :func:`~kinematics.mechanism.singular_margin` exceeds
    ``min_singular_margin``.
    """
    lo, hi = geometry.motor_stroke if span is None else (-span, span)
    out = []
    while sum(len(o) for o in out) < n:
        z = rng.uniform(lo, hi, size=(4 * n, 3))
        pose = forward(geometry, z, strict=False, check_limits=False)
        keep = ~np.any(np.stack(list(limit_violations(geometry, pose).values())), axis=0)
        if max_tilt is not None:
            keep &= pose.tilt.max(-1) <= max_tilt
        if min_singular_margin is not None:
            with np.errstate(invalid="ignore"):
                keep &= singular_margin(geometry, pose) > min_singular_margin
        out.append(z[keep])
    return np.concatenate(out)[:n]


def _dilate(mask, cells) -> np.ndarray:
    """``ndimage.binary_dilation(mask)`` (face neighbours) where ``mask`` is True only at
    ``cells`` (k, 3): computed on their bounding box grown by one cell, the rest False."""
    out = np.zeros(mask.shape, dtype=bool)
    if len(cells) == 0:
        return out
    lo = np.maximum(cells.min(axis=0) - 1, 0)
    hi = np.minimum(cells.max(axis=0) + 2, mask.shape)
    box = tuple(slice(a, b) for a, b in zip(lo, hi))
    from scipy import ndimage  # here, not at import: it costs 0.2 s, most imports of the package never use it

    out[box] = ndimage.binary_dilation(mask[box])
    return out


def _motor_box(geometry, n=15):
    lo, hi = geometry.motor_stroke
    g = np.linspace(lo, hi, n)
    z = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pose = forward(geometry, z, strict=False, check_limits=False)
    return pose.tip[pose.ok]


def _summed_volume(occupancy):
    sat = np.zeros(tuple(d + 1 for d in occupancy.shape), dtype=np.int64)
    sat[1:, 1:, 1:] = occupancy.astype(np.int64).cumsum(0).cumsum(1).cumsum(2)
    return sat


def _central_full_block(sat, s, target):
    """Start index of the all-True s x s x s block whose centre is nearest ``target`` (index units)."""
    a = sat
    tot = (a[s:, s:, s:] - a[:-s, s:, s:] - a[s:, :-s, s:] - a[s:, s:, :-s]
           + a[:-s, :-s, s:] + a[:-s, s:, :-s] + a[s:, :-s, :-s] - a[:-s, :-s, :-s])
    idx = np.argwhere(tot == s**3)
    if len(idx) == 0:
        return None
    return idx[np.argmin(np.sum((idx + (s - 1) / 2.0 - target) ** 2, -1))]


def largest_cube(occupancy: np.ndarray, target=None):
    """Largest s such that an s x s x s block of True cells exists.

    Returns ``(s, start)``: the start index of such a block, the one centred nearest
    ``target`` (index units; the grid centre by default), None if s = 0.
    Binary search over s on a summed-volume table.
    """
    target = (np.array(occupancy.shape) - 1) / 2.0 if target is None else np.asarray(target)
    sat = _summed_volume(occupancy)
    best, where = 0, None
    lo, hi = 1, min(occupancy.shape)
    while lo <= hi:
        mid = (lo + hi) // 2
        at = _central_full_block(sat, mid, target)
        if at is not None:
            best, where, lo = mid, at, mid + 1
        else:
            hi = mid - 1
    return best, where


def _cube_surface(center, edge, pitch):
    n = max(2, int(np.ceil(edge / pitch)) + 1)
    g = np.linspace(-edge / 2, edge / 2, n)
    u, v = np.meshgrid(g, g, indexing="ij")
    u, v = u.ravel(), v.ravel()
    faces = []
    for axis in range(3):
        for side in (-edge / 2, edge / 2):
            pts = np.empty((len(u), 3))
            others = [k for k in range(3) if k != axis]
            pts[:, axis] = side
            pts[:, others[0]] = u
            pts[:, others[1]] = v
            faces.append(pts)
    return np.asarray(center) + np.concatenate(faces)


def _flood_numpy(geometry, origin, resolution, shape, seed, progress):
    """compute_workspace()'s flood fill from the home cell ``seed`` in numpy (the reference of
    :func:`_flood_kernel`): each wave the unvisited face neighbours of the cells the last one
    reached, each started from the motors of its first such neighbour (in ``_FACE_OFFSETS``
    order). Returns occupancy, motors (grid, 3; NaN where none) and the rejected counts."""
    occupancy = np.zeros(shape, dtype=bool)
    visited = np.zeros(shape, dtype=bool)
    motors = np.full(shape + (3,), np.nan)
    rejected: dict[str, int] = {}
    frontier = np.zeros(shape, dtype=bool)
    frontier[seed] = True
    guess = np.zeros((1, 3))  # start of each frontier cell's inverse (in argwhere order)
    waves = 0
    while frontier.any():
        idx = np.argwhere(frontier)
        ok, z, rej = _reachable_numpy(geometry, origin + idx * resolution, guess)
        visited[frontier] = True
        cells = tuple(idx.T)
        occupancy[cells] = ok
        motors[cells] = z
        for name, mask in rej.items():
            rejected[name] = rejected.get(name, 0) + int(mask.sum())
        # next wave: unvisited face neighbours of cells reached in this wave, started from them
        new = np.zeros(shape, dtype=bool)
        new[cells] = ok
        frontier = _dilate(new, idx[ok]) & ~visited
        nxt = np.argwhere(frontier)
        guess = np.full((len(nxt), 3), np.nan)
        for off in _FACE_OFFSETS:
            nb = nxt + off
            inside = np.all((nb >= 0) & (nb < shape), axis=-1)
            nbc = tuple(np.where(inside[:, None], nb, 0).T)
            use = inside & new[nbc] & np.isnan(guess[:, 0])
            guess[use] = motors[nbc][use]
        waves += 1
        if progress is not None:
            progress(int(visited.sum()), int(occupancy.sum()))
    return occupancy, motors, rejected


def _flood_kernel(geometry, origin, resolution, shape, seed, progress):
    """:func:`_flood_numpy` by the kernels: each wave judged by the reachable() kernel and the next one
    built by :func:`kinematics._kernels_mech.flood_step` (the same waves, the same starts)."""
    k = jit.kernels("kinematics._kernels_mech")
    visited = np.zeros(shape, dtype=bool)
    wave_of = np.full(shape, -1, dtype=np.int32)
    motors = np.full(shape + (3,), np.nan)
    counts = np.zeros(len(k.FLAGS), dtype=np.int64)
    cells = np.array([seed], dtype=np.int64)
    guess = np.zeros((1, 3))
    wave = done = reached = 0
    names = None
    while len(cells):
        z, flags, names = _reachable_rows(geometry, np.ascontiguousarray(origin + cells * resolution), guess)
        ok = ~np.any(flags[:, list(names.values())], axis=-1)
        counts += flags.sum(axis=0)
        cells, guess = k.flood_step(cells, ok, z, wave, wave_of, visited, motors, _FACE_OFFSETS)
        wave += 1
        if progress is not None:
            done += len(ok)
            reached += int(ok.sum())
            progress(done, reached)
    occupancy = wave_of >= 0
    return occupancy, motors, {name: int(counts[c]) for name, c in names.items()}


#: working memory of :func:`compute_workspace` per grid cell (measured peak about 100 bytes at 5 mm)
WORKSPACE_BYTES_PER_CELL = 128


def compute_workspace(geometry: Geometry, *, resolution: float = 0.005, cube_edge: float = 0.100,
                      check_pitch: float = 0.002, progress=None) -> Workspace:
    """The workspace on a grid of pitch ``resolution`` (m); see the module docstring.

    ``progress``, if given, is called as ``progress(visited, reached)`` after each wave of the flood fill.
    """
    if not 0 < resolution <= cube_edge:
        raise InputError(f"resolution must be > 0 and at most the cube edge {cube_edge} m, got {resolution} m")

    tips = _motor_box(geometry)
    lo = np.floor(tips.min(0) / resolution) * resolution - resolution
    hi = np.ceil(tips.max(0) / resolution) * resolution + resolution
    shape = tuple(int(round((hi[k] - lo[k]) / resolution)) + 1 for k in range(3))
    cells = float(np.prod(np.array(shape, dtype=float)))
    check_memory(f"a workspace grid of pitch {resolution * 1e3:g} mm ({cells:.3g} cells)",
                 cells * WORKSPACE_BYTES_PER_CELL, "use a coarser resolution")
    origin = lo
    home = home_pose(geometry)
    seed = tuple(int(v) for v in np.round((home.tip - origin) / resolution))
    # the kernel when it pays: about a third of the box's cells are visited (0.34 at 5 mm, measured)
    flood = _flood_kernel if jit.use(int(cells) // 3, _BREAK_EVEN_REACHABLE) else _flood_numpy
    occupancy, motors, rejected = flood(geometry, origin, resolution, shape, seed, progress)
    idx = np.argwhere(occupancy)
    points = origin + idx * resolution
    # boundary voxels: reachable cells with an unreachable face neighbour
    pad = np.pad(occupancy, 1)
    interior = pad[2:, 1:-1, 1:-1] & pad[:-2, 1:-1, 1:-1] & pad[1:-1, 2:, 1:-1] & \
        pad[1:-1, :-2, 1:-1] & pad[1:-1, 1:-1, 2:] & pad[1:-1, 1:-1, :-2]
    boundary = int((occupancy & ~interior).sum())
    home_idx = (home.tip - origin) / resolution
    s, start_idx = largest_cube(occupancy, home_idx)
    edge = (s - 1) * resolution if s > 0 else 0.0
    cube_center = origin + (np.asarray(start_idx) + (s - 1) / 2.0) * resolution if s > 0 else np.full(3, np.nan)
    fits, center_100 = False, None
    need = int(np.ceil(cube_edge / resolution - 1e-9)) + 1
    if s >= need:
        # the placement nearest the home tip of a cube of `need` samples, checked on its faces finely
        at = _central_full_block(_summed_volume(occupancy), need, home_idx)
        c = origin + (at + (need - 1) / 2.0) * resolution
        ok, _, _ = reachable(geometry, _cube_surface(c, cube_edge, check_pitch))
        fits, center_100 = bool(ok.all()), c
    return Workspace(
        points=points, motors=motors[occupancy], resolution=resolution, origin=origin,
        occupancy=occupancy, volume=float(len(points) * resolution**3),
        volume_uncertainty=float(0.5 * boundary * resolution**3),
        bbox_min=points.min(0), bbox_max=points.max(0), largest_cube_edge=float(edge),
        largest_cube_center=cube_center, cube_100mm_fits=fits, cube_100mm_center=center_100,
        limits=tuple(sorted(rejected)), rejected=rejected,
    )


def measuring_points(geometry: Geometry, *, edge: float = 0.100) -> np.ndarray:
    """The 30 measuring points of the paper's experiment (Figs 10-12), (30, 3) m.

    A fixed, documented set spread like Fig 10 over the paper's 100 mm design cube centred
    on the home tip: a 6 x 5 grid in xy (x at -50, -30, -10, 10, 30, 50 mm, y at -50, -25, 0,
    25, 50 mm from the centre, for ``edge`` = 100 mm), each point at one of three heights
    (-50, 0, +50 mm) by ``(ix + iy) mod 3``, so every xy position and every height occurs and
    the points near the centre have nearly level pivots (where the paper mode's gain is
    largest). Numbered 1..30 as the rows: y outer, x inner.
    """
    c = home_pose(geometry).tip
    xs = np.linspace(-0.5, 0.5, 6) * edge
    ys = np.linspace(-0.5, 0.5, 5) * edge
    iy, ix = np.meshgrid(np.arange(5), np.arange(6), indexing="ij")
    iy, ix = iy.ravel(), ix.ravel()
    z = ((ix + iy) % 3 - 1) * 0.5 * edge
    return c + np.stack([xs[ix], ys[iy], z], axis=-1)
