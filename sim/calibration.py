"""Calibration of a (virtual) micro-CMM: the paper's procedure (§5.3-5.6) and the full calibration.

The machine being calibrated is anything with the :class:`TruthMachine` interface: it
runs quasi-statically at commanded motor coordinates and reports its sensors (encoders and
lasers, with or without their random noise) and the true positions of the probe tip and of
the reference balls; a virtual master CMM measures such true points with its noise.
:class:`KinematicMachine` is a stand-in built on :func:`kinematics.forward` of a perturbed
:class:`~kinematics.Geometry` (numpy only); the MuJoCo virtual machine plugs in behind the
same interface.

Reference balls (a documented rigid model; the paper gives no dimensions):

* ``O`` (§5.3): fixed on the lower frame midway between the motors a and b,
  :data:`BALL_O_HEIGHT` below the pivots.
* ``m_i`` (§5.4): on motor i's bracket, which translates with the carriage:
  ``m_i = p_i(z_i) + M_i``, ``M_i`` = :data:`BRACKET_OFFSET` radially out and down.
* ``s_i`` (§5.4): on runner block i, which turns with the tetrahedron about the pivot:
  ``s_i = p_i + R_frame S``, ``S`` = :data:`RUNNER_OFFSET` in the frame's body coordinates
  (so ``|s_i - p_i|`` is constant and a sphere fit of s_i gives p_i).

The procedure (:func:`paper_procedure`) and the full calibration (:func:`full_calibration`)
return the calibrated :class:`~kinematics.Geometry` and every identified value with its
uncertainty; :func:`evaluate` measures the micro-CMM's error against the truth on held-out
poses. The pay-off study over many seeded machines is in :mod:`sim.calibration_study`.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from errors.fitting import fit_line, fit_sphere
from errors.identification import (PARAMETER_NAMES, CalibrationData, Calibration, calibrate,
                                   geometry_vector, predicted_tip_covariance, select_poses)
from kinematics import Geometry, forward, measure, trilateration_jacobians
from kinematics.exceptions import TetracmmError
from kinematics.mechanism import limit_violations, singular_margin

__all__ = ["CalibrationInputError", "Readings", "TruthMachine", "KinematicMachine", "SimMachine", "PaperResult",
           "paper_procedure", "full_calibration", "evaluate", "Evaluation", "pose_pool",
           "held_out_poses", "noise_floor", "BALL_O_HEIGHT", "BRACKET_OFFSET", "RUNNER_OFFSET"]

BALL_O_HEIGHT = 0.40          # m below the home pivots
BRACKET_OFFSET = (0.040, -0.030)  # m: radially outward, vertical
RUNNER_OFFSET = np.array([0.0, 0.035, 0.0])  # m in the frame's body coordinates (about the leg)


class CalibrationInputError(TetracmmError):
    """Bad settings for a calibration run (too few positions, poses outside the workspace)."""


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

    def run(self, motors, *, noise: bool = True) -> Readings: ...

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
        mid = 0.5 * (truth.pivot_home[0] + truth.pivot_home[1])
        self.ball_o = np.array([mid[0], mid[1], truth.pivot_home[:, 2].mean() - BALL_O_HEIGHT])
        radial = truth.pivot_home[:, :2] / np.linalg.norm(truth.pivot_home[:, :2], axis=1, keepdims=True)
        self._bracket = np.column_stack([BRACKET_OFFSET[0] * radial, np.full(3, BRACKET_OFFSET[1])])

    @classmethod
    def draw(cls, nominal: Geometry, table: str, rng: np.random.Generator, *, noise_scale: float = 1.0):
        """A seeded machine from Table 1 column ``table`` (sigma = epsilon/3, Eq 13).

        Systematic: pivot x, y by sqrt(es^2 + eb^2)/3, z by es/3; path slopes so the path's x
        and y deviate by eb/3 over the half stroke; dead distances by ed/(3 sqrt 2); leg angles
        by etheta/(3 l_home). Random: lasers ed/(3 sqrt 2) (ed's variance split evenly between
        bias and noise), encoders em/3, master CMM accuracy/3. ``noise_scale`` multiplies the
        random sensor parts.
        """
        t = nominal.error_table(table)
        v = geometry_vector(nominal).copy()
        sxy, sz = np.hypot(t.es, t.eb) / 3, t.es / 3
        v[:9] += rng.normal(0, 1, 9) * np.tile([sxy, sxy, sz], 3)
        half = 0.5 * (nominal.motor_stroke[1] - nominal.motor_stroke[0])
        v[9:15] += rng.normal(0, t.eb / 3 / half, 6)
        v[15:18] += rng.normal(0, t.ed / (3 * np.sqrt(2)), 3)
        l_home = forward(nominal, np.zeros(3), check_limits=False).lengths.mean()
        v[18:21] += rng.normal(0, t.etheta / 3 / l_home, 3)
        from errors.identification import geometry_from_vector
        truth = geometry_from_vector(nominal, v).with_changes(name=f"{nominal.name} (truth)")
        return cls(nominal, truth, sigma_cmm=nominal.master_cmm_accuracy / 3,
                   sigma_laser=noise_scale * t.ed / (3 * np.sqrt(2)), sigma_encoder=noise_scale * t.em / 3,
                   rng=rng)

    def truth_vector(self) -> np.ndarray:
        """The true 21 parameters (errors.identification order)."""
        return geometry_vector(self.truth)

    def run(self, motors, *, noise: bool = True) -> Readings:
        z = np.asarray(motors, dtype=float)
        pose = forward(self.truth, z, strict=False, check_limits=False)
        if not np.all(pose.ok):
            raise CalibrationInputError(f"{int(np.sum(~pose.ok))} configurations have no solution")
        enc, las = z.copy(), pose.lengths - self.truth.dead_distance
        if noise:
            enc = enc + self.rng.normal(0, self.sigma_encoder, enc.shape)
            las = las + self.rng.normal(0, self.sigma_laser, las.shape)
        balls_s = pose.pivots + np.einsum("nij,j->ni", pose.rotation, RUNNER_OFFSET)[:, None, :]
        axes = (pose.pivots - pose.tip[:, None, :]) / pose.lengths[..., None]
        return Readings(tip=pose.tip, encoders=enc, lasers=las, balls_m=pose.pivots + self._bracket,
                        balls_s=balls_s, leg_axes=axes)

    def cmm(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return p + self.rng.normal(0, self.sigma_cmm, p.shape)


class SimMachine:
    """The MuJoCo virtual machine (:class:`sim.machine.VirtualMachine`) behind the TruthMachine interface.

    The sensors and the true tip and pivots come from the quasi-static runs of the perturbed
    model (``random=noise`` draws the perturbation's random parts); the master CMM (``cmm``,
    ``sigma_cmm`` = accuracy/3 per coordinate) and the reference balls m_i, s_i (the rigid
    offsets of this module, s_i turned with the frame's rotation as seen from the true tip
    and pivots) are added here. ``sigma_laser`` and ``sigma_encoder`` are the random parts the
    perturbation records for ed and em (rms over the legs).
    """

    def __init__(self, nominal: Geometry, perturbation, *, seed: int = 0, rng: np.random.Generator | None = None):
        from .machine import VirtualMachine

        self.nominal, self.perturbation = nominal, perturbation
        self.vm = VirtualMachine(nominal, perturbation, seed=seed)
        self.rng = np.random.default_rng(seed + 1) if rng is None else rng
        self.sigma_cmm = nominal.master_cmm_accuracy / 3

        def rms(source, key):
            v = [float(np.ravel(i.random[key])[0]) for i in perturbation.injections if i.source == source]
            return float(np.sqrt(np.mean(np.square(v)))) if v else 0.0

        self.sigma_laser, self.sigma_encoder = rms("ed", "bias"), rms("em", "gap")
        g = nominal
        mid = 0.5 * (g.pivot_home[0] + g.pivot_home[1])
        self.ball_o = np.array([mid[0], mid[1], g.pivot_home[:, 2].mean() - BALL_O_HEIGHT])
        radial = g.pivot_home[:, :2] / np.linalg.norm(g.pivot_home[:, :2], axis=1, keepdims=True)
        self._bracket = np.column_stack([BRACKET_OFFSET[0] * radial, np.full(3, BRACKET_OFFSET[1])])
        self._body = g.leg_directions
        self._truth = None

    @classmethod
    def draw(cls, nominal: Geometry, table: str, rng: np.random.Generator, **kw):
        """A machine with :meth:`sim.perturb.Perturbation.draw` of ``table`` (seed from ``rng``)."""
        from .perturb import Perturbation

        seed = int(rng.integers(2 ** 31))
        return cls(nominal, Perturbation.draw(nominal, table, seed=seed, **kw), seed=seed, rng=rng)

    def run(self, motors, *, noise: bool = True) -> Readings:
        q = self.vm.measure(np.atleast_2d(motors), random=noise)
        legs = q.pivots_true - q.tip_true[:, None, :]
        axes = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
        rot = np.swapaxes(axes, -1, -2) @ np.linalg.inv(self._body.T)  # frame rotation (body -> world)
        u, _, vt = np.linalg.svd(rot)
        rot = u @ vt
        balls_s = q.pivots_true + np.einsum("nij,j->ni", rot, RUNNER_OFFSET)[:, None, :]
        return Readings(tip=q.tip_true, encoders=q.encoders, lasers=q.lasers,
                        balls_m=q.pivots_true + self._bracket, balls_s=balls_s, leg_axes=axes)

    def cmm(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return p + self.rng.normal(0, self.sigma_cmm, p.shape)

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
def _admissible(g: Geometry, z, margin=0.2):
    pose = forward(g, z, strict=False, check_limits=False)
    bad = np.any(np.stack(list(limit_violations(g, pose).values())), axis=0)
    with np.errstate(invalid="ignore"):
        return ~bad & (singular_margin(g, pose) > margin)


def pose_pool(g: Geometry, n: int, rng: np.random.Generator, *, span: float = 0.12) -> np.ndarray:
    """n admissible random motor configurations, uniform in [-span, span]^3 m (candidates)."""
    out = []
    while sum(len(o) for o in out) < n:
        z = rng.uniform(-span, span, (4 * n, 3))
        out.append(z[_admissible(g, z)])
    return np.concatenate(out)[:n]


def held_out_poses(g: Geometry, n: int, rng: np.random.Generator, *, edge: float = 0.100) -> np.ndarray:
    """Motors (n, 3) m for n random tips in the paper's design cube (edge 100 mm about home)."""
    from kinematics import inverse
    home = forward(g, np.zeros(3), check_limits=False).tip
    z, ok = inverse(g, home + rng.uniform(-edge / 2, edge / 2, (n, 3)), strict=False)
    return z[ok]


