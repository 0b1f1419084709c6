"""Full-parameter calibration: all geometric parameters at once from master-CMM tips (beyond §5.2-5.6).

The machine is described by 21 geometric parameters (:data:`PARAMETER_NAMES`): the pivot
centres at home ``h_i`` (9, m), the x and y slopes of the motor paths ``s_i`` (6; paper
§5.4, ``p_i(z) = h_i + z_i (sx_i, sy_i, 1)``), the dead distances ``d_i`` (3, m; §5.6,
``l_i = d_i + r_i``) and the frame's leg angles (3, rad; §5.5).

At each calibration pose the machine reports its encoders ``z`` and lasers ``r`` and the
master CMM measures the tip. With the encoders as the (exact) inputs, the model predicts
both observations through the mechanism (:func:`kinematics.forward`): the tip, and the laser
readings ``l_i(z) - d_i`` (the frame's closure). The residuals (6 per pose) are weighted by
the CMM's and the lasers' standard deviations; ``scipy.optimize.least_squares`` minimises
them with an analytic Jacobian.

Identifiability. The parameters are scaled to metre equivalents (:data:`PARAMETER_SCALE`:
slopes times the half stroke 0.15 m, angles times the home leg length 0.425 m), the weighted
Jacobian's SVD gives the condition number and the null space (singular values below
``rtol * s_max``), and QR with column pivoting chooses the parameters to fix (held at their
prior values) in place of each unidentifiable combination. With the master CMM's frame as
the coordinate system (set up as in §5.3) all 21 are identifiable from poses that move every
motor; a free CMM frame (:data:`FRAME_NAMES`, ``frame=True``) adds the 6 rigid-motion
combinations, a motor that never moves makes its two slopes unidentifiable, and without the
lasers the dead distances are.

Optionally (``bore_offsets=True``) 6 nuisance parameters join: the runner bores' offsets from
the pivots (Table 1's eb, :data:`BORE_NAMES`), which bend the mechanism's closure but not the
measuring model; on the MuJoCo virtual machine they are the largest effect outside the 21.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
import scipy.optimize

from kinematics import Geometry, forward, laser_readings, lengths_from_lasers, trilateration_jacobians
from kinematics.exceptions import TetracmmError
from kinematics.linalg import inv3
from kinematics.mechanism import PAIRS

__all__ = ["PARAMETER_NAMES", "PARAMETER_SCALE", "FRAME_NAMES", "BORE_NAMES", "IdentificationError",
           "CalibrationData", "Identifiability", "Calibration", "geometry_vector",
           "geometry_from_vector", "predict", "identification_jacobian", "measurement_jacobian",
           "identifiability", "calibrate", "scaled_jacobian", "predicted_tip_covariance"]

_LEGS = "abc"
PARAMETER_NAMES = tuple([f"h{c}_{leg}" for leg in _LEGS for c in "xyz"]
                        + [f"s{c}_{leg}" for leg in _LEGS for c in "xy"]
                        + [f"d_{leg}" for leg in _LEGS]
                        + ["theta_ab", "theta_bc", "theta_ca"])
PARAMETER_SCALE = np.array([1.0] * 9 + [0.15] * 6 + [1.0] * 3 + [0.425] * 3)
FRAME_NAMES = ("tx", "ty", "tz", "rx", "ry", "rz")
BORE_NAMES = tuple(f"eb{k}_{leg}" for leg in _LEGS for k in (1, 2))
_FRAME_SCALE = np.array([1.0, 1.0, 1.0, 0.425, 0.425, 0.425])
_I = np.array([p[0] for p in PAIRS])
_J = np.array([p[1] for p in PAIRS])
_SIGMA_FLOOR = 1e-10  # m: weights of noise-free sensors stay finite


class IdentificationError(TetracmmError):
    """Bad calibration input (shapes, too few poses, unknown parameter names)."""


@dataclasses.dataclass(frozen=True, eq=False)
class CalibrationData:
    """What the calibration sees at n poses (SI).

    encoders, lasers, tip_cmm : (n, 3) m
        Motor encoders, laser readings r_i, and the master CMM's tip.
    sigma_cmm : m            standard deviation of each CMM coordinate
    sigma_laser : m          standard deviation of a laser reading
    """

    encoders: np.ndarray
    lasers: np.ndarray
    tip_cmm: np.ndarray
    sigma_cmm: float
    sigma_laser: float

    def __post_init__(self):
        arrs = [np.asarray(getattr(self, k), dtype=float) for k in ("encoders", "lasers", "tip_cmm")]
        if any(a.ndim != 2 or a.shape[1] != 3 for a in arrs) or len({len(a) for a in arrs}) != 1:
            raise IdentificationError("encoders, lasers and tip_cmm must all have shape (n, 3); got "
                                      + ", ".join(str(a.shape) for a in arrs))
        if not all(np.all(np.isfinite(a)) for a in arrs):
            raise IdentificationError("calibration data must be finite")
        for k, a in zip(("encoders", "lasers", "tip_cmm"), arrs):
            object.__setattr__(self, k, a)
        if not (self.sigma_cmm >= 0 and self.sigma_laser >= 0):
            raise IdentificationError(f"sigmas must be >= 0, got {self.sigma_cmm}, {self.sigma_laser}")

    def weights(self) -> np.ndarray:
        """1/sigma of the 6 residuals of a pose (tip x, y, z, laser a, b, c), (6,) 1/m."""
        return 1.0 / np.maximum(np.array([self.sigma_cmm] * 3 + [self.sigma_laser] * 3), _SIGMA_FLOOR)


def geometry_vector(g: Geometry) -> np.ndarray:
    """The 21 parameters of ``g`` in :data:`PARAMETER_NAMES` order, (21,)."""
    return np.concatenate([g.pivot_home.ravel(), g.motor_direction[:, :2].ravel(),
                           g.dead_distance, g.leg_angles])


def geometry_from_vector(g: Geometry, v) -> Geometry:
    """``g`` with the 21 parameters replaced by ``v`` (21,)."""
    v = np.asarray(v, dtype=float)
    if v.shape != (21,):
        raise IdentificationError(f"parameter vector must have shape (21,), got {v.shape}")
    direction = np.ones((3, 3))
    direction[:, :2] = v[9:15].reshape(3, 2)
    return g.with_changes(pivot_home=v[:9].reshape(3, 3), motor_direction=direction,
                          dead_distance=v[15:18], leg_angles=v[18:21])


def _pivot_jacobian(encoders) -> np.ndarray:
    """d pivots / d params, (n, 9, 21): dp_i = dh_i + z_i (dsx_i, dsy_i, 0)."""
    z = np.asarray(encoders, dtype=float)
    out = np.zeros(z.shape[:-1] + (9, 21))
    for i in range(3):
        for c in range(3):
            out[..., 3 * i + c, 3 * i + c] = 1.0
        out[..., 3 * i + 0, 9 + 2 * i] = z[..., i]
        out[..., 3 * i + 1, 9 + 2 * i + 1] = z[..., i]
    return out


def _bore_vectors(g: Geometry, bore) -> np.ndarray:
    """Bore offsets (6,) m -> vectors (3, 3) in the frame's body coordinates, across each leg.

    Components along ``e1 = z x v_i / |z x v_i|`` and ``e2 = v_i x e1`` (v_i the leg's direction).
    """
    v = g.leg_directions
    e1 = np.cross([0.0, 0.0, 1.0], v)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(v, e1)
    b = np.asarray(bore, dtype=float).reshape(3, 2)
    return b[:, :1] * e1 + b[:, 1:] * e2


def predict(g: Geometry, encoders, bore=None):
    """Model tip (n, 3) m and laser readings (n, 3) m at encoders (n, 3) m (mechanism forward).

    ``bore`` (6,) m, optional: runner-bore offsets (Table 1's eb, :data:`BORE_NAMES`): leg i's
    axis misses its pivot by ``o_i`` across the leg, so ``p_i = tip + R (a_i v_i + o_i)`` with
    ``a_i`` the distance along the axis that the laser measures (``r_i = a_i - d_i``). The axis
    distances solve ``|q_i - q_j| = |p_i - p_j|`` (Newton), then tip and R follow by a rigid
    fit of the body points q_i onto the pivots.
    """
    pose = forward(g, encoders, strict=True, check_limits=False)
    if bore is None or not np.any(bore):
        return pose.tip, laser_readings(g, pose.lengths)
    p, v, o = pose.pivots, g.leg_directions, _bore_vectors(g, bore)
    d2 = np.sum((p[..., _I, :] - p[..., _J, :]) ** 2, -1)
    a = pose.lengths.copy()
    rows = np.arange(3)
    for _ in range(30):
        q = a[..., None] * v + o
        dq = q[..., _I, :] - q[..., _J, :]
        jac = np.zeros(a.shape + (3,))
        jac[..., rows, _I] = 2.0 * np.sum(dq * v[_I], -1)
        jac[..., rows, _J] = -2.0 * np.sum(dq * v[_J], -1)
        step = np.linalg.solve(jac, (np.sum(dq * dq, -1) - d2)[..., None])[..., 0]
        a = a - step
        if np.max(np.abs(step)) <= 1e-15 * np.max(np.abs(a)):
            break
    else:
        raise IdentificationError(f"the axis distances of the bore-offset mechanism did not converge "
                                  f"(last step {np.max(np.abs(step)):.2e} m)")
    q = a[..., None] * v + o
    qm, pm = q.mean(-2), p.mean(-2)
    u, _, vt = np.linalg.svd(np.swapaxes(q - qm[..., None, :], -1, -2) @ (p - pm[..., None, :]))
    vv, ut = np.swapaxes(vt, -1, -2), np.swapaxes(u, -1, -2)
    vv[..., :, 2] *= np.sign(np.linalg.det(vv @ ut))[..., None]  # 3 points: proper rotation only
    r = vv @ ut
    tip = pm - np.einsum("...ij,...j->...i", r, qm)
    return tip, laser_readings(g, a)


def _bore_jacobian(g: Geometry, encoders, bore, h: float = 1e-6) -> np.ndarray:
    """d(tip, lasers)/d bore offsets by central differences, (n, 6, 6)."""
    out = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        plus = np.concatenate(predict(g, encoders, bore + e), -1)
        minus = np.concatenate(predict(g, encoders, bore - e), -1)
        out.append((plus - minus) / (2 * h))
    return np.stack(out, -1)


def identification_jacobian(g: Geometry, encoders):
    """Analytic d(tip, lasers)/d params at encoders (n, 3): returns (tip, lasers, jac (n, 6, 21)).

    Lengths follow the law of cosines ``A dl = K dp + T dtheta``; the tip follows
    trilateration ``dtip = d_dl dl + d_dp dp``; the lasers ``dr = dl - dd``.
    """
    pose = forward(g, encoders, strict=True, check_limits=False)
    p, l, tip = pose.pivots, pose.lengths, pose.tip
    n = l.shape[:-1]
    c, s = np.cos(g.leg_angles), np.sin(g.leg_angles)
    rows = np.arange(3)
    li, lj = l[..., _I], l[..., _J]
    a = np.zeros(n + (3, 3))
    a[..., rows, _I] = 2.0 * (li - c * lj)
    a[..., rows, _J] = 2.0 * (lj - c * li)
    dpp = p[..., _I, :] - p[..., _J, :]  # (n, 3 pairs, 3)
    k = np.zeros(n + (3, 9))
    for r in range(3):
        k[..., r, 3 * _I[r]:3 * _I[r] + 3] = 2.0 * dpp[..., r, :]
        k[..., r, 3 * _J[r]:3 * _J[r] + 3] = -2.0 * dpp[..., r, :]
    gp = _pivot_jacobian(pose.motors)
    rhs = k @ gp
    rhs[..., rows, 18 + rows] += -2.0 * li * lj * s
    dl = inv3(a) @ rhs  # (n, 3, 21)
    d_dl, d_dp = trilateration_jacobians(tip, p, l)
    dtip = d_dl @ dl + d_dp.reshape(n + (3, 9)) @ gp
    dlas = dl.copy()
    dlas[..., rows, 15 + rows] -= 1.0
    return tip, laser_readings(g, l), np.concatenate([dtip, dlas], axis=-2)


def measurement_jacobian(g: Geometry, encoders, lasers):
    """The encoder-mode measuring model's d tip / d params, (n, 3, 21), and its tip (n, 3).

    ``tip = trilaterate(h + z s, d + r)``; the leg angles do not enter (zero columns).
    """
    from kinematics import measure

    m = measure(g, encoders, lengths_from_lasers(g, lasers), mode="encoder")
    d_dl, d_dp = trilateration_jacobians(m.tip, m.pivots, m.lengths)
    n = m.tip.shape[:-1]
    jac = d_dp.reshape(n + (3, 9)) @ _pivot_jacobian(encoders)
    jac[..., 15:18] = d_dl
    return m.tip, jac


def predicted_tip_covariance(g: Geometry, encoders, lasers, covariance) -> np.ndarray:
    """Tip covariance (n, 3, 3) m^2 of the measuring model from a parameter covariance (21, 21)."""
    _, jac = measurement_jacobian(g, encoders, lasers)
    return jac @ np.asarray(covariance) @ np.swapaxes(jac, -1, -2)


def _frame_jacobian(tip) -> np.ndarray:
    """d(R tip + t)/d(t, rotvec) at zero rotation, (n, 6, 6) (laser rows zero)."""
    n = tip.shape[:-1]
    out = np.zeros(n + (6, 6))
    out[..., :3, :3] = np.eye(3)
    x, y, z = tip[..., 0], tip[..., 1], tip[..., 2]
    zero = np.zeros_like(x)
    out[..., :3, 3:] = -np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                                  np.stack([-y, x, zero], -1)], -2)
    return out


def scaled_jacobian(g, data: CalibrationData, frame: bool, bore=None):
    """The identification Jacobian weighted by the sensors' sigmas and scaled to metre
    equivalents (:data:`PARAMETER_SCALE`): ``(jac (6 n, p), names)``."""
    tip, las, jac = identification_jacobian(g, data.encoders)
    scale = PARAMETER_SCALE
    if bore is not None:
        jac = np.concatenate([jac, _bore_jacobian(g, data.encoders, bore)], axis=-1)
        scale = np.concatenate([scale, np.ones(6)])
    if frame:
        jac = np.concatenate([jac, _frame_jacobian(tip)], axis=-1)
        scale = np.concatenate([scale, _FRAME_SCALE])
    w = data.weights()
    return (jac * w[:, None] / scale).reshape(-1, jac.shape[-1]), scale


@dataclasses.dataclass(frozen=True, eq=False)
class Identifiability:
    """SVD analysis of the scaled, weighted identification Jacobian.

    Attributes
    ----------
    names : tuple of str           the parameters analysed (21, plus 6 frame ones if free)
    singular_values : (p,)         of the scaled Jacobian, descending (1/m-equivalent units)
    condition_number : float       s_max / s_min over the identifiable parameters kept free
    rank : int
    null_space : (p - rank, p)     unidentifiable combinations (scaled parameters)
    combinations : list of dict    each null vector as {name: loading} (|loading| > 0.05)
    fixed : tuple of str           parameters held at their prior values instead
    free : tuple of str
    """

    names: tuple
    singular_values: np.ndarray
    condition_number: float
    rank: int
    null_space: np.ndarray
    combinations: list
    fixed: tuple
    free: tuple


def identifiability(g: Geometry, data: CalibrationData, *, frame: bool = False, use_lasers: bool = True,
                    bore=None, rtol: float = 1e-8, max_sigma: float = 1e-3) -> Identifiability:
    """SVD, condition number and null space of the identification problem at ``g`` (see module).

    A singular value s of the weighted, scaled Jacobian is the inverse standard deviation (in
    metre equivalents) of its parameter combination. A combination counts as unidentifiable
    if ``s < rtol * s_max`` (numerically null) or ``1 / s > max_sigma`` (so poorly determined
    that it is no calibration: by default worse than 1 mm; e.g. the tilt of the whole machine
    against a free CMM frame, seen only through the second-order change of the motor-path
    scale). ``bore`` (6,) m adds the runner-bore offsets (:func:`predict`) at these values.
    """
    jac, _ = scaled_jacobian(g, data, frame, bore)
    if not use_lasers:
        jac = jac.reshape(len(data.encoders), 6, -1)[:, :3].reshape(-1, jac.shape[-1])
    names = PARAMETER_NAMES + (BORE_NAMES if bore is not None else ()) + (FRAME_NAMES if frame else ())
    sv, vt = np.linalg.svd(jac, full_matrices=True)[1:]
    rank = int(np.sum(sv > max(rtol * sv[0], 1.0 / max_sigma)))
    null = vt[rank:]
    combos = [{names[j]: float(v[j]) for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.05} for v in null]
    _, _, piv = scipy.linalg.qr(jac, mode="economic", pivoting=True)
    fixed = tuple(names[j] for j in sorted(piv[rank:]))
    free_idx = sorted(piv[:rank])
    sv_free = np.linalg.svd(jac[:, free_idx], compute_uv=False)
    return Identifiability(names=names, singular_values=sv, condition_number=float(sv_free[0] / sv_free[-1]),
                           rank=rank, null_space=null, combinations=combos, fixed=fixed,
                           free=tuple(names[j] for j in free_idx))


@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    geometry : Geometry            the calibrated machine
    vector : (21,)                 its parameters (PARAMETER_NAMES order)
    covariance : (21, 21)          sigma^2 (J^T W J)^-1 with the a-priori sigmas; zero rows and
                                   columns for fixed parameters
    sigma : (21,)                  sqrt of its diagonal (SI: m, 1, m, rad)
    identifiability : Identifiability
    residual_rms_tip, residual_rms_laser : m   RMS of the final residuals
    chi2_per_dof : float           weighted cost / (6 n - free); about 1 if the model fits
    nfev : int
    bore, bore_sigma : (6,) m or None   runner-bore offsets (``bore_offsets=True``)
    """

    geometry: Geometry
    vector: np.ndarray
    covariance: np.ndarray
    sigma: np.ndarray
    identifiability: Identifiability
    residual_rms_tip: float
    residual_rms_laser: float
    chi2_per_dof: float
    nfev: int
    bore: np.ndarray | None = None
    bore_sigma: np.ndarray | None = None


def calibrate(prior: Geometry, data: CalibrationData, *, fixed=None, bore_offsets: bool = False,
              rtol: float = 1e-8, max_sigma: float = 1e-3) -> Calibration:
    """Identify all identifiable parameters from ``data``, starting at (and fixing others to) ``prior``.

    Parameters
    ----------
    prior : Geometry
        Start and values of fixed parameters (the nominal machine or the paper's calibration).
    data : CalibrationData
    fixed : iterable of str, optional
        Parameters to hold; by default those :func:`identifiability` finds unidentifiable.
    bore_offsets : bool
        Also identify the 6 runner-bore offsets (:data:`BORE_NAMES`, Table 1's eb) as nuisance
        parameters: they move the tip through the mechanism but not the measuring model
        (``|p_i - tip|`` differs from the axis distance by ``|o_i|^2 / 2 l``, ~1e-10 m), so
        they are reported in ``bore``, not written to the Geometry; ``covariance`` is then the
        21 parameters' marginal covariance.
    rtol, max_sigma : float
        Thresholds of the identifiability analysis (see :func:`identifiability`).
    """
    n = len(data.encoders)
    if n < 4:
        raise IdentificationError(f"need at least 4 calibration poses, got {n}")
    b0 = np.zeros(6) if bore_offsets else None
    ident = identifiability(prior, data, bore=b0, rtol=rtol, max_sigma=max_sigma)
    names = ident.names
    fix = ident.fixed if fixed is None else tuple(fixed)
    unknown = [f for f in fix if f not in names]
    if unknown:
        raise IdentificationError(f"unknown parameter names {unknown}; expected {names}")
    free = np.array([nm not in fix for nm in names])
    scale = np.concatenate([PARAMETER_SCALE, np.ones(len(names) - 21)])
    v0 = np.concatenate([geometry_vector(prior), np.zeros(len(names) - 21)])
    w = data.weights()
    obs = np.concatenate([data.tip_cmm, data.lasers], axis=-1)

    def at(u):
        v = v0.copy()
        v[free] += u / scale[free]
        return geometry_from_vector(prior, v[:21]), (v[21:] if bore_offsets else None)

    def fun(u):
        g, b = at(u)
        tip, las = predict(g, data.encoders, b)
        return ((np.concatenate([tip, las], -1) - obs) * w).ravel()

    def jac(u):
        g, b = at(u)
        _, _, j = identification_jacobian(g, data.encoders)
        if bore_offsets:
            j = np.concatenate([j, _bore_jacobian(g, data.encoders, b)], -1)
        return (j * w[:, None] / scale)[..., free].reshape(6 * n, -1)

    sol = scipy.optimize.least_squares(fun, np.zeros(int(free.sum())), jac=jac, method="lm",
                                       xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200)
    g, b = at(sol.x)
    jf = jac(sol.x)
    cov_all = np.zeros((len(names), len(names)))
    cov_all[np.ix_(free, free)] = np.linalg.inv(jf.T @ jf) / np.outer(scale[free], scale[free])
    res = (sol.fun.reshape(n, 6) / w)
    dof = max(6 * n - int(free.sum()), 1)
    # the analysis at the solution, reporting the parameters this fit actually held
    final_ident = dataclasses.replace(identifiability(g, data, bore=b, rtol=rtol, max_sigma=max_sigma),
                                      fixed=tuple(fix), free=tuple(nm for nm in names if nm not in fix))
    cov = cov_all[:21, :21]
    return Calibration(geometry=g, vector=geometry_vector(g), covariance=cov, sigma=np.sqrt(np.diag(cov)),
                       identifiability=final_ident,
                       residual_rms_tip=float(np.sqrt(np.mean(res[:, :3] ** 2))),
                       residual_rms_laser=float(np.sqrt(np.mean(res[:, 3:] ** 2))),
                       chi2_per_dof=float(np.sum(sol.fun ** 2) / dof), nfev=int(sol.nfev),
                       bore=b, bore_sigma=None if b is None else np.sqrt(np.diag(cov_all)[21:]))
