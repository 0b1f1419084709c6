"""Tip trajectories for dynamic runs: a line, a circle, a raster, the 30 measuring points.

A trajectory is a sequence of rest-to-rest segments (straight lines or arcs) followed at a
constant tip speed with sin^2 velocity ramps (``ramp`` seconds) at each end, an initial hold
(``settle``, the servos' sag settles there) and a dwell after each segment. A segment shorter
than ``speed * ramp`` cannot reach ``speed``: it is taken at ``length / ramp``, and the
trajectory records it (:attr:`Trajectory.segment_speeds`, :attr:`Trajectory.capped`). It is sampled
at the control period ``dt``; the motor commands are the mechanism's inverse kinematics
of the planned tips (``kinematics.inverse``, batched). ``sample_index`` marks where a
run's samples are taken: the end of each dwell (points30) or evenly along the path.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import Geometry, RequestTooLarge, check_memory, home_pose, inverse, measuring_points

from .exceptions import SimInputError

__all__ = ["Trajectory", "TRAJECTORIES", "SCANS", "line", "move", "circle", "raster", "points30", "build",
           "cruise_speed", "scan"]


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A planned run (SI).

    Attributes
    ----------
    name : str
    times : (n,) s            control times, step k at k * dt
    tips : (n, 3) m           planned tip
    motors : (n, 3) m         commanded motor coordinates (inverse kinematics of ``tips``)
    sample_index : (k,) int   indices of the samples reported by a run
    speed : m/s               the requested cruise speed
    dt : s
    ramp : s                  length of each velocity ramp
    segment_speeds : (m,) m/s the cruise speed each segment reaches: ``speed``, or
                              ``length / ramp`` for a segment shorter than ``speed * ramp``
    """

    name: str
    times: np.ndarray
    tips: np.ndarray
    motors: np.ndarray
    sample_index: np.ndarray
    speed: float
    dt: float
    ramp: float = 0.0
    segment_speeds: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    @property
    def max_speed(self) -> float:
        """The highest cruise speed any segment reaches (m/s)."""
        return float(np.max(self.segment_speeds)) if len(self.segment_speeds) else 0.0

    @property
    def capped(self) -> int:
        """How many segments are too short to reach :attr:`speed` with their ramps."""
        return int(np.sum(self.segment_speeds < self.speed * (1 - 1e-12)))


MAX_SEGMENT_STEPS = 5e6  # steps of one move: beyond it a run would take too long or exhaust memory
#: memory of one step of a planned and simulated run (trajectory, recorded states and body poses,
#: the estimate and the Rerun columns), a generous bound
BYTES_PER_STEP = 2048


def cruise_speed(length: float, speed: float, ramp: float) -> float:
    """The cruise speed of a rest-to-rest move of ``length`` m: ``speed``, or ``length / ramp``
    when the move is too short to reach it with two ramps of ``ramp`` s."""
    return speed if length >= speed * ramp else length / ramp


def _profile(length, speed, ramp, dt):
    """Arc length s(t) of a rest-to-rest move: sin^2 ramps of ``ramp`` s, cruise at ``speed``
    (or at :func:`cruise_speed`, if the move is too short for it)."""
    v = cruise_speed(length, speed, ramp)
    total = length / v + ramp
    if total / dt > MAX_SEGMENT_STEPS:
        raise RequestTooLarge(f"a {length * 1e3:.1f} mm move at {speed * 1e3:g} mm/s ({total:.0f} s of "
                              f"{dt * 1e3:g} ms steps)", total / dt, MAX_SEGMENT_STEPS, "steps", "raise the speed")
    t = np.arange(0.0, total + 0.5 * dt, dt)
    t = t[t <= total + 1e-12]
    s = np.where(t < ramp, v * (t / 2 - ramp / (2 * math.pi) * np.sin(math.pi * t / ramp)),
                 v * ramp / 2 + v * (t - ramp))
    te = total - t
    tail = length - v * (te / 2 - ramp / (2 * math.pi) * np.sin(math.pi * te / ramp))
    s = np.where(t > total - ramp, tail, s)
    return np.clip(s, 0.0, length)


def _segment_points(seg, s):
    kind = seg[0]
    if kind == "line":
        a, b = seg[1], seg[2]
        u = s / max(np.linalg.norm(b - a), 1e-300)
        return a + u[:, None] * (b - a)
    _, center, radius, a0 = seg[:4]
    ang = a0 + s / radius
    return center + radius * np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)


def _seg_length(seg):
    if seg[0] == "line":
        return float(np.linalg.norm(seg[2] - seg[1]))
    return float(seg[4]) if len(seg) > 4 else 2 * math.pi * seg[2]  # an arc of that length, or a full circle