# ---- the paper's procedure ------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class PaperResult:
    """The paper's step-by-step calibration (§5.3-5.6).

    geometry : the calibrated machine · ball_o : (3,) m measured O · pivots_fit : (3, k, 3) m
    sphere-fit pivot centres and ``pivots_fit_sigma`` their sds · path_fits : LineFit (3,) per
    motor · leg_angles, leg_angles_sigma : (3,) rad · dead_distance, dead_distance_sigma :
    (3,) m (mean and sd of the determinations, as the paper reports them) · vector, sigma :
    (21,) the parameters and their uncertainties in errors.identification order (for d_i: the
    scatter's standard error combined with the identified pivots' uncertainty along the leg).
    """

    geometry: Geometry
    ball_o: np.ndarray
    pivots_fit: np.ndarray
    pivots_fit_sigma: np.ndarray
    path_fits: object
    leg_angles: np.ndarray
    leg_angles_sigma: np.ndarray
    dead_distance: np.ndarray
    dead_distance_sigma: np.ndarray
    vector: np.ndarray
    sigma: np.ndarray


def _sweep(i: int, delta: float, n: int) -> np.ndarray:
    """Offsets (n, 3) of the other two motors about motor i's height (runner i turns)."""
    ang = 2 * np.pi * np.arange(n) / n
    out = np.zeros((n, 3))
    j, k = [x for x in range(3) if x != i]
    out[:, j], out[:, k] = delta * np.cos(ang), delta * np.sin(ang)
    return out


