"""The real guides, joints and lasers of one virtual machine: seeded profiles and the engine's hook.

:class:`ComponentErrors` is one machine's draw of the machine file's components
(:mod:`kinematics.components`), every profile a :class:`kinematics.profiles.Profile` drawn from
its own stream of the machine's seed (so a profile does not change when another source is
added), per leg:

* ``straightness``: the guide's deviation across the motor path (e_r, e_t) m at the motor
  coordinate z_i; it moves the carriage, so the pivot and the bracket's ball m_i;
* ``pitch_yaw``: the carriage's rotation about e_t (pitch) and e_r (yaw), rad, at z_i, about the
  encoder's read head: the pivot moves by ``(R - I) a`` (a the Abbe offset), the ball m_i by
  ``(R - I)(a + M_i)``;
* ``runout``: the spherical joint's centre displaced by a 3-vector (world axes, m) that depends on
  the joint's rotation (the frame's rotation vector from home, rad): the pivot moves, the
  carriage's ball m_i does not;
* ``linearity``: an error (m) added to laser i's reading, a function of the reading.

:class:`ComponentHook` realises them in :meth:`sim.engine.Engine.measure`: before each
configuration's solve the guide offsets at its motor coordinates are written into the pivot
sites and the balls m_i; the run-out, which depends on the rotation the solve finds, by a fixed
point around the solve (solve, set the run-out at the solved rotation, solve again, until the
run-out changes by less than :data:`RUNOUT_TOL`: micrometres of run-out converge in two or three
solves); after the sensors the lasers' readings get their linearity error. Quasi-static runs
only (a dynamic run does not hold them). On the elastic frame the same edits wrap its equilibrium
solve; each joint's run-out is taken at its own runner's rotation (the frame's rotation times its
leg's bend, 0.1-0.3 mrad: about a nanometre of run-out, measured 1.4-1.5 nm at three of the 30
points, ``tests/test_components.py``), which on the rigid frame is the frame's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import LEGS, Geometry, Profile, guide_frames

from . import edits
from .exceptions import SimError, SimInputError
from .mjcf import ball_m_offsets
from .quaternions import quat_multiply
from .seeding import independent_seeds

__all__ = ["COMPONENT_SOURCES", "ComponentErrors", "ComponentHook", "RUNOUT_TOL", "rotation_vector"]

#: the component sources, in draw order (each its own stream of the machine's seed)
COMPONENT_SOURCES = ("straightness", "pitch_yaw", "runout", "linearity")
RUNOUT_TOL = 1e-14  # m: the run-out fixed point stops when the run-out changes by less
_MAX_FIXED_POINT = 12
_STREAM = 0x636F6D70  # the key of the components' streams ("comp")


def rotation_vector(q) -> np.ndarray:
    """The rotation vector (3,) rad of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in np.ravel(q))
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return np.zeros(3)
    angle = 2.0 * math.atan2(s, w)
    return np.array([x, y, z]) * (angle / s)


def _specs(geometry: Geometry, source: str):
    c = geometry.components
    spec = {"straightness": c.guides, "pitch_yaw": c.guides, "runout": c.joints, "linearity": c.linearity}[source]
    if spec is None:
        section = {"straightness": "guides", "pitch_yaw": "guides", "runout": "joints",
                   "linearity": "lasers.linearity"}[source]
        raise SimInputError(f"source {source!r} needs the machine file's [{section}] section, which "
                            f"{geometry.source or 'this geometry'} lacks")
    return spec


def _draw(geometry: Geometry, source: str, rng, scale: float) -> Profile:
    s = _specs(geometry, source)
    if source == "straightness":
        return Profile.draw(rng, np.full(2, scale * s.straightness / 3), s.straightness_wavelength, s.terms)
    if source == "pitch_yaw":
        return Profile.draw(rng, scale * np.array([s.pitch, s.yaw]) / 3, s.angular_wavelength, s.terms)
    if source == "runout":
        return Profile.draw(rng, np.full(3, scale * s.runout / 3), s.wavelength, s.terms, dim_in=3)
    return Profile.draw(rng, scale * s.linearity / 3, s.wavelength, s.terms)


