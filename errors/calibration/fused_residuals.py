"""Full-parameter calibration from the fused residuals: all six readings per pose, the state a
nuisance (issue 13).

Why a second identification. The encoder-mode identification (:func:`~.solve.calibrate`) takes
the encoders as exact inputs and fits, per pose, the master CMM's tip and the three laser
readings predicted by the mechanism at those encoders (6 equations). Its laser equations are
already the frame's closure, but read with exact encoders. The fused measuring mode
(:func:`kinematics.fuse`) treats all six readings as noisy: the state (the motor coordinates z)
is estimated from them under the frame's constraints, and the residual ``y - h(z_hat)`` (3
degrees of freedom per pose) says how far the readings are from every state of the model's
geometry. This module identifies the geometry with those residuals:

    min over theta, z_1..z_n   sum_k |W^1/2 (h_theta(z_k) - y_k)|^2  [+ |tip_theta(z_k) - t_k|^2 / sigma_cmm^2]

``y_k`` the six readings (encoders, lasers r_i), ``h_theta(z) = (z, L_theta(z) - d)`` their
prediction by the mechanism (:func:`~.model.predict`, with the bore offsets when identified),
``W = diag(sigma_encoder^-2 x 3, sigma_laser^-2 x 3)`` the readings' random noise (the systematic
errors are what is identified, so they are not in the weights), ``t_k`` the master CMM's tip.
Without the reference, the minimum over each z_k at fixed theta is the fused estimate with the
weights W (:func:`kinematics.fuse` with ``covariance = W^-1``: tested), and the problem in theta
alone is the fused residuals stacked over the poses (variable projection): 3 equations per pose,
Jacobian ``P_k J_theta`` with ``P_k = I - J_z (J_z^T J_z)^-1 J_z^T`` the projection off the
state's directions (:func:`fused_identifiability` analyses that reduced Jacobian). With the
reference, the state is estimated from all nine observations; to first order that is the fused
residual's chi^2 plus the master CMM's misfit of the fused tip under ``sigma_cmm^2 I +`` the fused
tip's covariance (a GLS residual and its estimate are uncorrelated): 6 equations per pose.

Which equations, and why. ``reference=True`` (the default, ``tetracmm calibrate --mode fused``)
keeps the master CMM's tips: the readings alone cannot fix the machine's place (the fused
residuals do not change when the whole machine moves rigidly: its translations and the rotation
about the vertical; its tilts only to second order) nor, with bore offsets, three combinations of
the offsets across the legs with the dead distances, and the measuring modes report tips in the
CMM's frame, so a calibration for measuring needs the reference; the fused residuals replace the
encoder mode's exact-encoder laser equations. ``reference=False`` is the self-calibration from
the redundancy alone: :func:`fused_identifiability` says what it identifies (rank, the parameters
it must hold, the combinations it cannot see); those are held at the prior, never fitted
(measured on the twin: rank 18 of 27, README).

Jacobian (tested against central differences): d/d theta the identification Jacobian at the
states z_k (:func:`~.jacobians.identification_jacobian`, analytic; encoder rows zero); d/dz_k
``[I; L_z; M]`` (:func:`errors.fused.frame_maps`: d lengths / dz and d tip / dz of the frame).
With bore offsets the mechanism is :func:`~.model.predict`'s Newton closure, which has no closed
form here: then every column is a central difference of it (the bore offsets' always,
:func:`~.jacobians.bore_jacobian`); the no-bore analytic columns would be off by a relative 1e-4,
enough to move a noisy fit's optimum, so they are not used there.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import Geometry

from ..exceptions import IdentificationError
from ..fused import frame_maps
from ..model import NominalState
from .identifiability import Identifiability, analyse
from .jacobians import bore_jacobian, identification_jacobian
from .model import (_SIGMA_FLOOR, BORE_NAMES, GEOMETRY_PARAMETER_NAMES, CalibrationData, geometry_from_vector,
                    geometry_vector, parameter_scale, predict)
from .solve import Calibration, free_parameters

__all__ = ["FUSED_RESIDUALS", "fused_weights", "fused_residuals", "fused_identifiability", "fused_calibrate"]

#: what :attr:`Calibration.residuals` says of the identifications (JSON ``identified_with``)
FUSED_RESIDUALS = {
    True: "fused residuals (all six readings, the encoders noisy, the state estimated per pose under the "
          "frame's constraints) and the master CMM's tips",
    False: "fused residuals alone (self-calibration from the six readings' redundancy, no reference)",
}


def fused_weights(data: CalibrationData, reference: bool = True) -> np.ndarray:
    """1/sigma of a pose's rows (encoders, lasers[, CMM tip]), (6,) or (9,) 1/m."""
    s = [data.sigma_encoder] * 3 + [data.sigma_laser] * 3 + ([data.sigma_cmm] * 3 if reference else [])
    return 1.0 / np.maximum(np.array(s), _SIGMA_FLOOR)


