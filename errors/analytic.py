"""The analytical error model (AM, paper §5.1): covariance ``A_F = J A_p J^T`` (Eq 10).

First order (GUM law of propagation of uncertainty, matrix form of GUM Supplement 2 §6):
per point the 3 x 3 covariance of the tip, the standard deviations sigma_x, sigma_y,
sigma_z, the volumetric figure of the paper's Fig 12, ``3 sqrt(sigma_x^2 + sigma_y^2 +
sigma_z^2)``, and the 95 % coverage ellipsoid of GUM Supplement 2 §6.5: for a trivariate
Gaussian ``(y - eta)^T A_F^-1 (y - eta) <= k^2`` with ``k^2`` the 95 % quantile of chi^2
with 3 degrees of freedom, k = 2.796 (not the univariate 2 or 1.96).

The paper mode's first-order validity (:func:`height_nonlinearity`): a computed pivot height
is ``z_j = z_0 +- sqrt(D) / a`` (Eq 5). With ``rho = sigma(dz_j) / |dz_j|`` from the AM, the
relative size of the neglected second-order term of the square root is about ``rho / 2``,
and the chance that a trial has ``D < 0`` (no real height at all) is ``Phi(-1 / (2 rho))``.
``rho > 0.1`` (a 5 % distortion; 3e-7 of trials without a root) is where we call first order
failed a priori; the Monte Carlo confirms it (:mod:`errors.montecarlo`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from kinematics import inv3, jit
from kinematics.linalg import eigvalsh3

from .exceptions import InputError
from .jacobian import input_maps, jacobian
from .model import NominalState, _check_mode
from .components import fill_component_columns
from .parameters import INDEX, N_PARAMETERS, InputModel
from .thermal import add_thermal_columns

__all__ = ["K95_3D", "AnalyticResult", "propagate", "analytic_model", "coverage_factor",
           "ellipsoid_axes", "mahalanobis2", "joint_covariance", "height_nonlinearity", "NONLINEARITY_LIMIT",
           "chi2_ppf", "chi2_quantile", "normal_quantile", "normal_pdf"]

#: rho above which the paper mode's first-order model is declared failed (module docstring).
NONLINEARITY_LIMIT = 0.1


# ---- quantiles without scipy.stats ----------------------------------------------------------
# scipy.stats takes 0.6 s to import and scipy.special 0.2 s; the two distributions needed here
# are closed forms: the normal quantile from the standard library (Wichura's AS 241, as
# scipy.special.ndtri to a few ulps) and the chi^2 quantile of integer degrees of freedom by
# Newton's method on its regularised incomplete gamma function, which for integer and half-integer
# order is a finite sum of positive terms. Tested against scipy.stats.


def normal_quantile(p: float) -> float:
    """Quantile of the standard normal distribution, 0 < p < 1."""
    from statistics import NormalDist  # 3 ms to import: only when asked

    return NormalDist().inv_cdf(p)


def normal_pdf(z):
    """Density of the standard normal distribution at z (array or float)."""
    return np.exp(-np.square(z) / 2.0) / math.sqrt(2.0 * math.pi)


def _chi2_tails(x: float, dof: int):
    """(P, Q, density) of chi^2 with integer ``dof`` at x > 0, each from positive terms only."""
    a, y = 0.5 * dof, 0.5 * x
    density = math.exp((a - 1.0) * math.log(x) - y - a * math.log(2.0) - math.lgamma(a))
    if dof % 2 == 0:  # Q(m, y) = e^-y sum_{j<m} y^j / j!
        term = q = math.exp(-y)
        for j in range(1, dof // 2):
            term *= y / j
            q += term
    else:  # Q(m + 1/2, y) = erfc(sqrt y) + e^-y sum_{j<m} y^(j+1/2) / Gamma(j + 3/2)
        q = math.erfc(math.sqrt(y))
        term = math.exp(-y) * math.sqrt(y) / math.gamma(1.5)
        for j in range(dof // 2):
            if j:
                term *= y / (j + 0.5)
            q += term
    if y < a + 1.0:  # P(a, y) = y^a e^-y / Gamma(a) sum_k y^k / (a (a+1) ... (a+k))
        term = s = 1.0 / a
        k = 1
        while term >= 1e-17 * s:
            term *= y / (a + k)
            s += term
            k += 1
        p = math.exp(a * math.log(y) - y - math.lgamma(a)) * s
    else:
        p = 1.0 - q
    return p, q, density


def chi2_ppf(q, dof):
    """``scipy.stats.chi2.ppf(q, dof)`` by its own definition, ``2 gammaincinv(dof / 2, q)``, the
    same numbers to the bit (a test), from ``scipy.special`` (imported here at first use, ~0.2 s;
    scipy.stats costs ~0.7 s more): arrays, any dof > 0. The checks' intervals use it where their
    figures are scipy's; :func:`chi2_quantile` is the scalar quantile that needs no scipy."""
    from scipy import special

    return 2.0 * special.gammaincinv(np.asarray(dof, float) / 2, q)


