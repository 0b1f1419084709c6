"""The machines a calibration runs on, behind one small interface (:class:`TruthMachine`).

A machine runs quasi-statically at commanded motor coordinates and reports its sensors
(encoders and lasers, with or without their random noise) and the true positions of the
probe tip, the leg axes and the reference balls; a virtual master CMM measures such true
points with its noise.

* :class:`KinematicMachine`: a stand-in built on :func:`kinematics.forward` of a perturbed
  :class:`~kinematics.Geometry` with Gaussian sensors (numpy only).
* :class:`SimMachine`: the MuJoCo virtual machine (:class:`sim.machine.VirtualMachine`) with a
  :class:`sim.perturb.Perturbation`.

Reference balls: those of the MJCF (:mod:`sim.mjcf`, the one description of where they are;
the paper gives no dimensions):

* ``O`` (§5.3): the scene's ``ref_O``, on the base midway between the motors a and b.
* ``m_i`` (§5.4): geom ``ball_m_i`` on motor i's bracket, which translates with the carriage:
  ``m_i = p_i(z_i) + M_i`` (:func:`sim.mjcf.ball_m_offsets`).
* ``s_i`` (§5.4): geom ``ball_s_i`` on runner block i, which turns with the tetrahedron about
  the pivot: ``s_i = p_i + R_frame S_i`` (:func:`sim.mjcf.ball_s_offsets`, frame body
  coordinates), so ``|s_i - p_i|`` is constant and a sphere fit of s_i gives p_i.

The MuJoCo machine reads the balls off the simulated model; the stand-in applies the same
offsets to its kinematic pose.

Also the pose generators: :func:`pose_pool` (calibration candidates) and
:func:`held_out_poses` (evaluation tips in the paper's 100 mm design cube).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from errors.calibration import CalibrationData, calibrate, geometry_from_vector, geometry_vector
from kinematics import (Geometry, draw_errors, forward, home_pose, laser_readings, limit_violations,
                        random_configurations, singular_margin)

from ..exceptions import CalibrationInputError
from ..master_cmm import MasterCMM
from ..mjcf import ball_m_offsets, ball_s_offsets, reference_balls
from ..seeding import independent_seeds

__all__ = ["Readings", "TruthMachine", "KinematicMachine", "SimMachine",
           "pose_pool", "held_out_poses", "admissible"]


@dataclasses.dataclass(frozen=True, eq=False)
class Readings:
    """One batch of quasi-static configurations (n first).

    tip : (n, 3) m true tip · encoders, lasers : (n, 3) m sensor readings ·
    balls_m, balls_s : (n, 3, 3) m true centres of m_i and s_i (legs on axis -2) ·
    leg_axes : (n, 3, 3) true unit directions of the legs from the tip (what the CMM probes in §5.5).
    """

    tip: np.ndarray
    encoders: np.ndarray
    lasers: np.ndarray
    balls_m: np.ndarray
    balls_s: np.ndarray
    leg_axes: np.ndarray


class TruthMachine(Protocol):
    """What the calibration needs from a (virtual) machine."""

    nominal: Geometry
    sigma_cmm: float        # m, per coordinate of a master-CMM point
    sigma_laser: float      # m, random part of a laser reading
    sigma_encoder: float    # m, random part of an encoder reading
    ball_o: np.ndarray      # (3,) m, true centre of the reference ball O

    def run(self, motors, *, noise: bool = True, approach=None) -> Readings:
        """Readings at ``motors`` (n, 3), visited in order; ``approach`` +1 / -1: every configuration
        approached upward / downward (unidirectional positioning), None: each motor from its last move."""
        ...

    def cmm(self, points) -> np.ndarray: ...


class KinematicMachine:
    """Kinematic stand-in for the virtual machine: a true :class:`Geometry` and Gaussian sensors.

    Systematic part: ``truth`` (pivots, motor paths, dead distances, leg angles), which the
    micro-CMM does not know (it starts from ``nominal``). Random part: per-reading noise of
    the encoders (``sigma_encoder``, backlash em) and lasers (``sigma_laser``, ed), and the
    master CMM (``sigma_cmm`` per coordinate), all from one seeded generator.
    """

    def __init__(self, nominal: Geometry, truth: Geometry, *, sigma_cmm: float, sigma_laser: float,
                 sigma_encoder: float, rng: np.random.Generator):
        self.nominal, self.truth, self.rng = nominal, truth, rng
        self.sigma_cmm, self.sigma_laser, self.sigma_encoder = sigma_cmm, sigma_laser, sigma_encoder
        self.ball_o = reference_balls(nominal)["ref_O"]
        self._bracket = ball_m_offsets(nominal)
        self._runner = ball_s_offsets(nominal)

    @classmethod
    def draw(cls, nominal: Geometry, values: str, rng: np.random.Generator, *, noise_scale: float = 1.0):
        """A seeded machine from Table 1 column ``values``; every sigma is the table's
        :meth:`~kinematics.ErrorSources.standard_uncertainty` ``u(.)`` of its epsilon (epsilon/3,
        Eq 13; epsilon/sqrt(3) for a uniform table, whose systematic parts are then uniform).

        Systematic: pivot x, y by u(sqrt(es^2 + eb^2)), z by u(es) (the stand-in's geometry has
        no runner bores, so eb goes to the pivots); path slopes so the path's x and y deviate by
        u(eb) over the half stroke; dead distances by u(ed)/sqrt 2; leg angles by
        u(etheta)/l_home. Random (Gaussian sensor noise): lasers u(ed)/sqrt 2 (ed's variance split
        evenly between bias and noise), encoders u(em), master CMM accuracy/(3 sqrt 3) per
        coordinate (:class:`sim.master_cmm.MasterCMM`). ``noise_scale`` multiplies the random
        sensor parts.
        """
        t = nominal.error_table(values)
        u = t.standard_uncertainty

        def draw(sigma, n):
            return draw_errors(rng, sigma, t.distribution, size=n)

        v = geometry_vector(nominal).copy()
        sxy, sz = u(np.hypot(t.es, t.eb)), u(t.es)
        v[:9] += draw(np.tile([sxy, sxy, sz], 3), 9)
        v[9:15] += draw(u(t.eb) / nominal.half_stroke, 6)
        v[15:18] += draw(u(t.ed) / np.sqrt(2), 3)
        v[18:21] += draw(u(t.etheta) / nominal.home_leg_length, 3)
        truth = geometry_from_vector(nominal, v).with_changes(name=f"{nominal.name} (truth)")
        return cls(nominal, truth, sigma_cmm=MasterCMM.for_geometry(nominal).sigma,
                   sigma_laser=noise_scale * u(t.ed) / np.sqrt(2), sigma_encoder=noise_scale * u(t.em),
                   rng=rng)

    def truth_vector(self) -> np.ndarray:
        """The true 21 parameters (errors.calibration order)."""
        return geometry_vector(self.truth)

    def run(self, motors, *, noise: bool = True, approach=None) -> Readings:
        """As :class:`TruthMachine`'s; this machine has no backlash, so ``approach`` changes nothing."""
        if approach not in (None, 1, -1):
            raise CalibrationInputError(f"approach must be None, +1 or -1, got {approach!r}")
        z = np.asarray(motors, dtype=float)
        pose = forward(self.truth, z, strict=False, check_limits=False)
        if not np.all(pose.ok):
            raise CalibrationInputError(f"{int(np.sum(~pose.ok))} configurations have no solution")
        enc, las = z.copy(), laser_readings(self.truth, pose.lengths)
        if noise:
            enc = enc + self.rng.normal(0, self.sigma_encoder, enc.shape)
            las = las + self.rng.normal(0, self.sigma_laser, las.shape)
        balls_s = pose.pivots + np.einsum("nij,lj->nli", pose.rotation, self._runner)
        axes = (pose.pivots - pose.tip[:, None, :]) / pose.lengths[..., None]
        return Readings(tip=pose.tip, encoders=enc, lasers=las, balls_m=pose.pivots + self._bracket,
                        balls_s=balls_s, leg_axes=axes)

    def cmm(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return p + self.rng.normal(0, self.sigma_cmm, p.shape)


class SimMachine:
    """The MuJoCo virtual machine (:class:`sim.machine.VirtualMachine`) behind the TruthMachine interface.

    The sensors and the true tip and pivots come from the quasi-static runs of the perturbed
    model (``random=noise`` draws the perturbation's random parts), and so do the reference
    balls m_i, s_i (the model's geoms ``ball_m_i``, ``ball_s_i``); the master CMM (``cmm``:
    :class:`sim.master_cmm.MasterCMM`, volumetric 3 sigma = the accuracy) is added here.
    ``sigma_laser`` and ``sigma_encoder`` are the random parts the
    perturbation records for ed and em (rms over the legs).
    """

    def __init__(self, nominal: Geometry, perturbation, *, seed: int = 0, rng: np.random.Generator | None = None):
        from ..machine import VirtualMachine

        self.nominal, self.perturbation = nominal, perturbation
        if perturbation.seed is not None and seed == perturbation.seed:
            raise CalibrationInputError(f"the noise seed {seed} equals the perturbation's draw seed: the "
                                        "noise would repeat the drawn errors (use sim.seeding.independent_seeds)")
        self.vm = VirtualMachine(nominal, perturbation, seed=seed)
        self.rng = np.random.default_rng(independent_seeds(seed, 1, 7)[0]) if rng is None else rng
        self.master = MasterCMM.for_geometry(nominal, seed=int(self.rng.integers(2**31)))
        self.sigma_cmm = self.master.sigma

        def rms(source, key):
            v = [float(np.ravel(i.random[key])[0]) for i in perturbation.injections if i.source == source]
            return float(np.sqrt(np.mean(np.square(v)))) if v else 0.0

        self.sigma_laser, self.sigma_encoder = rms("ed", "bias"), rms("em", "gap")
        self.ball_o = reference_balls(nominal)["ref_O"]
        self._truth = None

    @classmethod
    def draw(cls, nominal: Geometry, values: str, rng: np.random.Generator, **kw):
        """A machine with :meth:`sim.perturb.Perturbation.draw` of ``values`` (seed from ``rng``)."""
        from ..perturb import Perturbation

        # the draw and the sensors' noise get independent streams (one seed for both would
        # repeat the drawn biases as the first noise values)
        draw_seed, noise_seed = independent_seeds(int(rng.integers(2 ** 31)), 2)
        return cls(nominal, Perturbation.draw(nominal, values, seed=draw_seed, **kw), seed=noise_seed, rng=rng)

    def run(self, motors, *, noise: bool = True, approach=None) -> Readings:
        """As :class:`TruthMachine`'s: the virtual machine's quasi-static runs, its backlash gaps at
        the side ``approach`` gives (:meth:`sim.machine.VirtualMachine.measure`)."""
        q = self.vm.measure(np.atleast_2d(motors), random=noise, approach=approach)
        legs = q.pivots_true - q.tip_true[:, None, :]
        axes = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
        ball = lambda kind: np.stack([q.balls[f"ball_{kind}_{leg}"] for leg in "abc"], axis=1)  # noqa: E731
        return Readings(tip=q.tip_true, encoders=q.encoders, lasers=q.lasers,
                        balls_m=ball("m"), balls_s=ball("s"), leg_axes=axes)

    def cmm(self, points) -> np.ndarray:
        return self.master.measure(points)

    def truth_vector(self, poses: int = 300) -> np.ndarray:
        """The 21 parameters that best describe this machine: a noise-free calibration (with the
        runner-bore offsets) on ``poses`` configurations; the perturbation's effects outside that
        model (backlash lag, probe offset, Abbé and cosine errors) are left in its residual,
        :attr:`model_error_m` (RMS tip residual, m)."""
        if self._truth is None:
            z = pose_pool(self.nominal, poses, np.random.default_rng(12345))
            r = self.run(z, noise=False)
            cal = calibrate(self.nominal, CalibrationData(r.encoders, r.lasers, r.tip, 1e-6, 1e-6), bore_offsets=True)
            self._truth, self.model_error_m = cal.vector, cal.residual_rms_tip
        return self._truth


# ---- poses ---------------------------------------------------------------------------------
def admissible(geometry: Geometry, z, margin=0.2):
    pose = forward(geometry, z, strict=False, check_limits=False)
    bad = np.any(np.stack(list(limit_violations(geometry, pose).values())), axis=0)
    with np.errstate(invalid="ignore"):
        return ~bad & (singular_margin(geometry, pose) > margin)


def pose_pool(geometry: Geometry, n: int, rng: np.random.Generator, *, span: float = 0.12) -> np.ndarray:
    """n admissible random motor configurations, uniform in [-span, span]^3 m (candidates)."""
    return random_configurations(geometry, rng, n, span=span, min_singular_margin=0.2)


def held_out_poses(geometry: Geometry, n: int, rng: np.random.Generator, *, edge: float = 0.100) -> np.ndarray:
    """Motors (n, 3) m for n random tips in the paper's design cube (edge 100 mm about home)."""
    from kinematics import inverse
    home = home_pose(geometry).tip
    z, ok = inverse(geometry, home + rng.uniform(-edge / 2, edge / 2, (n, 3)), strict=False)
    return z[ok]
