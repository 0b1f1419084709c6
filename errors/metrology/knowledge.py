"""What is known about a machine, as a virtual CMM samples it (ISO/TS 15530-4).

A :class:`MachineKnowledge` is the geometry the measuring model uses (the nominal machine, or
a calibrated one) and the distribution of the machine's true state about it: the covariance of
the 21 geometric parameters (:data:`errors.calibration.GEOMETRY_PARAMETER_NAMES`), the random
parts of each reading (laser, encoder), the probe's pre-travel variation per touch, a
systematic offset of the ball centre from the apex, and a length error common to the three
lasers. One trial draws one machine (the systematic parts, once for all touches of the task)
and the random parts per touch; :meth:`MachineKnowledge.point_errors` gives the recorded
centre's error, estimate minus truth, for every touch of every trial, exactly (no
linearisation): the sensors the machine reads at a touch are those the measuring model maps
onto the touch centre (``kinematics.inverse`` of the model's geometry), and the true position
for those readings is the trilateration of the drawn machine's pivots and lengths. The
error field varies over micrometres of position by parts in 1e5, so the error at the nominal
touch centre is the error at the true one.

Two states (u(x) = :meth:`kinematics.ErrorSources.standard_uncertainty` of a Table 1 value x,
x/3 for the normal distribution, Eq 13):

* ``nominal`` (:meth:`MachineKnowledge.from_table`): an uncalibrated machine, measured with the
  nominal geometry; Table 1 column ``values`` as the twin draws it (:mod:`sim.perturb`): pivot
  centres u(es) per coordinate; dead distances (laser bias) u(ed) sqrt(1 - f_ed) and laser
  noise u(ed) sqrt(f_ed) per reading, f_ed the laser's random share (0.5, as the twin's
  default); the motors' backlash (below) with u(em); leg angles u(etheta)/l_home (no effect in the
  encoder mode); the probe ball's offset from the apex u(ep) per axis and its pre-travel
  variation u(ep) per touch; Abbe and cosine errors as one common length error
  u(sqrt(eab^2 + ecos^2)). Not included: the runner-bore offsets eb, whose effect on the
  encoder mode is second order (|o|^2 / 2 l, 2e-10 m at the actual 40 um; the analytic model's
  bore-offset parameters are zero to first order in this mode, :mod:`errors.model`), and
  motor-path slopes (not in Table 1).
* ``calibrated`` (:meth:`MachineKnowledge.from_calibration`): the calibrated geometry and the
  calibration's 21 x 21 covariance (``tetracmm calibrate --out``), the readings' random parts
  the backlash (as above) and the pre-travel variation; the ball offset and common length errors are absorbed by the
  calibration (the master CMM measured the ball centre; a common length error is a dead
  distance).

The backlash (Table 1's em). Physics: a motor's nut has a gap; while the motor drives, the
carriage (and the pivot on it) is pushed from behind, so it lags the encoder by half the gap h
along the motor's direction of motion s = +-1: the pivot's true height is ``z - s h``. The sign
is known for every touch (the machine commands the approach: s is the sign of the motor's move
from the touch's start, contact centre - L d, to its recorded centre, through the measuring
model's inverse kinematics; :meth:`MachineKnowledge.motor_motion`); h >= 0 is one unknown value
per motor and machine, with the known distribution the twin draws it from
(:meth:`sim.perturb.Perturbation.draw`: h = |x|, x of standard deviation u(em) sqrt(1 - f_em)
from the table's distribution, f_em the random share, 0.5 as the twin's default), plus a random
part per reading of u(em) sqrt(f_em). So the lag is a known systematic effect with an uncertain
size: the virtual CMM draws h once per trial (one machine) and applies it with each touch's sign.
Per GUM, the task's mean error over the trials (which holds E[h] = sqrt(2/pi) u(em) sqrt(1 - f_em)
for the normal table, sqrt(3)/2 times it for the uniform one) is the correction the estimate
applies (:mod:`.uncertainty`: the estimate is the measured value less the mean error), and the
spread of h about its mean (and its correlation over the touches, one h for all) is in u. A
zero-mean per-reading noise of rms u(em) in its place leaves the mean lag uncorrected (a bias of
the sphere's diameter, -0.56 um with the actual values, 0.06 u) and averages the lag down
over touches where it is common (the plane's, all approached downwards).

A calibration sees the lag too. Posed with each motor arriving from its last move, its encoder
readings carry +-h from pose to pose, which its model does not hold: for the design values
(lasers read to 0.07 nm after averaging) the laser residuals were 1.2-2.4 times their noise and
the parameters' errors twice their covariance (a Mahalanobis distance per parameter of 2.4 over
10 machines). Posed with every pose approached from one side (unidirectional positioning,
``sim.calibration.full_calibration(approach=+1)``), the lag is one constant offset per motor
along its path, which the pivots' positions absorb exactly (0.88). The calibrated geometry then holds the lag of
that side: ``backlash_reference`` +1, and a touch moving along s lags by (s - 1) h, 0 upward
and 2h downward.

The inputs are drawn with these standard deviations from the Table 1 column's
``distribution`` (:func:`kinematics.draw_errors`: normal, or uniform on +- sqrt(3) sigma) in
the nominal state, whose covariance is diagonal; the calibrated state's parameters (a least
-squares estimate's covariance) and readings are Gaussian. numpy and kinematics only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import DISTRIBUTIONS, Geometry, draw_errors, forward, inverse, laser_readings, readonly, trilaterate

from ..calibration.model import GEOMETRY_PARAMETER_NAMES, geometry_vector, parameter_scale
from ..exceptions import InputError

__all__ = ["MachineKnowledge", "STATES", "DEFAULT_LASER_RANDOM_SHARE", "DEFAULT_BACKLASH_RANDOM_SHARE",
           "backlash_sigmas", "MOTION_STEP"]

STATES = ("nominal", "calibrated")
#: the twin's default random share of ed (sim.perturb.DEFAULT_RANDOM_SHARE["ed"]; a test checks it)
DEFAULT_LASER_RANDOM_SHARE = 0.5
#: the twin's default random share of em (sim.perturb.DEFAULT_RANDOM_SHARE["em"]; a test checks it)
DEFAULT_BACKLASH_RANDOM_SHARE = 0.5
#: m, the step back along the approach that gives the motors' direction of motion when a touch's
#: start is not given (:meth:`MachineKnowledge.point_errors`)
MOTION_STEP = 1e-5


def backlash_sigmas(em_sigma: float, random_share: float = DEFAULT_BACKLASH_RANDOM_SHARE) -> dict:
    """``{"sigma_encoder": u sqrt(f), "sigma_backlash": u sqrt(1 - f)}`` for the backlash's standard
    uncertainty u = u(em) and its random share f (module docstring): the keywords of
    :class:`MachineKnowledge`'s encoder terms."""
    if not (math.isfinite(em_sigma) and em_sigma >= 0):
        raise InputError(f"the backlash's standard uncertainty must be finite and >= 0, got {em_sigma}")
    if not 0.0 <= random_share <= 1.0:
        raise InputError(f"the backlash's random share must lie in [0, 1], got {random_share}")
    return {"sigma_encoder": em_sigma * math.sqrt(random_share),
            "sigma_backlash": em_sigma * math.sqrt(1.0 - random_share)}