def paper_procedure(machine: TruthMachine, *, heights: int = 6, sphere_positions: int = 8,
                    sphere_heights=(0, 4), sweep: float = 0.10, leg_points: int = 10,
                    dead_positions: int = 10, rng: np.random.Generator | None = None) -> PaperResult:
    """The paper's calibration (§5.3-5.6) with the master CMM, step by step.

    §5.3: measure ball O (the coordinate set-up; the virtual CMM works in machine coordinates,
    so O is a check). §5.4: for each motor, ``heights`` positions of the bracket ball m_i; at
    the heights listed in ``sphere_heights`` the runner ball s_i at ``sphere_positions``
    positions (the other two motors moved by ``sweep`` m around a circle) and a sphere fit
    gives p_i; the fixed offset m_i - p_i then gives p_i at every height; x and y of the path
    as lines in the motor coordinate, z offset by the mean. §5.5: ``leg_points`` CMM points
    along each leg axis at home, a line per leg, the angles between them. §5.6: the dead
    distances d_i = |p_i - p_o| - r_i at ``dead_positions`` poses (mean and sd).
    """
    g0 = machine.nominal
    if heights < 5 or sphere_positions < 8 or dead_positions < 10:
        raise CalibrationInputError(f"the paper uses >= 5 heights, >= 8 sphere positions, >= 10 dead-"
                                    f"distance positions; got {heights}, {sphere_positions}, {dead_positions}")
    if not set(sphere_heights) <= set(range(heights)):
        raise CalibrationInputError(f"sphere_heights {sphere_heights} must index the {heights} heights")
    rng = np.random.default_rng(0) if rng is None else rng
    ball_o = machine.cmm(machine.ball_o)
    lo, hi = g0.motor_stroke
    zs = np.linspace(0.6 * lo + 0.4 * sweep, 0.6 * hi - 0.4 * sweep, heights)
    centers = np.zeros((3, len(sphere_heights), 3))
    csig = np.zeros_like(centers)
    paths, home, home_sig = [], np.zeros((3, 3)), np.zeros((3, 3))
    for i in range(3):
        z_m = np.zeros((heights, 3))
        z_m[:, i] = zs
        z_m[:, [x for x in range(3) if x != i]] = zs[:, None]
        r_m = machine.run(z_m)
        m_hat = machine.cmm(r_m.balls_m[:, i])
        offsets = []
        for k, h in enumerate(sphere_heights):
            z_s = z_m[h] + _sweep(i, sweep, sphere_positions)
            if not np.all(_admissible(g0, z_s, margin=0.05)):
                raise CalibrationInputError(f"sphere positions about motor {i} at {zs[h]} m leave the workspace")
            r_s = machine.run(z_s)
            fit = fit_sphere(machine.cmm(r_s.balls_s[:, i]), sigma=machine.sigma_cmm)
            centers[i, k], csig[i, k] = fit.center, fit.center_sigma
            offsets.append(m_hat[h] - fit.center)
        p_hat = m_hat - np.mean(offsets, axis=0)
        enc = r_m.encoders[:, i]
        line = fit_line(np.column_stack([p_hat[:, :2], enc]), sigma=machine.sigma_cmm)  # m_hat's CMM noise
        paths.append(line)
        off_sig = np.sqrt(np.mean(csig[i] ** 2, axis=0) / len(sphere_heights) + machine.sigma_cmm ** 2 / heights)
        home[i] = [line.params[0], line.params[2], np.mean(p_hat[:, 2] - enc)]
        home_sig[i] = np.sqrt(np.array([line.covariance[0, 0], line.covariance[2, 2], 0.0]) + off_sig ** 2)
    direction = np.ones((3, 3))
    direction[:, :2] = np.array([p.slope for p in paths])
    slope_sig = np.sqrt(np.array([[p.covariance[1, 1], p.covariance[3, 3]] for p in paths]))
    g1 = g0.with_changes(pivot_home=home, motor_direction=direction)
    # §5.5 leg angles: points along each leg at home, lines, angles between them
    r_h = machine.run(np.zeros((1, 3)), noise=False)
    tip, u = r_h.tip[0], r_h.leg_axes[0]
    t = np.linspace(0.10, 0.30, leg_points)
    pts = machine.cmm(tip + t[None, :, None] * u[:, None, :])
    slope = fit_line(pts).slope  # the CMM's z noise acts through the slope: effective sigma
    lines = fit_line(pts, sigma=machine.sigma_cmm * np.sqrt(1 + 0.5 * np.sum(slope ** 2, -1)))
    angles, angle_sig = _angles_with_sigma(lines)
    # §5.6 dead distances at dead_positions poses
    z_d = pose_pool(g0, dead_positions, rng, span=0.08)
    r_d = machine.run(z_d)
    p_o = machine.cmm(r_d.tip)
    legs = g1.pivots(r_d.encoders) - p_o[:, None, :]
    d = np.linalg.norm(legs, axis=-1) - r_d.lasers
    dead, dead_sd = d.mean(axis=0), d.std(axis=0, ddof=1)
    # uncertainty of the mean: scatter / sqrt(n) plus the pivots' (common to all positions)
    u = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
    pivot_var = home_sig ** 2 + (slope_sig ** 2 * np.mean(r_d.encoders ** 2, axis=0)[:, None]) @ np.eye(2, 3)
    dead_sigma = np.sqrt(dead_sd ** 2 / dead_positions + np.mean(np.sum(u ** 2 * pivot_var, -1), axis=0))
    g = g1.with_changes(leg_angles=angles, dead_distance=dead, dead_distance_sigma=dead_sd,
                        name=f"{g0.name} (calibrated: paper §5.3-5.6)")
    sigma = np.concatenate([home_sig.ravel(), slope_sig.ravel(), dead_sigma, angle_sig])
    return PaperResult(geometry=g, ball_o=ball_o, pivots_fit=centers, pivots_fit_sigma=csig, path_fits=paths,
                       leg_angles=angles, leg_angles_sigma=angle_sig, dead_distance=dead,
                       dead_distance_sigma=dead_sd, vector=geometry_vector(g), sigma=sigma)


