"""Full-parameter calibration, the solve: weighted least squares over the identifiable parameters.

``scipy.optimize.least_squares`` (Levenberg-Marquardt) minimises the weighted residuals of
the master-CMM tips and the laser readings with the analytic Jacobian; the parameters that
:func:`~.identifiability.identifiability` finds unidentifiable are held at their prior values.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import Geometry

from ..exceptions import IdentificationError
from .identifiability import Identifiability, identifiability
from .jacobians import bore_jacobian, identification_jacobian
from .model import CalibrationData, geometry_from_vector, geometry_vector, parameter_scale, predict

__all__ = ["Calibration", "calibrate", "ENCODER_RESIDUALS"]

#: what :attr:`Calibration.residuals` says of :func:`calibrate` (JSON ``identified_with``)
ENCODER_RESIDUALS = ("encoder-mode residuals (the encoders taken as exact): the master CMM's tips and the laser "
                     "readings the mechanism predicts at the encoders")


@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    geometry : Geometry            the calibrated machine
    vector : (21,)                 its parameters (GEOMETRY_PARAMETER_NAMES order)
    covariance : (21, 21)          sigma^2 (J^T W J)^-1 with the a-priori sigmas; zero rows and
                                   columns for fixed parameters
    sigma : (21,)                  sqrt of its diagonal (SI: m, 1, m, rad)
    identifiability : Identifiability
    residual_rms_tip, residual_rms_laser : m   RMS of the final residuals
    chi2_per_dof : float           weighted cost / (6 n - free); about 1 if the model fits
    nfev : int
    bore, bore_sigma : (6,) m or None   runner-bore offsets (``bore_offsets=True``)
    covariance_all : (21 + 6, 21 + 6) or None   the joint covariance of the 21 parameters and the
                                   bore offsets (``bore_offsets=True``; the fused mode's weights
                                   on a calibrated machine, :mod:`errors.calibration.readings`)
    residuals : str                the equations that identified the parameters (:data:`ENCODER_RESIDUALS`
                                   here; :data:`~.fused_residuals.FUSED_RESIDUALS` for
                                   :func:`~.fused_residuals.fused_calibrate`)
    states : (n, 3) m or None      the motor coordinates estimated per pose (the fused residuals'
                                   identification; None here: the encoders taken as exact)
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
    covariance_all: np.ndarray | None = None
    residuals: str = ""
    states: np.ndarray | None = None

    def __post_init__(self):
        if not self.residuals:
            object.__setattr__(self, "residuals", ENCODER_RESIDUALS)


def free_parameters(prior: Geometry, ident: Identifiability, fixed=None):
    """The parameters an identification holds and fits: ``(fix, free, scale, v0)``, the names
    held (``fixed``, or the unidentifiable ones ``ident`` found), the mask (len(ident.names),) of
    the free ones, each parameter's scale (the geometry's, 1 for bore offsets) and the prior's
    vector (bore offsets 0). An unknown name in ``fixed`` is an IdentificationError."""
    names = ident.names
    fix = ident.fixed if fixed is None else tuple(fixed)
    unknown = [f for f in fix if f not in names]
    if unknown:
        raise IdentificationError(f"unknown parameter names {unknown}; expected {names}")
    free = np.array([nm not in fix for nm in names])
    scale = np.concatenate([parameter_scale(prior), np.ones(len(names) - 21)])
    v0 = np.concatenate([geometry_vector(prior), np.zeros(len(names) - 21)])
    return fix, free, scale, v0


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
    fix, free, scale, v0 = free_parameters(prior, ident, fixed)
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
            j = np.concatenate([j, bore_jacobian(g, data.encoders, b)], -1)
        return (j * w[:, None] / scale)[..., free].reshape(6 * n, -1)

    import scipy.optimize  # at first use: importing the package stays light (kinematics._lazy)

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
                       bore=b, bore_sigma=None if b is None else np.sqrt(np.diag(cov_all)[21:]),
                       covariance_all=None if b is None else cov_all)