def chi2_quantile(p: float, dof: int) -> float:
    """Quantile of chi^2 with ``dof`` (a positive integer) degrees of freedom, 0 < p < 1.

    Newton's method from the Wilson-Hilferty start, kept inside a bisection bracket; the
    residual is taken in the smaller tail (P below the median, Q above), so the result is
    accurate to a few ulps (2e-15 relative against 40-digit arithmetic, 1 <= dof <= 30).
    """
    if not (isinstance(dof, (int, np.integer)) and dof >= 1):
        raise InputError(f"degrees of freedom must be a positive integer, got {dof!r}")
    return _chi2_quantile(float(p), int(dof))


@functools.lru_cache(maxsize=256)
def _chi2_quantile(p: float, dof: int) -> float:
    if not 0 < p < 1:
        raise InputError(f"probability must lie in (0, 1), got {p}")
    h = 2.0 / (9.0 * dof)
    z = 4.91 * (p**0.14 - (1.0 - p) ** 0.14)  # Tukey's lambda approximation: a start only
    x = dof * (1.0 - h + z * math.sqrt(h)) ** 3
    if not x > 0:
        x = 1e-3 * dof
    lo, hi = 0.0, math.inf
    upper = p > 0.5
    for _ in range(200):
        cp, cq, f = _chi2_tails(x, dof)
        r = cq - (1.0 - p) if upper else p - cp  # > 0: x is below the quantile
        if r > 0:
            lo = max(lo, x)
        else:
            hi = min(hi, x)
        xn = x + r / f if f > 0 else math.inf
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * x
        if abs(xn - x) <= 1e-16 * x:
            return xn
        x = xn
    return x


def coverage_factor(p: float = 0.95, dim: int = 3) -> float:
    """k of the p coverage hyperellipsoid of a ``dim``-variate Gaussian (S2 §6.5.2)."""
    if not 0 < p < 1:
        raise InputError(f"coverage probability must lie in (0, 1), got {p}")
    return float(math.sqrt(chi2_quantile(p, dim)))


#: GUM S2 coverage factor of the 95 % ellipsoid in 3-D: sqrt(chi2.ppf(0.95, 3)).
K95_3D = coverage_factor(0.95, 3)


def propagate(jac, input_covariance) -> np.ndarray:
    """``J A J^T`` (Eq 10): (..., 3, N) and (N, N) -> (..., 3, 3)."""
    j = np.asarray(jac, dtype=float)
    a = np.asarray(input_covariance, dtype=float)
    if np.count_nonzero(a - np.diag(np.diag(a))) == 0:  # diagonal A: (J s)(J s)^T
        js = j * np.sqrt(np.diag(a))
        return js @ np.swapaxes(js, -1, -2)
    return j @ a @ np.swapaxes(j, -1, -2)


def joint_covariance(jac, systematic, random=None, point_covariance=None) -> np.ndarray:
    """The joint covariance of the tip errors at n points of one machine, (3n, 3n) m^2.

    A systematic input (one value per machine) is shared by every point, a random one is new
    at each measurement: ``C[k, m] = J_k A_sys J_m^T + delta_km (J_k A_rand J_k^T + P_k)``, blocks
    of 3 in point order (x, y, z of point 1, then point 2, ...).

    Parameters
    ----------
    jac : (n, 3, N)                 the Jacobians at the points
    systematic, random : (N, N)     input covariances (``InputModel.split_covariance``)
    point_covariance : (3, 3) or (n, 3, 3), optional   independent per-point terms (e.g. a
                                    reference instrument's noise)
    """
    j = np.asarray(jac, dtype=float)
    n = j.shape[0]
    flat = j.reshape(3 * n, -1)
    c = flat @ np.asarray(systematic, dtype=float) @ flat.T
    diag = np.zeros((n, 3, 3))
    if random is not None:
        diag += j @ np.asarray(random, dtype=float) @ np.swapaxes(j, -1, -2)
    if point_covariance is not None:
        diag += np.broadcast_to(np.asarray(point_covariance, dtype=float), (n, 3, 3))
    for k in range(n):
        c[3 * k:3 * k + 3, 3 * k:3 * k + 3] += diag[k]
    return c


