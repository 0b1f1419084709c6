"""Measuring tasks: where a task probes (a :class:`TouchPlan`) and how its value follows from the
recorded ball centres. The twin (:mod:`sim.metrology`) and the virtual CMM
(:mod:`.uncertainty`) measure the same plan and evaluate it with the same function.

Tasks (SI):

* ``sphere``: the diameter of a sphere, probed at ISO 10360-5's 25 points (or ``n`` points on
  the upper hemisphere), each approached along the inward normal; the least-squares sphere of
  the ball centres less the effective tip radius.
* ``distance``: the bidirectional distance between two points A and B, the end faces of a gauge
  block perpendicular to B - A: A probed moving along u = (B - A)/|B - A|, B moving along -u.
* ``plane``: the position of a flat at the task's point X along its nominal normal n, ``X.n + t``
  where X + t n lies on the least-squares plane (moved onto the surface by the effective radius
  along its fitted normal); probed at ``n`` points spread over a disc about X (a Vogel spiral),
  approached along -n unless told otherwise. (At X, not at the origin: the fitted plane's tilt
  does not enter through a lever arm.)

The recorded centre of a touch (no machine error) is ``surface + (r - p0) n + v tau d``: the ball
(radius r) has moved the pre-travel p0 into the surface along its normal n when the probe
triggers, and a further v tau (speed x latency) along the approach d before the sensors latch.
The effective radius along the normal is therefore ``r - p0 + v tau (d . n)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import ProbeSpec, readonly

from ..exceptions import InputError
from .artefacts import flat, gauge_block, sphere_shape
from .features import bidirectional_distance, check_sphere_points, plane_feature, sphere_feature
from .layouts import sphere_directions

__all__ = ["TouchPlan", "Task", "sphere_task", "distance_task", "plane_task", "TASKS", "PLANE_RADIUS",
           "FLAT_SIZE", "FLAT_THICKNESS"]

TASKS = ("sphere", "distance", "plane")
PLANE_RADIUS = 0.010    # m, the plane task's points lie on a disc of this radius
FLAT_SIZE = 0.030       # m, side of the flat
FLAT_THICKNESS = 0.010  # m


@dataclasses.dataclass(frozen=True, eq=False)
class TouchPlan:
    """Touches of a task (n first): ``targets`` shape name per touch, nominal ``surface`` points
    (n, 3) m, outward unit ``normal`` (n, 3), unit ``approach`` (n, 3) (the direction of motion)."""

    targets: tuple
    surface: np.ndarray
    normal: np.ndarray
    approach: np.ndarray

    def __post_init__(self):
        for f in ("surface", "normal", "approach"):
            object.__setattr__(self, f, readonly(np.atleast_2d(getattr(self, f))))
        n = len(self.surface)
        if len(self.targets) != n or self.normal.shape != (n, 3) or self.approach.shape != (n, 3):
            raise InputError("a touch plan needs one target, normal and approach per surface point")

    def __len__(self) -> int:
        return len(self.surface)

    def contact_centres(self, probe: ProbeSpec) -> np.ndarray:
        """Ball centres (n, 3) m at first contact (zero distance): where the approach is planned to."""
        return self.surface + probe.tip_radius * self.normal

    def start_centres(self, probe: ProbeSpec) -> np.ndarray:
        """Ball centres (n, 3) m where each probing move starts: the approach distance L before first
        contact, ``contact - L d`` (the twin's probing move, :mod:`sim.probing`)."""
        return self.contact_centres(probe) - probe.approach_distance * self.approach

    def effective_radii(self, probe: ProbeSpec) -> np.ndarray:
        """``r - p0 + v tau (d . n)`` per touch (n,) m (module docstring)."""
        return probe.tip_radius - probe.pretravel + probe.overtravel * np.sum(self.approach * self.normal, -1)

    def recorded_centres(self, probe: ProbeSpec) -> np.ndarray:
        """The ball centres (n, 3) m a perfect machine records (module docstring)."""
        return self.surface + (probe.tip_radius - probe.pretravel) * self.normal + probe.overtravel * self.approach


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """A measuring task: ``kind`` (one of :data:`TASKS`), its ``plan``, the ``shapes`` of its artefact,
    the artefact's ``true_value`` (m) and the parameters it was made from (``params``, SI)."""

    kind: str
    plan: TouchPlan
    shapes: tuple
    true_value: float
    params: dict

    def value(self, centres, probe: ProbeSpec) -> np.ndarray:
        """The task's value (...,) m from recorded ball centres (..., n, 3) m."""
        c = np.asarray(centres, dtype=float)
        r = float(np.mean(self.plan.effective_radii(probe)))
        if self.kind == "sphere":
            return 2.0 * (sphere_feature(c).radius - r)
        if self.kind == "distance":
            return bidirectional_distance(c[..., 0, :], c[..., 1, :], self.params["direction"], r)
        n, x = np.asarray(self.params["normal"]), np.asarray(self.params["point"])
        f = plane_feature(c, orientation=n)
        surface = f.centroid - r * f.normal  # the fitted plane of the ball centres, moved onto the surface
        return x @ n + np.sum((surface - x) * f.normal, -1) / np.sum(n * f.normal, -1)

    def describe(self) -> str:
        mm = lambda v: "(" + ", ".join(f"{x * 1e3:.3f}" for x in np.ravel(v)) + ") mm"  # noqa: E731
        p = self.params
        if self.kind == "sphere":
            return f"diameter of a {p['diameter'] * 1e3:g} mm sphere at {mm(p['centre'])}, {len(self.plan)} points"
        if self.kind == "distance":
            return f"bidirectional distance {mm(p['a'])} to {mm(p['b'])} ({self.true_value * 1e3:.3f} mm)"
        return (f"position of a flat at {mm(p['point'])}, normal {np.round(p['normal'], 6).tolist()}, "
                f"{len(self.plan)} points")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "true_value_m": self.true_value, "touches": len(self.plan),
                **{k: (np.asarray(v).tolist() if not isinstance(v, (int, float, str)) else v)
                   for k, v in self.params.items()}}