@dataclasses.dataclass(frozen=True, eq=False)
class ComponentErrors:
    """One machine's guides, joints and lasers (module docstring).

    profiles : {source: (3,) tuple of Profile, legs a, b, c} for the drawn sources · frames
    (3, 3, 3) the guide frames (columns e_r, e_t, e_z) · abbe (3, 3) m the Abbe arms (pivot minus
    read head) in world axes · ball_m (3, 3) m the balls m_i relative to the pivots · seed ·
    scale {source: factor} applied to the machine file's epsilons.
    """

    profiles: dict
    frames: np.ndarray
    abbe: np.ndarray
    ball_m: np.ndarray
    seed: int | None = None
    scale: dict = dataclasses.field(default_factory=dict)

    @property
    def sources(self) -> tuple:
        return tuple(s for s in COMPONENT_SOURCES if s in self.profiles)

    @classmethod
    def draw(cls, geometry: Geometry, seed: int, sources=COMPONENT_SOURCES, *, scale=None) -> "ComponentErrors":
        """The components ``sources`` of machine ``seed`` from the machine file's sections;
        ``scale`` {source: factor} multiplies their epsilons (1 by default). Source s of leg i comes
        from the stream ``independent_seeds(seed, 1, key, s, i)``: the same seed gives the same
        profiles whatever else is drawn."""
        scale = dict(scale or {})
        for k in list(sources) + list(scale):
            if k not in COMPONENT_SOURCES:
                raise SimInputError(f"unknown component source {k!r}; expected one of {COMPONENT_SOURCES}")
        profiles = {}
        for si, src in enumerate(COMPONENT_SOURCES):
            if src not in sources:
                continue
            f = float(scale.get(src, 1.0))
            if not (math.isfinite(f) and f >= 0):
                raise SimInputError(f"scale[{src!r}] must be finite and >= 0, got {scale[src]!r}")
            profiles[src] = tuple(_draw(geometry, src, np.random.default_rng(independent_seeds(seed, 1, _STREAM, si, i)[0]), f)
                                  for i in range(3))
        frames = guide_frames(geometry)
        g = geometry.components.guides
        arm = np.zeros(3) if g is None else np.asarray(g.abbe_offset, float)
        return cls(profiles=profiles, frames=frames, abbe=np.einsum("icj,j->ic", frames, arm),
                   ball_m=ball_m_offsets(geometry), seed=int(seed), scale=scale)

    # ---- the profiles at a configuration -------------------------------------------------------
    def guide(self, motors) -> tuple[np.ndarray, np.ndarray]:
        """Offsets (n, 3, 3) m of the pivots and of the balls m_i at motor coordinates ``motors``
        (n, 3): the guides' straightness and the carriages' rotation about the read heads."""
        z = np.atleast_2d(np.asarray(motors, dtype=float))
        n = len(z)
        piv, ball = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
        s, a = self.profiles.get("straightness"), self.profiles.get("pitch_yaw")
        for i in range(3):
            er, et = self.frames[i][:, 0], self.frames[i][:, 1]
            if s is not None:
                d = s[i](z[:, i])  # (n, 2)
                shift = d[:, :1] * er + d[:, 1:] * et
                piv[:, i] += shift
                ball[:, i] += shift
            if a is not None:
                ang = a[i](z[:, i])  # (n, 2): pitch about e_t, yaw about e_r
                theta = ang[:, :1] * et + ang[:, 1:] * er
                piv[:, i] += _rotated(theta, self.abbe[i]) - self.abbe[i]
                arm = self.abbe[i] + self.ball_m[i]
                ball[:, i] += _rotated(theta, arm) - arm
        return piv, ball

    def guide_values(self, motors) -> dict:
        """The guide profiles at ``motors`` (n, 3): {"straightness": (n, 3, 2) m (e_r, e_t),
        "pitch_yaw": (n, 3, 2) rad} for the drawn ones."""
        z = np.atleast_2d(np.asarray(motors, dtype=float))
        return {src: np.stack([self.profiles[src][i](z[:, i]) for i in range(3)], axis=1)
                for src in ("straightness", "pitch_yaw") if src in self.profiles}

    def runout(self, rotation) -> np.ndarray:
        """Run-out (..., 3, 3) m of the three joints at the joint rotation vector(s) (..., 3) rad."""
        p = self.profiles.get("runout")
        w = np.asarray(rotation, dtype=float)
        if p is None:
            return np.zeros(w.shape[:-1] + (3, 3))
        return np.stack([p[i](w) for i in range(3)], axis=-2)

    def joint_runout(self, rotations) -> np.ndarray:
        """Run-out (..., 3, 3) m of the three joints, each at its own rotation vector: ``rotations``
        (..., 3 joints, 3) rad (the elastic frame: each joint turns with its runner)."""
        p = self.profiles.get("runout")
        w = np.asarray(rotations, dtype=float)
        if p is None:
            return np.zeros(w.shape)
        return np.stack([p[i](w[..., i, :]) for i in range(3)], axis=-2)

    def linearity(self, readings) -> np.ndarray:
        """Linearity error (..., 3) m of the three lasers at their readings (..., 3) m."""
        p = self.profiles.get("linearity")
        r = np.asarray(readings, dtype=float)
        if p is None:
            return np.zeros(r.shape)
        return np.stack([p[i](r[..., i])[..., 0] for i in range(3)], axis=-1)

    def to_dict(self) -> dict:
        return {"seed": self.seed, "sources": list(self.sources), "scale": dict(self.scale),
                "abbe_arm_m": self.abbe.tolist(),
                "profiles": {s: [p.to_dict() for p in v] for s, v in self.profiles.items()}}

    def describe(self) -> str:
        return (f"components {', '.join(self.sources)} (seed {self.seed}): guides' straightness and pitch/yaw "
                "at each motor coordinate (the carriage about its read head), joints' run-out at the frame's "
                "rotation, lasers' linearity at their readings")