def mahalanobis2(dev, covariance) -> np.ndarray:
    """``dev^T C^-1 dev`` for dev (..., 3) and C broadcastable (..., 3, 3) (symmetric)."""
    ci = inv3(np.asarray(covariance, dtype=float))
    x, y, z = dev[..., 0], dev[..., 1], dev[..., 2]
    return (ci[..., 0, 0] * x * x + ci[..., 1, 1] * y * y + ci[..., 2, 2] * z * z
            + 2.0 * (ci[..., 0, 1] * x * y + ci[..., 0, 2] * x * z + ci[..., 1, 2] * y * z))


def ellipsoid_axes(covariance, k: float = K95_3D):
    """Semi-axes (..., 3) m (ascending) and unit axis directions (..., 3, 3) (columns) of
    the ellipsoid ``x^T C^-1 x <= k^2``."""
    w, v = np.linalg.eigh(covariance)
    return k * np.sqrt(np.clip(w, 0.0, None)), v


@dataclasses.dataclass(frozen=True, eq=False)
class AnalyticResult:
    """The AM at a batch of points (shape S).

    Attributes
    ----------
    tip : (*S, 3) m                 nominal tip (the estimate y = F(x))
    jacobian : (*S, 3, N)           Eq (11) and the bore offsets
    covariance : (*S, 3, 3) m^2     Eq (10)
    sigma : (*S, 3) m               sigma_x, sigma_y, sigma_z
    volumetric_3sigma : (*S,) m     3 sqrt(sigma_x^2 + sigma_y^2 + sigma_z^2) (Fig 12)
    k : float                       95 % ellipsoid coverage factor (2.796)
    semi_axes : (*S, 3) m           of the 95 % ellipsoid
    nonlinearity : (*S,)            rho of the paper mode (0 in encoder mode)
    first_order_ok : (*S,) bool     finite Jacobian and rho <= NONLINEARITY_LIMIT
    mode : str
    """

    tip: np.ndarray
    jacobian: np.ndarray
    covariance: np.ndarray
    sigma: np.ndarray
    volumetric_3sigma: np.ndarray
    k: float
    semi_axes: np.ndarray
    nonlinearity: np.ndarray
    first_order_ok: np.ndarray
    mode: str


def height_nonlinearity(state: NominalState, inputs: InputModel, *, reference="b") -> np.ndarray:
    """rho = max_j sigma(dz_j) / |dz_j| of the paper mode's computed heights (...,).

    ``dz_j = (p_j - p_r) . s_j / |s_j|^2`` is the offset of the computed motor coordinate
    from the double root of Eq (5); sigma(dz_j) its first-order standard uncertainty.
    Infinite where a pivot is level with the reference.
    """
    r = _check_mode("paper", reference)
    dpdq, _ = input_maps(state, mode="paper", reference=reference)
    s = state.geometry.motor_direction
    cov = inputs.covariance
    out = np.zeros(state.shape)
    for j in (k for k in range(3) if k != r):
        row = dpdq[..., 3 * j + 2, :] / s[j, 2]  # d z_j / dq (motor coordinate)
        with np.errstate(invalid="ignore", over="ignore"):
            sd = np.sqrt(np.einsum("...i,ij,...j->...", row, cov, row))
            dz = np.abs((state.pivots[..., j, :] - state.pivots[..., r, :]) @ s[j]) / (s[j] @ s[j])
            rho = np.where(dz > 0, sd / dz, np.inf)
        out = np.maximum(out, np.where(np.isfinite(rho), rho, np.inf))
    return out