def _plan(g, name, segments, speed, dt, ramp, settle, dwell, start, samples_per_segment):
    if not speed > 0:
        raise SimInputError(f"speed must be > 0 m/s, got {speed}")
    if not dt > 0:
        raise SimInputError(f"dt must be > 0 s, got {dt}")
    if not ramp > 0:
        raise SimInputError(f"ramp must be > 0 s, got {ramp}")
    steps = settle / dt + sum((_seg_length(seg) / cruise_speed(_seg_length(seg), speed, ramp) + ramp + dwell) / dt
                              for seg in segments)
    check_memory(f"a {name} run of {steps:.3g} steps at {speed * 1e3:g} mm/s", steps * BYTES_PER_STEP,
                 "raise the speed")
    tips = [np.repeat(start[None], max(1, int(round(settle / dt))), axis=0)]
    marks = []
    for seg in segments:
        s = _profile(_seg_length(seg), speed, ramp, dt)
        pts = _segment_points(seg, s)
        base = sum(len(x) for x in tips)
        if samples_per_segment:
            marks.extend(base + np.linspace(0, len(pts) - 1, samples_per_segment).astype(int))
        tips.append(pts)
        nd = int(round(dwell / dt))
        if nd:
            tips.append(np.repeat(pts[-1:], nd, axis=0))
        if not samples_per_segment:
            marks.append(base + len(pts) + max(nd, 1) - 1)
    tips = np.concatenate(tips)
    motors = np.empty_like(tips)
    # inverse kinematics in blocks, each started from the previous block's end (same branch)
    block, init = 4096, np.zeros(3)
    for k in range(0, len(tips), block):
        z = inverse(g, tips[k:k + block], initial=init)
        motors[k:k + block] = z
        init = z[-1]
    idx = np.unique(np.clip(np.array(marks, dtype=int), 0, len(tips) - 1))
    speeds = np.array([cruise_speed(_seg_length(seg), speed, ramp) for seg in segments])
    return Trajectory(name=name, times=np.arange(len(tips)) * dt, tips=tips, motors=motors,
                      sample_index=idx, speed=float(speed), dt=float(dt), ramp=float(ramp), segment_speeds=speeds)


def line(geometry: Geometry, speed: float = 0.01, dt: float = 0.001, *, start=None, end=None,
         ramp: float = 0.2, settle: float = 0.3, samples: int = 11) -> Trajectory:
    """A straight line; default from the home tip -40 mm to +40 mm in x, y and z (diagonal).

    The tip first moves from home to ``start``.
    """
    home = home_pose(geometry).tip
    a = home + np.array([-0.04, -0.04, -0.04]) if start is None else np.asarray(start, float)
    b = home + np.array([0.04, 0.04, 0.04]) if end is None else np.asarray(end, float)
    segs = ([("line", home, a)] if np.linalg.norm(a - home) > 0 else []) + [("line", a, b)]
    tr = _plan(geometry, "line", segs, speed, dt, ramp, settle, 0.2, home, 0)
    if samples:  # evenly along the main line
        n0 = tr.sample_index[0] if len(segs) > 1 else int(round(settle / dt))
        tr = dataclasses.replace(tr, sample_index=np.unique(np.linspace(n0, len(tr.times) - 1, samples).astype(int)))
    return tr


def move(geometry: Geometry, start, end, speed: float = 0.01, dt: float = 0.001, *, ramp: float = 0.2,
         settle: float = 0.05, dwell: float = 0.2) -> Trajectory:
    """One rest-to-rest move from ``start`` to ``end`` (3,) m, starting at ``start`` (no leg from
    home): a hold of ``settle`` s, the move, a dwell of ``dwell`` s; one sample at the end."""
    a, b = (np.asarray(x, float) for x in (start, end))
    if a.shape != (3,) or b.shape != (3,) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise SimInputError(f"start and end must be finite 3-vectors, got {start!r}, {end!r}")
    if not np.linalg.norm(b - a) > 0:
        raise SimInputError("a move needs end != start")
    return _plan(geometry, "move", [("line", a, b)], speed, dt, ramp, settle, dwell, a, 0)


def circle(geometry: Geometry, speed: float = 0.01, dt: float = 0.001, *, center=None, radius: float = 0.04,
           ramp: float = 0.2, settle: float = 0.3, samples: int = 13) -> Trajectory:
    """A horizontal circle of ``radius`` m about ``center`` (default: the home tip), once round,
    reached along a radius from the centre."""
    c = home_pose(geometry).tip if center is None else np.asarray(center, float)
    if not radius > 0:
        raise SimInputError(f"radius must be > 0 m, got {radius}")
    p0 = c + np.array([radius, 0.0, 0.0])
    segs = [("line", c, p0), ("arc", c, float(radius), 0.0)]
    tr = _plan(geometry, "circle", segs, speed, dt, ramp, settle, 0.2, c, 0)
    n0 = tr.sample_index[0]
    return dataclasses.replace(tr, sample_index=np.unique(np.linspace(n0, len(tr.times) - 1, samples).astype(int)))