@dataclasses.dataclass(frozen=True, eq=False)
class MachineKnowledge:
    """The state of knowledge of a machine (module docstring); SI units.

    Attributes
    ----------
    geometry : Geometry          the measuring model's geometry
    covariance : (21, 21)        of the true parameters about ``geometry_vector(geometry)``
    sigma_laser, sigma_encoder : m   random part of each reading
    sigma_backlash : m           the backlash lag's systematic draw: h = |x| per motor and machine,
                                 x of this standard deviation; the lag is h along the motion
    backlash_reference : 0, +1 or -1   the direction of motion whose lag the geometry already holds:
                                 0 none (the nominal geometry), +1 / -1 a calibration whose poses were
                                 all approached upward / downward (its pivot heights absorbed -h / +h);
                                 the lag at a touch moving along s is then (s - reference) h
    sigma_pretravel : m          pre-travel variation per touch (along the approach)
    sigma_ball : m               systematic ball-centre offset per axis
    sigma_common_length : m      systematic length error common to the three lasers
    state : "nominal" | "calibrated"
    label : str                  where it came from
    distribution : "normal" | "uniform"   of every input's draw (a uniform one needs a diagonal
                                 covariance: independent parameters)
    """

    geometry: Geometry
    covariance: np.ndarray
    sigma_laser: float
    sigma_encoder: float
    sigma_pretravel: float
    sigma_ball: float = 0.0
    sigma_common_length: float = 0.0
    sigma_backlash: float = 0.0
    state: str = "nominal"
    label: str = ""
    distribution: str = "normal"
    backlash_reference: float = 0.0

    def __post_init__(self):
        cov = np.array(self.covariance, dtype=float)
        if cov.shape != (21, 21) or not np.all(np.isfinite(cov)):
            raise InputError(f"the parameter covariance must be a finite 21 x 21 matrix, got shape {cov.shape}")
        d = np.sqrt(np.abs(np.diag(cov)))
        # a calibration's inverse normal matrix is symmetric only to its rounding, amplified by its
        # condition (correlations near 1 in the design values: 2e-6 of sqrt(C_ii C_jj) was seen)
        if np.any(np.abs(cov - cov.T) > 1e-4 * np.outer(d, d) + 1e-300):
            raise InputError("the parameter covariance is not symmetric")
        cov = readonly(0.5 * (cov + cov.T))
        object.__setattr__(self, "covariance", cov)
        for k in ("sigma_laser", "sigma_encoder", "sigma_pretravel", "sigma_ball", "sigma_common_length",
                  "sigma_backlash"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{k} must be finite and >= 0, got {v}")
        if self.state not in STATES:
            raise InputError(f"state must be one of {STATES}, got {self.state!r}")
        if self.backlash_reference not in (0, 1, -1):
            raise InputError(f"backlash_reference must be 0, +1 or -1, got {self.backlash_reference!r}")
        object.__setattr__(self, "backlash_reference", float(self.backlash_reference))
        if self.distribution not in DISTRIBUTIONS:
            raise InputError(f"distribution must be one of {DISTRIBUTIONS}, got {self.distribution!r}")
        diagonal = not np.any(cov - np.diag(np.diag(cov)))
        if diagonal:  # independent parameters: each its own draw
            if np.any(np.diag(cov) < 0):
                raise InputError("the parameter covariance is not positive semi-definite")
            root = np.diag(np.sqrt(np.diag(cov)))
        else:
            if self.distribution != "normal":
                raise InputError(f"a {self.distribution} draw needs independent parameters (a diagonal covariance)")
            s = parameter_scale(self.geometry)  # metre equivalents: a well-conditioned square root
            w, v = np.linalg.eigh(cov * np.outer(s, s))
            if w[0] < -1e-9 * max(w[-1], 1e-300):
                raise InputError("the parameter covariance is not positive semi-definite")
            root = (v * np.sqrt(np.clip(w, 0, None))) / s[:, None]
        object.__setattr__(self, "_root", readonly(root))

    # ---- construction -----------------------------------------------------------------------
    @classmethod
    def from_table(cls, geometry: Geometry, values: str = "actual", *,
                   laser_random_share: float = DEFAULT_LASER_RANDOM_SHARE,
                   backlash_random_share: float = DEFAULT_BACKLASH_RANDOM_SHARE) -> "MachineKnowledge":
        """An uncalibrated machine: Table 1 column ``values`` (module docstring)."""
        if not 0.0 <= laser_random_share <= 1.0:
            raise InputError(f"laser_random_share must lie in [0, 1], got {laser_random_share}")
        t = geometry.error_table(values)
        u = t.standard_uncertainty  # the one epsilon -> sigma rule
        l_home = geometry.home_leg_length
        var = np.zeros(21)
        var[:9] = u(t.es) ** 2
        var[15:18] = u(t.ed) ** 2 * (1.0 - laser_random_share)
        var[18:21] = (u(t.etheta) / l_home) ** 2
        return cls(geometry, np.diag(var), sigma_laser=u(t.ed) * math.sqrt(laser_random_share),
                   **backlash_sigmas(u(t.em), backlash_random_share), sigma_pretravel=u(t.ep), sigma_ball=u(t.ep),
                   sigma_common_length=u(math.hypot(t.eab, t.ecos)), state="nominal",
                   label=f"uncalibrated, Table 1 {values} values", distribution=t.distribution)

    @classmethod
    def from_calibration(cls, geometry: Geometry, covariance, *, sigma_laser: float, sigma_encoder: float,
                         sigma_pretravel: float, sigma_backlash: float = 0.0, backlash_reference: float = 0.0,
                         label: str = "calibrated") -> "MachineKnowledge":
        """A calibrated machine: its geometry and the calibration's parameter covariance (21, 21); the
        encoders' terms as :func:`backlash_sigmas` gives them; ``backlash_reference`` the direction
        every calibration pose was approached from (0: each from its last move)."""
        return cls(geometry, np.asarray(covariance, float), sigma_laser=sigma_laser, sigma_encoder=sigma_encoder,
                   sigma_pretravel=sigma_pretravel, sigma_backlash=sigma_backlash, state="calibrated", label=label,
                   backlash_reference=backlash_reference)

    def to_dict(self) -> dict:
        return {"state": self.state, "label": self.label, "parameters": list(GEOMETRY_PARAMETER_NAMES),
                "vector": geometry_vector(self.geometry).tolist(), "covariance": self.covariance.tolist(),
                "sigma_laser_m": self.sigma_laser, "sigma_encoder_m": self.sigma_encoder,
                "sigma_pretravel_m": self.sigma_pretravel, "sigma_ball_m": self.sigma_ball,
                "sigma_common_length_m": self.sigma_common_length, "sigma_backlash_m": self.sigma_backlash,
                "backlash_reference": self.backlash_reference,
                "distribution": self.distribution}

    # ---- sampling -----------------------------------------------------------------------------
    def readings(self, centres):
        """The sensors (encoders, lasers) (n, 3) m that the measuring model maps onto ``centres``
        (n, 3) m; raises :class:`kinematics.OutOfWorkspace` where the machine cannot go."""
        c = np.atleast_2d(np.asarray(centres, dtype=float))
        z = inverse(self.geometry, c)
        pose = forward(self.geometry, z, check_limits=False)
        return z, laser_readings(self.geometry, pose.lengths)

    def motor_motion(self, starts, centres) -> np.ndarray:
        """The motors' directions of motion (n, 3), +1 up, -1 down (0: not moving), of touches moving
        the ball centre from ``starts`` to ``centres`` (n, 3) m, by the measuring model's inverse
        kinematics (the motors the machine commands)."""
        a = inverse(self.geometry, np.atleast_2d(np.asarray(starts, dtype=float)), check_limits=False)
        b = inverse(self.geometry, np.atleast_2d(np.asarray(centres, dtype=float)), check_limits=False)
        return np.sign(b - a)

    def point_errors(self, centres, approach, rng: np.random.Generator, trials: int, readings=None,
                     motion=None) -> np.ndarray:
        """Errors (trials, n, 3) m, estimate - truth, of the centres (n, 3) m recorded by touches
        along ``approach`` (n, 3) (unit) for ``trials`` machines drawn from this knowledge.
        ``motion`` (n, 3): the motors' directions of motion (:meth:`motor_motion` from each touch's
        start); None: from a step of :data:`MOTION_STEP` back along the approach."""
        c = np.atleast_2d(np.asarray(centres, dtype=float))
        d = np.atleast_2d(np.asarray(approach, dtype=float))
        z, r = self.readings(c) if readings is None else readings
        m, n = int(trials), len(c)
        if motion is None:
            motion = self.motor_motion(c - MOTION_STEP * d, c) if self.sigma_backlash else np.zeros((n, 3))
        s = np.asarray(motion, dtype=float)
        if s.shape != (n, 3):
            raise InputError(f"motion must have shape ({n}, 3), got {s.shape}")
        unit = self._unit(rng)
        v = geometry_vector(self.geometry) + unit((m, 21)) @ self._root.T
        home = v[:, :9].reshape(m, 1, 3, 3)
        direction = np.ones((m, 1, 3, 3))
        direction[..., :2] = v[:, 9:15].reshape(m, 1, 3, 2)
        dead = v[:, 15:18].reshape(m, 1, 3)
        # the machine read (z, r); the truth behind those readings: reading minus its noise. (The
        # arrays (trials, n, ...) are worked in place: the same operations, fewer passes.)
        motor = unit((m, n, 3))
        motor *= self.sigma_encoder
        np.subtract(z, motor, out=motor)  # z - sigma_encoder N
        if self.sigma_backlash:  # h: one per motor and machine, >= 0; the pivot lags its encoder by s h,
            # less the lag the geometry holds (backlash_reference)
            motor -= (s - self.backlash_reference) * (self.sigma_backlash * np.abs(unit((m, 1, 3))))
        reading = unit((m, n, 3))
        reading *= self.sigma_laser
        np.subtract(r, reading, out=reading)  # r - sigma_laser N
        common = self.sigma_common_length * unit((m, 1, 1))  # the lasers read long by it
        pivots = np.multiply(motor[..., :, None], direction)
        pivots += home  # home + motor direction
        lengths = np.add(dead, reading, out=reading)
        lengths -= common
        true, ok = trilaterate(pivots, lengths, strict=False)
        if not np.all(ok):
            raise InputError(f"{int(np.sum(~ok))} drawn machines have no tip at a touch: the knowledge's "
                             "spread is too large for the measuring model")
        true += self.sigma_ball * unit((m, 1, 3))
        err = np.subtract(c, true, out=true)
        err += self.sigma_pretravel * unit((m, n, 1)) * d
        return err

    def _unit(self, rng: np.random.Generator):
        """Draws of zero mean and unit variance from :attr:`distribution`: ``unit(shape)``."""
        if self.distribution == "normal":
            return rng.standard_normal
        return lambda shape: draw_errors(rng, 1.0, self.distribution, size=shape)