def _angles_with_sigma(lines):
    """Angles (a,b), (b,c), (c,a) between three fitted lines and their sds (linear propagation)."""
    def angles(params):
        d = np.stack([params[:, 1], params[:, 3], np.ones(3)], -1)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.arccos(np.clip(np.sum(d[[0, 1, 2]] * d[[1, 2, 0]], -1), -1, 1))

    p = lines.params
    jac = np.zeros((3, 3, 4))
    for leg in range(3):
        for k in (1, 3):
            e = np.zeros_like(p)
            e[leg, k] = 1e-7
            jac[:, leg, k] = (angles(p + e) - angles(p - e)) / 2e-7
    var = np.einsum("alk,lkm,alm->a", jac, lines.covariance, jac)
    return angles(p), np.sqrt(var)


# ---- the full calibration and the evaluation ------------------------------------------------
def full_calibration(machine: TruthMachine, *, poses: int = 40, pool: int = 400, prior: Geometry | None = None,
                     rng: np.random.Generator | None = None, repeats: int = 1, bore_offsets: bool = True):
    """All 21 parameters at once (errors.identification) from ``poses`` master-CMM tips.

    The poses are chosen from a random candidate pool of ``pool`` configurations by D-optimal
    selection (:func:`errors.identification.select_poses`); at each the sensors are read
    ``repeats`` times (averaged) and the CMM measures the tip. Starts from (and fixes
    unidentifiable parameters to) ``prior``, the nominal machine by default. ``bore_offsets``
    also identifies the runner-bore offsets (Table 1's eb) as nuisance parameters.
    Returns ``(Calibration, motors)``.
    """
    if poses < 4 or pool < poses:
        raise CalibrationInputError(f"need 4 <= poses <= pool, got poses={poses}, pool={pool}")
    rng = np.random.default_rng(0) if rng is None else rng
    g0 = machine.nominal if prior is None else prior
    cand = pose_pool(machine.nominal, pool, rng)
    z = cand[select_poses(g0, cand, poses, sigma_cmm=machine.sigma_cmm, sigma_laser=machine.sigma_laser)]
    reads = [machine.run(z) for _ in range(max(1, repeats))]
    enc = np.mean([r.encoders for r in reads], axis=0)
    las = np.mean([r.lasers for r in reads], axis=0)
    tip = machine.cmm(reads[0].tip)
    data = CalibrationData(enc, las, tip, machine.sigma_cmm, machine.sigma_laser / np.sqrt(len(reads)))
    cal = calibrate(g0, data, bore_offsets=bore_offsets)
    return dataclasses.replace(cal, geometry=cal.geometry.with_changes(
        name=f"{machine.nominal.name} (calibrated: full, {poses} poses)")), z