def _state_jacobian(g: Geometry, z, bore, h: float = 1e-7) -> np.ndarray:
    """d(tip, lasers)/d motors at z (n, 3): (n, 6, 3)."""
    if bore is None or not np.any(bore):
        maps = frame_maps(NominalState.from_motors(g, z))
        return np.concatenate([maps["M"], maps["L_z"]], axis=-2)
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        cols.append((np.concatenate(predict(g, z + e, bore), -1) - np.concatenate(predict(g, z - e, bore), -1))
                    / (2 * h))
    return np.stack(cols, -1)


def _geometry_differences(g: Geometry, z, bore, h: float = 1e-7) -> np.ndarray:
    """d(tip, lasers)/d the 21 parameters of the bore-offset mechanism, central differences
    (steps of ``h`` metre equivalents), (n, 6, 21)."""
    v, scale = geometry_vector(g), parameter_scale(g)
    cols = []
    for k in range(21):
        e = np.zeros(21)
        e[k] = h / scale[k]
        plus = np.concatenate(predict(geometry_from_vector(g, v + e), z, bore), -1)
        minus = np.concatenate(predict(geometry_from_vector(g, v - e), z, bore), -1)
        cols.append((plus - minus) / (2 * e[k]))
    return np.stack(cols, -1)


def fused_residuals(geometry: Geometry, data: CalibrationData, states, *, reference: bool = True, bore=None,
                    jacobians: bool = True):
    """The residuals at geometry, bore offsets and states z_k (n, 3) m, unweighted (SI, m):
    ``(residual (n, k), d residual / d theta (n, k, p), d residual / d z (n, k, 3))``, rows per pose
    encoders, lasers and (``reference``) the CMM tip, predicted minus observed (k = 9 or 6);
    p = 21 (+ 6 with ``bore``); ``jacobians=False``: the residual only (None, None)."""
    z = np.asarray(states, dtype=float)
    if z.shape != data.encoders.shape:
        raise IdentificationError(f"states must have the encoders' shape {data.encoders.shape}, got {z.shape}")
    tip, las = predict(geometry, z, bore)
    rows = [z - data.encoders, las - data.lasers] + ([tip - data.tip_cmm] if reference else [])
    if not jacobians:
        return np.concatenate(rows, -1), None, None
    if bore is None or not np.any(bore):
        _, _, jt = identification_jacobian(geometry, z)  # (n, 6: tip, lasers, 21)
    else:  # the bores bend the mechanism's closure: the 21 columns of that mechanism
        jt = _geometry_differences(geometry, z, bore)
    if bore is not None:
        jt = np.concatenate([jt, bore_jacobian(geometry, z, bore)], axis=-1)
    jz = _state_jacobian(geometry, z, bore)
    n, p = len(z), jt.shape[-1]
    d_theta = [np.zeros((n, 3, p)), jt[:, 3:]] + ([jt[:, :3]] if reference else [])
    d_z = [np.broadcast_to(np.eye(3), (n, 3, 3)), jz[:, 3:]] + ([jz[:, :3]] if reference else [])
    return np.concatenate(rows, -1), np.concatenate(d_theta, -2), np.concatenate(d_z, -2)


def _reduced(jt, jz):
    """The per-pose projection of jt (n, k, p) off the columns of jz (n, k, 3): (n, k, p)."""
    q, _ = np.linalg.qr(jz)
    return jt - q @ (np.swapaxes(q, -1, -2) @ jt)


def fused_identifiability(geometry: Geometry, data: CalibrationData, *, states=None, reference: bool = True,
                          bore=None, rtol: float = 1e-8, max_sigma: float = 1e-3) -> Identifiability:
    """What the fused residuals identify at geometry and states (default the encoders): the
    analysis of :func:`~.identifiability.identifiability` (same scaling and thresholds) on the
    reduced Jacobian, the weighted, scaled theta-Jacobian projected per pose off the state's
    three directions (module docstring)."""
    z = data.encoders if states is None else states
    _, jt, jz = fused_residuals(geometry, data, z, reference=reference, bore=bore)
    w = fused_weights(data, reference)
    scale = parameter_scale(geometry) if bore is None else np.r_[parameter_scale(geometry), np.ones(6)]
    red = _reduced(jt * w[:, None] / scale, jz * w[:, None])
    names = GEOMETRY_PARAMETER_NAMES + (BORE_NAMES if bore is not None else ())
    return analyse(red.reshape(-1, red.shape[-1]), names, rtol=rtol, max_sigma=max_sigma)