def _unit(v, what) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v)) if v.shape == (3,) else float("nan")
    if not (math.isfinite(n) and n > 0):
        raise InputError(f"{what} must be a finite non-zero 3-vector, got {np.asarray(v).tolist()}")
    return v / n


def sphere_task(centre, diameter: float, points: int = 25, name: str = "task_sphere") -> Task:
    """The diameter of a sphere at ``centre`` (3,) m probed at ``points`` points (module docstring)."""
    check_sphere_points(points)
    c = np.asarray(centre, dtype=float)
    n = sphere_directions(int(points))
    shape = sphere_shape(name, c, diameter)
    plan = TouchPlan((name,) * len(n), c + 0.5 * diameter * n, n, -n)
    return Task("sphere", plan, (shape,), float(diameter), {"centre": c, "diameter": float(diameter)})


def distance_task(a, b, width: float, height: float, name: str = "task_gauge") -> Task:
    """The bidirectional distance from ``a`` to ``b`` (3,) m on a gauge block ``width`` x ``height``."""
    shape = gauge_block(name, a, b, width, height)
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = (b - a) / np.linalg.norm(b - a)
    plan = TouchPlan((name, name), np.stack([a, b]), np.stack([-u, u]), np.stack([u, -u]))
    return Task("distance", plan, (shape,), float(np.linalg.norm(b - a)), {"a": a, "b": b, "direction": u})


def plane_task(point, normal=(0.0, 0.0, 1.0), points: int = 9, approach=None, name: str = "task_flat") -> Task:
    """The position of a flat through ``point`` (3,) m with outward ``normal``, ``points`` touches on a
    disc of radius :data:`PLANE_RADIUS`, approached along ``approach`` (default -normal)."""
    n = _unit(normal, "the plane's normal")
    d = -n if approach is None else _unit(approach, "the approach direction")
    if int(points) < 3:
        raise InputError(f"a plane needs at least 3 points, got {int(points)}")
    shape = flat(name, point, n, FLAT_SIZE, FLAT_THICKNESS)
    r = shape.rotation
    k = np.arange(int(points)) + 0.5
    rho = PLANE_RADIUS * np.sqrt(k / int(points))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    p = np.asarray(point, float)
    surface = p + rho[:, None] * (np.cos(phi)[:, None] * r[:, 0] + np.sin(phi)[:, None] * r[:, 1])
    m = len(surface)
    plan = TouchPlan((name,) * m, surface, np.tile(n, (m, 1)), np.tile(d, (m, 1)))
    return Task("plane", plan, (shape,), float(p @ n), {"point": p, "normal": n, "approach": d})