def noise_floor(g: Geometry, readings: Readings, sigma_laser: float, sigma_encoder: float) -> np.ndarray:
    """Tip covariance (n, 3, 3) m^2 from the sensors' random noise alone (Eq 10, linear)."""
    m = measure(g, readings.encoders, readings.lasers + g.dead_distance)
    d_dl, d_dp = trilateration_jacobians(m.tip, m.pivots, m.lengths)
    d_dz = np.einsum("...kij,ij->...ki", d_dp, g.motor_direction)
    return sigma_laser ** 2 * d_dl @ np.swapaxes(d_dl, -1, -2) + sigma_encoder ** 2 * d_dz @ np.swapaxes(d_dz, -1, -2)


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluation:
    """The micro-CMM's error |measured - true| on held-out poses (m): ``rms``, ``max``, per point ``errors``."""

    rms: float
    max: float
    errors: np.ndarray


def evaluate(g: Geometry, readings: Readings) -> Evaluation:
    """Error of the encoder-mode measuring model with geometry ``g`` against the true tips."""
    est = measure(g, readings.encoders, readings.lasers + g.dead_distance).tip
    e = np.linalg.norm(est - readings.tip, axis=-1)
    return Evaluation(rms=float(np.sqrt(np.mean(e ** 2))), max=float(np.max(e)), errors=e)


def predicted_rms(g: Geometry, readings: Readings, covariance) -> float:
    """RMS tip error the parameter covariance (21, 21) predicts on ``readings`` (m)."""
    cov = predicted_tip_covariance(g, readings.encoders, readings.lasers, covariance)
    return float(np.sqrt(np.mean(np.trace(cov, axis1=-2, axis2=-1))))


__all__ += ["predicted_rms", "PARAMETER_NAMES", "Calibration"]