def analytic_model(state: NominalState, inputs: InputModel, *, mode: str = "encoder",
                   reference="b", jac=None) -> AnalyticResult:
    """The AM at every point of ``state`` (Eqs 10-13).

    Parameters
    ----------
    state : NominalState, batch shape S
    inputs : InputModel        the input covariance A_p (full matrix allowed)
    mode, reference            measuring model (see :mod:`errors.model`)
    jac : (*S, 3, N), optional   a Jacobian already computed
    """
    _check_mode(mode, reference)
    if (jac is None and mode == "encoder" and not np.any(inputs.epsilon[INDEX.thermal])
            and not np.any(inputs.epsilon[INDEX.components])
            and jit.use(int(np.prod(state.shape, dtype=np.int64)), _BREAK_EVEN_AM)):
        # the fused kernel's statistics need neither the thermal nor the components' columns (their
        # sigma is 0): they are added after
        j, cov, sigma, vol, finite, axes = _encoder_fused(state, inputs)
        add_thermal_columns(state, j)
        fill_component_columns(state.geometry, j)
    else:
        j = (jacobian(state, mode=mode, reference=reference, inputs=inputs) if jac is None
             else np.asarray(jac, float))
        cov, sigma, vol, finite, axes = _point_statistics(j, inputs)
    if mode == "paper":
        rho = height_nonlinearity(state, inputs, reference=reference)
    else:
        rho = np.zeros(state.shape)
    ok = finite & (rho <= NONLINEARITY_LIMIT)
    return AnalyticResult(tip=state.tip, jacobian=j, covariance=cov, sigma=sigma,
                          volumetric_3sigma=vol, k=K95_3D, semi_axes=axes, nonlinearity=rho,
                          first_order_ok=ok, mode=mode)


# points on which the numpy statistics cost what loading numba once does (kinematics.jit)
_BREAK_EVEN_AM = 1_000_000


def _point_statistics(j, inputs: InputModel):
    """cov = J A J^T + tip term, sigma, volumetric 3 sigma, finite and the 95 % semi-axes of
    the Jacobians j (*S, 3, N): the fused kernel, or numpy (the reference)."""
    shape = j.shape[:-2]
    a = np.asarray(inputs.covariance, dtype=float)
    n = int(np.prod(shape, dtype=np.int64))
    if jit.use(n, _BREAK_EVEN_AM):
        jf = np.ascontiguousarray(j.reshape(n, 3, j.shape[-1]))
        out = _outputs(n)
        jit.kernels("errors._kernels_am").am_statistics(jf, *_kernel_inputs(inputs), *out)
        return _finish(out, shape)
    with np.errstate(invalid="ignore", over="ignore"):
        cov = propagate(j, a) + inputs.tip_covariance()
        sigma = np.sqrt(np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0.0, None))
        vol = 3.0 * np.sqrt(np.sum(sigma**2, axis=-1))
    finite = np.all(np.isfinite(cov), axis=(-2, -1))
    axes = np.full(shape + (3,), np.nan)
    if np.any(finite):
        axes[finite] = K95_3D * np.sqrt(np.clip(eigvalsh3(cov[finite]), 0.0, None))
    return cov, sigma, vol, finite, axes


def _kernel_inputs(inputs: InputModel):
    a = np.ascontiguousarray(inputs.covariance, dtype=float)
    diagonal = bool(np.count_nonzero(a - np.diag(np.diag(a))) == 0)
    return a, diagonal, np.ascontiguousarray(inputs.tip_covariance(), dtype=float), K95_3D


def _outputs(n):
    """cov, sigma, vol, axes, finite, close for n points (the kernels' outputs)."""
    return (np.empty((n, 3, 3)), np.empty((n, 3)), np.empty(n), np.empty((n, 3)),
            np.empty(n, bool), np.empty(n, bool))


def _finish(out, shape):
    cov, sigma, vol, axes, finite, close = out
    if np.any(close):  # eigenvalues too close for the trigonometric method: LAPACK's
        axes[close] = K95_3D * np.sqrt(np.clip(np.linalg.eigvalsh(cov[close]), 0.0, None))
    return (cov.reshape(shape + (3, 3)), sigma.reshape(shape + (3,)), vol.reshape(shape),
            finite.reshape(shape), axes.reshape(shape + (3,)))


def _encoder_fused(state: NominalState, inputs: InputModel):
    """The encoder-mode Jacobian and its statistics in one kernel pass (numba)."""
    shape = state.shape
    n = int(np.prod(shape, dtype=np.int64))
    jac = np.empty((n, 3, N_PARAMETERS))
    out = _outputs(n)
    rows = (np.ascontiguousarray(a, dtype=np.int64) for a in (INDEX.pivot, INDEX.length, INDEX.common_length))
    jit.kernels("errors._kernels_am").am_encoder(
        np.ascontiguousarray(state.tip.reshape(n, 3)), np.ascontiguousarray(state.pivots.reshape(n, 9)),
        np.ascontiguousarray(state.lengths.reshape(n, 3)), *rows, *_kernel_inputs(inputs), jac, *out)
    return (jac.reshape(shape + (3, N_PARAMETERS)),) + _finish(out, shape)