def _rotated(theta, v) -> np.ndarray:
    """R(theta) v for rotation vectors theta (n, 3) (Rodrigues), v (3,)."""
    a = np.linalg.norm(theta, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(a > 0, theta / np.where(a > 0, a, 1.0), 0.0)
    kv = np.cross(k, v)
    return v * np.cos(a) + kv * np.sin(a) + k * (k @ v)[:, None] * (1 - np.cos(a))


class ComponentHook:
    """The per-configuration realisation of a :class:`ComponentErrors` in the engine (module docstring):
    ``before(k)``, ``solve(work, njinv, has)``, ``after(sensordata)`` around each configuration k of
    the batch at ``motors`` (n, 3)."""

    def __init__(self, comp: ComponentErrors, m, d, lay, ids, motors):
        self.comp, self.m, self.d, self.lay, self.ids = comp, m, d, lay, ids
        self.piv = np.array([ids["site"][f"pivot_{leg}"] for leg in LEGS])
        self.balls = np.array([ids["geom"][f"ball_m_{leg}"] for leg in LEGS])
        self.guide_piv, self.guide_ball = comp.guide(motors)
        self.has_runout = "runout" in comp.profiles
        self.has_linearity = "linearity" in comp.profiles
        self.fq = lay.frame_q
        home = np.asarray(m.qpos0[self.fq + 3:self.fq + 7], float)
        conj = np.array([1.0, -1.0, -1.0, -1.0])
        self.home_conj = home * conj
        # the elastic frame: each joint turns with its runner, i.e. with its leg body (the frame's
        # rotation times the leg's bend); home: the frame at home, the hinges straight
        el = getattr(lay, "elastic", None)
        self.leg_body = None if el is None else np.asarray(el.leg_body, int)
        self.leg_home_conj = None if el is None else np.stack(
            [quat_multiply(home, m.body_quat[b]) * conj for b in self.leg_body])
        self.k = 0
        self.base_piv = self.base_ball = self.guided = None
        self.now = np.zeros((3, 3))
        self.fixed_point = 0  # solves of the last configuration's run-out fixed point

    def before(self, k: int) -> None:
        """Configuration k's guide offsets, added to what the sites hold (systematic and random edits)."""
        m = self.m
        self.k = k
        self.base_piv, self.base_ball = m.site_pos[self.piv].copy(), m.geom_pos[self.balls].copy()
        for i, leg in enumerate(LEGS):
            edits.guide_carriage(m, self.ids, leg, self.guide_piv[k, i], self.guide_ball[k, i])
        self.guided = m.site_pos[self.piv].copy()
        self.now = np.zeros((3, 3))

    def rotation(self) -> np.ndarray:
        """The joints' rotation: the frame's rotation vector from home (3,) rad."""
        return rotation_vector(quat_multiply(self.d.qpos[self.fq + 3:self.fq + 7], self.home_conj))

    def joint_rotations(self) -> np.ndarray:
        """Each joint's rotation vector from home (3 joints, 3) rad: the frame's on the rigid frame,
        its runner's (the leg body's world orientation, after the solve's kinematics) on the
        elastic frame."""
        if self.leg_body is None:
            return np.broadcast_to(self.rotation(), (3, 3))
        xq = self.d.xquat
        return np.stack([rotation_vector(quat_multiply(xq[b], c)) for b, c in zip(self.leg_body, self.leg_home_conj)])

    def _runout_now(self) -> np.ndarray:
        if self.leg_body is None:
            return self.comp.runout(self.rotation())
        return self.comp.joint_runout(self.joint_rotations())

    def solve(self, work, njinv, has) -> tuple[float, int]:
        """The configuration's solve, with the run-out's fixed point around it: ``(residual, iterations)``."""
        res, it = work.solve(njinv, has)
        self.fixed_point = 0
        if not self.has_runout:
            return res, it
        m = self.m
        for n in range(_MAX_FIXED_POINT):
            ro = self._runout_now()
            if np.max(np.abs(ro - self.now)) <= RUNOUT_TOL:
                self.fixed_point = n
                return res, it
            self.now = ro
            m.site_pos[self.piv] = self.guided
            for i, leg in enumerate(LEGS):
                edits.joint_runout(m, self.ids, leg, ro[i])
            res, more = work.solve(njinv, has)
            it += more
        change = np.max(np.abs(self._runout_now() - self.now))
        raise SimError(f"the run-out fixed point did not converge in {_MAX_FIXED_POINT} solves (last change "
                       f"{change:.3g} m)")

    def after(self, sensordata) -> None:
        """Add the lasers' linearity to the readings (``sensordata`` (nsensordata,), in place) and
        restore the pivot sites and the balls."""
        if self.has_linearity:
            las = self.lay.las
            sensordata[las] = edits.laser_linearity(sensordata[las], self.comp.linearity(sensordata[las]))
        self.m.site_pos[self.piv] = self.base_piv
        self.m.geom_pos[self.balls] = self.base_ball
        self.base_piv = self.base_ball = None