def raster(geometry: Geometry, speed: float = 0.01, dt: float = 0.001, *, center=None, size: float = 0.08,
           lines: int = 5, ramp: float = 0.2, settle: float = 0.3, samples_per_line: int = 5) -> Trajectory:
    """A serpentine raster of ``lines`` lines over a horizontal ``size`` x ``size`` m square
    (at the home tip height by default), rest to rest at each corner."""
    c = home_pose(geometry).tip if center is None else np.asarray(center, float)
    if lines < 2:
        raise SimInputError(f"a raster needs at least 2 lines, got {lines}")
    ys = np.linspace(-size / 2, size / 2, lines)
    pts = []
    for k, y in enumerate(ys):
        xs = (-size / 2, size / 2) if k % 2 == 0 else (size / 2, -size / 2)
        pts += [c + [xs[0], y, 0.0], c + [xs[1], y, 0.0]]
    segs = [("line", c, pts[0])] + [("line", pts[k], pts[k + 1]) for k in range(len(pts) - 1)]
    return _plan(geometry, "raster", segs, speed, dt, ramp, settle, 0.0, c, samples_per_line)


def points30(geometry: Geometry, speed: float = 0.01, dt: float = 0.001, *, ramp: float = 0.2,
             settle: float = 0.3, dwell: float = 0.3) -> Trajectory:
    """The 30 measuring points (``kinematics.measuring_points``) visited in turn, rest to rest,
    with a ``dwell`` s stop at each; one sample at the end of each dwell."""
    pts = measuring_points(geometry)
    home = home_pose(geometry).tip
    chain = np.concatenate([home[None], pts])
    segs = [("line", chain[k], chain[k + 1]) for k in range(len(pts))
            if np.linalg.norm(chain[k + 1] - chain[k]) > 0]
    if len(segs) != len(pts):
        raise SimInputError("two consecutive measuring points coincide")
    return _plan(geometry, "points30", segs, speed, dt, ramp, settle, dwell, home, 0)


SCANS = ("line", "circle")


def scan(geometry: Geometry, kind: str, speed: float, dt: float, *, duration: float = 0.2, accel: float = 0.5,
         radius: float = 0.01, center=None, settle: float = 0.05, dwell: float = 0.05,
         min_ramp: float = 0.05) -> Trajectory:
    """A short scan at ``speed`` m/s for the dynamic-error study, rest to rest from a hold of
    ``settle`` s: ``"line"`` along x centred on ``center`` (default home), ``"circle"`` an arc of
    ``radius`` m about it from ``center + (radius, 0, 0)`` (counter-clockwise, horizontal), each
    ``speed (duration + ramp)`` long: ``duration`` s at speed between sin^2 ramps of
    ``ramp = max(pi speed / (2 accel), min_ramp)`` s (their peak tangential acceleration
    ``accel`` m/s^2, or less), then a dwell of ``dwell`` s."""
    if kind not in SCANS:
        raise SimInputError(f"unknown scan {kind!r}; expected one of {SCANS}")
    for name, v in (("speed", speed), ("duration", duration), ("accel", accel), ("radius", radius)):
        if not (np.isfinite(v) and v > 0):
            raise SimInputError(f"{name} must be > 0, got {v}")
    c = home_pose(geometry).tip if center is None else np.asarray(center, float)
    ramp = max(math.pi * speed / (2.0 * accel), min_ramp)
    length = speed * (duration + ramp)
    if kind == "line":
        a, b = c - [length / 2, 0.0, 0.0], c + [length / 2, 0.0, 0.0]
        segs, start = [("line", a, b)], a
    else:
        segs, start = [("arc", c, float(radius), 0.0, length)], c + [radius, 0.0, 0.0]
    return _plan(geometry, kind, segs, speed, dt, ramp, settle, dwell, start, 0)


TRAJECTORIES = {"line": line, "circle": circle, "raster": raster, "points30": points30}


def build(name: str, geometry: Geometry, speed: float = 0.01, dt: float = 0.001, **kwargs) -> Trajectory:
    """The trajectory ``name`` (one of :data:`TRAJECTORIES`)."""
    if name not in TRAJECTORIES:
        raise SimInputError(f"unknown trajectory {name!r}; expected one of {sorted(TRAJECTORIES)}")
    return TRAJECTORIES[name](geometry, speed, dt, **kwargs)
