"""Calibration of a (virtual) micro-CMM: the paper's procedure (§5.3-5.6) and the full calibration.

The machine is anything with the :class:`~.machines.TruthMachine` interface:
the MuJoCo virtual machine (:class:`~.machines.SimMachine`) or the kinematic
stand-in (:class:`~.machines.KinematicMachine`); the reference balls O, m_i, s_i
are modelled there as documented rigid offsets.

The procedure (:func:`paper_procedure`) and the full calibration (:func:`full_calibration`)
return the calibrated :class:`~kinematics.Geometry` and every identified value with its
uncertainty; :func:`evaluate` measures the micro-CMM's error against the truth on held-out
poses, :func:`noise_floor` and :func:`predicted_rms` what the sensors' noise and the
calibrated parameter covariance predict. The pay-off study over many seeded machines is in
:mod:`sim.calibration.study`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from errors.calibration import (CalibrationData, calibrate, fit_line, fit_sphere, fused_calibrate, geometry_vector,
                                predicted_tip_covariance, select_poses)
from kinematics import Geometry, lengths_from_lasers, measure, trilateration_jacobians

from ..exceptions import CalibrationInputError
from .machines import Readings, TruthMachine, admissible, pose_pool

__all__ = ["PaperResult", "paper_procedure", "full_calibration", "calibration_data", "identify", "IDENTIFICATIONS",
           "evaluate", "Evaluation", "noise_floor", "predicted_rms", "PAPER_FIGURES", "paper_comparison"]

#: the identifications of the full calibration: the encoder-mode residuals (encoders exact; the
#: master CMM's tips and the lasers), the fused residuals with the master CMM's tips, and the
#: fused residuals alone (self-calibration, no reference): errors.calibration.calibrate and
#: fused_calibrate(reference=True / False)
IDENTIFICATIONS = ("encoder", "fused", "self")

#: The paper's own figures of its calibration (§5.4: the standard deviations of the differences
#: between the master CMM's pivots and the fitted paths, x and y, legs a, b, c; §5.6: the
#: standard deviations of the dead distances over 10 positions), in metres. Paper: "The
#: kinematics and error modelling of a novel micro-CMM" (the seed text of this project).
PAPER_FIGURES = {
    "path_residual_sd_m": ((0.015e-3, 0.013e-3), (0.035e-3, 0.016e-3), (0.010e-3, 0.041e-3)),  # (leg, x/y)
    "dead_distance_sd_m": (0.107e-3, 0.126e-3, 0.113e-3),
    "source": "paper §5.4 (pivot paths: x 0.015, 0.035, 0.010 mm; y 0.013, 0.016, 0.041 mm) and §5.6 "
              "(dead distances: 0.107, 0.126, 0.113 mm)",
}

# ---- the paper's procedure ------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class PaperResult:
    """The paper's step-by-step calibration (§5.3-5.6).

    geometry : the calibrated machine · ball_o : (3,) m measured O · pivots_fit : (3, k, 3) m
    sphere-fit pivot centres and ``pivots_fit_sigma`` their sds · path_fits : LineFit (3,) per
    motor · path_residual_sd : (3, 2) m the standard deviation of the pivots' x and y about
    each fitted path (the paper's "error in p_i", §5.4; n - 2 degrees of freedom) ·
    leg_angles, leg_angles_sigma : (3,) rad · dead_distance, dead_distance_sigma :
    (3,) m (mean and sd of the determinations, as the paper reports them) · vector, sigma :
    (21,) the parameters and their uncertainties in errors.calibration order (for d_i: the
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
    path_residual_sd: np.ndarray | None = None

    def comparison(self) -> dict:
        """The figures the paper reports beside the paper's (:func:`paper_comparison`)."""
        return paper_comparison(self)


def paper_comparison(result: "PaperResult") -> dict:
    """``path_residual_sd_m`` (3, 2) and ``dead_distance_sd_m`` (3,) of ``result`` beside the paper's
    (:data:`PAPER_FIGURES`) and their ratios (this machine / the paper's), SI."""
    paper_path = np.array(PAPER_FIGURES["path_residual_sd_m"])
    paper_dead = np.array(PAPER_FIGURES["dead_distance_sd_m"])
    path, dead = np.asarray(result.path_residual_sd), np.asarray(result.dead_distance_sigma)
    return {"path_residual_sd_m": path.tolist(), "dead_distance_sd_m": dead.tolist(),
            "paper": {"path_residual_sd_m": paper_path.tolist(), "dead_distance_sd_m": paper_dead.tolist(),
                      "source": PAPER_FIGURES["source"]},
            "ratio": {"path_residual_sd": (path / paper_path).tolist(), "dead_distance_sd": (dead / paper_dead).tolist()},
            "layout": "path_residual_sd_m[leg][x, y], legs a, b, c"}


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
    paths, home, home_cov = [], np.zeros((3, 3)), np.zeros((3, 3, 3))
    path_sd = np.zeros((3, 2))
    for i in range(3):
        z_m = np.zeros((heights, 3))
        z_m[:, i] = zs
        z_m[:, [x for x in range(3) if x != i]] = zs[:, None]
        r_m = machine.run(z_m)
        m_hat = machine.cmm(r_m.balls_m[:, i])
        offsets, offset_cov = [], np.zeros((3, 3))
        for k, h in enumerate(sphere_heights):
            z_s = z_m[h] + _sweep(i, sweep, sphere_positions)
            if not np.all(admissible(g0, z_s, margin=0.05)):
                raise CalibrationInputError(f"sphere positions about motor {i} at {zs[h]} m leave the workspace")
            r_s = machine.run(z_s)
            fit = fit_sphere(machine.cmm(r_s.balls_s[:, i]), sigma=machine.sigma_cmm)
            centers[i, k], csig[i, k] = fit.center, fit.center_sigma
            offsets.append(m_hat[h] - fit.center)
            offset_cov += fit.covariance[:3, :3] + machine.sigma_cmm ** 2 * np.eye(3)  # centre and m_hat
        p_hat = m_hat - np.mean(offsets, axis=0)
        enc = r_m.encoders[:, i]
        line = fit_line(np.column_stack([p_hat[:, :2], enc]), sigma=machine.sigma_cmm)  # m_hat's CMM noise
        paths.append(line)
        # the paper's "error in p_i": the CMM's pivots minus the fitted path, x and y (Fig 7)
        resid = p_hat[:, :2] - line.at(enc)[:, :2]
        path_sd[i] = np.sqrt(np.sum(resid ** 2, axis=0) / (heights - 2))
        # the mean m_i - p_i offset is common to every height: its full covariance (the sphere
        # centres' x-z correlations matter), plus the line fit's x0, y0 and the mean z of p_hat
        offset_cov /= len(sphere_heights) ** 2
        home[i] = [line.params[0], line.params[2], np.mean(p_hat[:, 2] - enc)]
        home_cov[i] = offset_cov + np.diag([line.covariance[0, 0], line.covariance[2, 2],
                                            machine.sigma_cmm ** 2 / heights])
    home_sig = np.sqrt(np.diagonal(home_cov, axis1=-2, axis2=-1))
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
    u = np.mean(legs / np.linalg.norm(legs, axis=-1, keepdims=True), axis=0)  # (3 legs, 3)
    slope_var = (slope_sig ** 2 * np.mean(r_d.encoders ** 2, axis=0)[:, None]) @ np.eye(2, 3)
    pivot_cov = home_cov + slope_var[:, :, None] * np.eye(3)  # (3 legs, 3, 3)
    dead_sigma = np.sqrt(dead_sd ** 2 / dead_positions + np.einsum("li,lij,lj->l", u, pivot_cov, u))
    g = g1.with_changes(leg_angles=angles, dead_distance=dead, dead_distance_sigma=dead_sd,
                        name=f"{g0.name} (calibrated: paper §5.3-5.6)")
    sigma = np.concatenate([home_sig.ravel(), slope_sig.ravel(), dead_sigma, angle_sig])
    return PaperResult(geometry=g, ball_o=ball_o, pivots_fit=centers, pivots_fit_sigma=csig, path_fits=paths,
                       leg_angles=angles, leg_angles_sigma=angle_sig, dead_distance=dead,
                       dead_distance_sigma=dead_sd, vector=geometry_vector(g), sigma=sigma,
                       path_residual_sd=path_sd)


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
def calibration_data(machine: TruthMachine, *, poses: int = 40, pool: int = 400, prior: Geometry | None = None,
                     rng: np.random.Generator | None = None, repeats: int = 1, approach=None):
    """The full calibration's measurements: ``poses`` configurations chosen from a random pool of
    ``pool`` by D-optimal selection (:func:`errors.calibration.select_poses`), the sensors read
    ``repeats`` times (averaged; their sigmas divided by sqrt(repeats)) and the CMM's tip.
    ``approach`` +1 / -1: every pose approached upward / downward (unidirectional positioning:
    the motors' backlash lag is then one constant offset per motor along its path, which the pivots
    absorb exactly); None: each motor from its last move, the lag's sign changing from pose to
    pose, which the identification's model does not hold. Returns ``(CalibrationData, motors)``."""
    if poses < 4 or pool < poses:
        raise CalibrationInputError(f"need 4 <= poses <= pool, got poses={poses}, pool={pool}")
    rng = np.random.default_rng(0) if rng is None else rng
    g0 = machine.nominal if prior is None else prior
    cand = pose_pool(machine.nominal, pool, rng)
    z = cand[select_poses(g0, cand, poses, sigma_cmm=machine.sigma_cmm, sigma_laser=machine.sigma_laser)]
    reads = [machine.run(z, approach=approach) for _ in range(max(1, repeats))]
    enc = np.mean([r.encoders for r in reads], axis=0)
    las = np.mean([r.lasers for r in reads], axis=0)
    tip = machine.cmm(reads[0].tip)
    root = np.sqrt(len(reads))
    return CalibrationData(enc, las, tip, machine.sigma_cmm, machine.sigma_laser / root,
                           machine.sigma_encoder / root), z


def identify(prior: Geometry, data: CalibrationData, identification: str = "encoder", *, bore_offsets: bool = True):
    """The full calibration's identification from ``data`` (:data:`IDENTIFICATIONS`)."""
    if identification not in IDENTIFICATIONS:
        raise CalibrationInputError(f"identification must be one of {IDENTIFICATIONS}, got {identification!r}")
    if identification == "encoder":
        return calibrate(prior, data, bore_offsets=bore_offsets)
    return fused_calibrate(prior, data, reference=identification == "fused", bore_offsets=bore_offsets)


def full_calibration(machine: TruthMachine, *, poses: int = 40, pool: int = 400, prior: Geometry | None = None,
                     rng: np.random.Generator | None = None, repeats: int = 1, bore_offsets: bool = True,
                     identification: str = "encoder", approach=None):
    """All 21 parameters at once (errors.calibration) from ``poses`` master-CMM tips.

    The measurements of :func:`calibration_data`; starts from (and fixes unidentifiable
    parameters to) ``prior``, the nominal machine by default. ``bore_offsets`` also identifies
    the runner-bore offsets (Table 1's eb) as nuisance parameters; ``identification`` chooses
    the equations (:func:`identify`: the encoder-mode residuals by default, or the fused
    residuals with or without the reference); ``approach`` as :func:`calibration_data`'s.
    Returns ``(Calibration, motors)``.
    """
    if identification not in IDENTIFICATIONS:
        raise CalibrationInputError(f"identification must be one of {IDENTIFICATIONS}, got {identification!r}")
    g0 = machine.nominal if prior is None else prior
    data, z = calibration_data(machine, poses=poses, pool=pool, prior=prior, rng=rng, repeats=repeats,
                               approach=approach)
    cal = identify(g0, data, identification, bore_offsets=bore_offsets)
    return dataclasses.replace(cal, geometry=cal.geometry.with_changes(
        name=f"{machine.nominal.name} (calibrated: full, {poses} poses)")), z


def noise_floor(geometry: Geometry, readings: Readings, sigma_laser: float, sigma_encoder: float) -> np.ndarray:
    """Tip covariance (n, 3, 3) m^2 from the sensors' random noise alone (Eq 10, linear)."""
    m = measure(geometry, readings.encoders, lengths_from_lasers(geometry, readings.lasers))
    d_dl, d_dp = trilateration_jacobians(m.tip, m.pivots, m.lengths)
    d_dz = np.einsum("...kij,ij->...ki", d_dp, geometry.motor_direction)
    return sigma_laser ** 2 * d_dl @ np.swapaxes(d_dl, -1, -2) + sigma_encoder ** 2 * d_dz @ np.swapaxes(d_dz, -1, -2)


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluation:
    """The micro-CMM's error |measured - true| on held-out poses (m): ``rms``, ``max``, per point ``errors``."""

    rms: float
    max: float
    errors: np.ndarray


def evaluate(geometry: Geometry, readings: Readings) -> Evaluation:
    """Error of the encoder-mode measuring model with geometry ``g`` against the true tips."""
    est = measure(geometry, readings.encoders, lengths_from_lasers(geometry, readings.lasers)).tip
    e = np.linalg.norm(est - readings.tip, axis=-1)
    return Evaluation(rms=float(np.sqrt(np.mean(e ** 2))), max=float(np.max(e)), errors=e)


def predicted_rms(geometry: Geometry, readings: Readings, covariance) -> float:
    """RMS tip error the parameter covariance (21, 21) predicts on ``readings`` (m)."""
    cov = predicted_tip_covariance(geometry, readings.encoders, readings.lasers, covariance)
    return float(np.sqrt(np.mean(np.trace(cov, axis1=-2, axis2=-1))))