def fused_calibrate(prior: Geometry, data: CalibrationData, *, reference: bool = True, fixed=None,
                    bore_offsets: bool = False, rtol: float = 1e-8, max_sigma: float = 1e-3) -> Calibration:
    """Identify the geometry from the fused residuals (module docstring), starting at ``prior``.

    Parameters as :func:`~.solve.calibrate`; ``reference`` keeps the master CMM's tips (False:
    self-calibration from the readings alone). The parameters :func:`fused_identifiability`
    finds unidentifiable (or those in ``fixed``) are held at the prior's values. Returns a
    :class:`~.solve.Calibration` with ``residuals`` naming these equations and ``states`` the
    estimated motor coordinates (n, 3) m; ``covariance`` is the parameters' marginal covariance
    (the states eliminated), ``residual_rms_tip`` NaN without the reference.
    """
    n = len(data.encoders)
    if n < 4:
        raise IdentificationError(f"need at least 4 calibration poses, got {n}")
    b0 = np.zeros(6) if bore_offsets else None
    ident = fused_identifiability(prior, data, reference=reference, bore=b0, rtol=rtol, max_sigma=max_sigma)
    names = ident.names
    fix, free, scale, v0 = free_parameters(prior, ident, fixed)
    nf = int(free.sum())
    w = fused_weights(data, reference)
    k = len(w)

    def at(x):
        v = v0.copy()
        v[free] += x[:nf] / scale[free]
        return geometry_from_vector(prior, v[:21]), (v[21:] if bore_offsets else None), x[nf:].reshape(n, 3)

    def fun(x):
        g, b, z = at(x)
        return (fused_residuals(g, data, z, reference=reference, bore=b, jacobians=False)[0] * w).ravel()

    def jac(x):
        g, b, z = at(x)
        _, jt, jz = fused_residuals(g, data, z, reference=reference, bore=b)
        out = np.zeros((n, k, nf + 3 * n))
        out[..., :nf] = (jt * w[:, None] / scale)[..., free]
        for i in range(n):
            out[i, :, nf + 3 * i:nf + 3 * i + 3] = jz[i] * w[:, None]
        return out.reshape(n * k, -1)

    x0 = np.concatenate([np.zeros(nf), np.asarray(data.encoders, float).ravel()])
    if fixed is not None and nf:  # a caller's choice: the free parameters must be identifiable (as analyse judges)
        g0, bore0, z0 = at(x0)
        _, jt0, jz0 = fused_residuals(g0, data, z0, reference=reference, bore=bore0)
        sv = np.linalg.svd(_reduced(jt0 * w[:, None] / scale, jz0 * w[:, None]).reshape(n * k, -1)[:, free],
                           compute_uv=False)
        rank = int(np.sum(sv > max(rtol * sv[0], 1.0 / max_sigma)))
        if rank < nf:
            raise IdentificationError(f"with {sorted(fix)} held, {nf} parameters are free but these equations identify "
                                      f"only {rank} combinations of them; hold at least {ident.fixed} (the "
                                      f"unidentifiable ones fused_identifiability finds) or as many others")
    import scipy.optimize  # at first use: importing the package stays light (kinematics._lazy)

    sol = scipy.optimize.least_squares(fun, x0, jac=jac, method="lm", x_scale="jac",
                                       xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200)
    g, b, z = at(sol.x)
    res, jt, jz = fused_residuals(g, data, z, reference=reference, bore=b)
    red_all = _reduced(jt * w[:, None] / scale, jz * w[:, None]).reshape(n * k, -1)
    red = red_all[:, free]
    cov_all = np.zeros((len(names), len(names)))
    cov_all[np.ix_(free, free)] = np.linalg.inv(red.T @ red) / np.outer(scale[free], scale[free])
    dof = max(k * n - 3 * n - nf, 1)
    # the analysis at the solution (fused_identifiability's), reporting the parameters this fit held
    final = dataclasses.replace(analyse(red_all, names, rtol=rtol, max_sigma=max_sigma),
                                fixed=tuple(fix), free=tuple(nm for nm in names if nm not in fix))
    cov = cov_all[:21, :21]
    return Calibration(geometry=g, vector=geometry_vector(g), covariance=cov, sigma=np.sqrt(np.diag(cov)),
                       identifiability=final,
                       residual_rms_tip=float(np.sqrt(np.mean(res[:, 6:] ** 2))) if reference else float("nan"),
                       residual_rms_laser=float(np.sqrt(np.mean(res[:, 3:6] ** 2))),
                       chi2_per_dof=float(np.sum(sol.fun ** 2) / dof), nfev=int(sol.nfev),
                       bore=b, bore_sigma=None if b is None else np.sqrt(np.diag(cov_all)[21:]),
                       covariance_all=None if b is None else cov_all, residuals=FUSED_RESIDUALS[bool(reference)],
                       states=z)
