"""The fused measuring mode: the machine's state from all six readings under the frame's
constraints, by weighted least squares (Gauss-Newton), with its covariance and residual.

Readings, in :data:`READINGS` order: the motor encoders z_a, z_b, z_c and the leg lengths
l_a, l_b, l_c (from the lasers, ``l_i = d_i + r_i``, :func:`~kinematics.lengths_from_lasers`),
all in metres: six readings for three degrees of freedom, tied together by the rigid frame.

Model. The state is the motor coordinates z (3). The pivots lie on the motor paths
``p_i(z_i) = h_i + o_i + z_i s_i`` (``o_i`` optional path offsets, zero for the machine
file's paths); the frame's leg angles beta fix the leg lengths L(z) through the law of
cosines ``|p_i - p_j|^2 = l_i^2 + l_j^2 - 2 l_i l_j cos(beta_ij)`` (as
:func:`~kinematics.forward`). The predicted readings are ``h(z) = (z, L(z))``; the estimate
minimises ``(y - h(z))^T W (y - h(z))`` with ``W = C^-1``, C the readings' 6 x 6 covariance,
by Gauss-Newton, ``z <- z + N^-1 H^T W (y - h(z))``, ``H = dh/dz = [I; dL/dz]``,
``N = H^T W H``, until the step is below :data:`STEP_TOL`. The tip is the frame's apex at
the estimate (Eqs 1-3). C is given (an array, or a function of the state, then evaluated
at the start and once more at the converged state, followed by a second Gauss-Newton pass);
:mod:`errors.fused` builds it from the 15-parameter input model. On consistent readings
(those of :func:`~kinematics.forward`) the residual vanishes at the true state and the
estimate is exact to rounding whatever C is.

Results: the motors' covariance ``N^-1``, the tip's ``M N^-1 M^T`` (M = d tip / d z), the
sensitivity ``d tip / d y = M N^-1 H^T W``, the residual ``r = y - h(z_hat)`` with its
first-order covariance ``C - H N^-1 H^T`` (rank n - 3 for n readings used) and
``chi2 = r^T W r``, distributed as chi^2(n - 3) when C is the readings' covariance.

Missing readings (NaN, or False in ``use``) are left out: their rows and columns of W are
zero and the rest of W is the inverse of C's block of the readings used. Start: the encoders
(all three used), else ``initial`` for the missing ones, else the two roots of Eqs (4)-(6)
for each missing encoder from a used one (:func:`~kinematics.pivot_heights`), each
combination iterated and the best fit kept. :class:`~kinematics.Unobservable` where the
readings left do not fix three degrees of freedom: no encoder (the lasers do not see the
three motors moving together), a rank-deficient N (its smallest eigenvalue over its largest
below :data:`OBSERVABILITY_TOL`: the worst-determined direction 10^6 times less certain than
the best, e.g. one encoder with level pivots), or a second, distinct state that fits as well (chi^2 below its :data:`AMBIGUITY_P` quantile; one encoder
always has the mirror solution ``z_j -> 2 z_r - z_j`` of Eq 5): pass ``initial`` then.

Inputs may be complex (complex-step derivatives), with all encoders used or ``initial``:
the iteration stays complex, W and the covariances come from the real parts.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from .exceptions import InputError, InvalidReadings, SingularConfiguration, Unobservable
from .frame import frame_model
from .geometry import Geometry
from .linalg import inv3, solve3
from .measuring import pivot_heights
from .trilateration import trilaterate, trilaterate_plain, trilateration_jacobians

__all__ = ["READINGS", "FusedEstimate", "fuse", "reading_mask",
           "STEP_TOL", "OBSERVABILITY_TOL", "AMBIGUITY_P"]

READINGS = ("z_a", "z_b", "z_c", "l_a", "l_b", "l_c")
STEP_TOL = 1e-14  # m, Gauss-Newton stops when every motor step is this small
MAX_ITER = 40
OBSERVABILITY_TOL = 1e-12  # smallest over largest eigenvalue of N (sigma ratio 10^6)
AMBIGUITY_P = 0.999  # a second state with chi^2 below this quantile fits as well
_DISTINCT = 1e-9  # m, candidate solutions further apart than this are different states
_CHUNK = 4096  # points per pass: the temporaries stay in cache


@dataclasses.dataclass(frozen=True, eq=False)
class FusedEstimate:
    """The fused estimate at a batch of points (batch shape S).

    Attributes
    ----------
    tip : (*S, 3) m                     probe tip (the frame's apex at the estimate)
    motors : (*S, 3) m                  estimated motor coordinates
    pivots : (*S, 3, 3) m               pivots at the estimate
    lengths : (*S, 3) m                 leg lengths of the frame at the estimate
    covariance : (*S, 3, 3) m^2         of the tip, ``M N^-1 M^T``
    motor_covariance : (*S, 3, 3) m^2   of the motors, ``N^-1``
    sensitivity : (*S, 3, 6)            d tip / d readings (zero columns for unused readings)
    residual : (*S, 6) m                readings minus their prediction (NaN where unused)
    residual_covariance : (*S, 6, 6) m^2  ``C - H N^-1 H^T`` on the readings used, else 0
    chi2 : (*S,)                        ``r^T W r``
    dof : (*S,) int                     readings used minus 3
    used : (*S, 6) bool                 readings used
    iterations : int                    Gauss-Newton iterations of the last pass (of the
                                        points with encoders, or the second pass)
    ok : (*S,) bool                     False where there is no estimate (non-strict calls)

    With ``fuse(..., statistics=False)`` the covariances, sensitivity, residual and chi2 are None
    (with names, those not named).
    """

    tip: np.ndarray
    motors: np.ndarray
    pivots: np.ndarray
    lengths: np.ndarray
    covariance: np.ndarray
    motor_covariance: np.ndarray
    sensitivity: np.ndarray
    residual: np.ndarray
    residual_covariance: np.ndarray
    chi2: np.ndarray
    dof: np.ndarray
    used: np.ndarray
    iterations: int
    ok: np.ndarray


# ---- weights, iteration ------------------------------------------------------------------
def reading_mask(encoders, lengths, use=None) -> np.ndarray:
    """Readings used (..., 6): finite and not switched off by ``use``."""
    y = np.concatenate(np.broadcast_arrays(np.asarray(encoders), np.asarray(lengths)), axis=-1)
    m = ~np.isnan(y)
    return m if use is None else m & np.asarray(use, dtype=bool)


def _weight(cov, used):
    """W (n, 6, 6): inverse of C's block of the readings used, zero elsewhere."""
    m2 = used[:, :, None] & used[:, None, :]
    d = np.sqrt(np.abs(np.diagonal(cov, axis1=-2, axis2=-1)))
    d = np.where(used & (d > 0), d, 1.0)
    cs = np.where(m2, cov / (d[:, :, None] * d[:, None, :]), 0.0) + np.eye(6) * (~used)[:, None, :]
    try:
        np.linalg.cholesky(cs)
    except np.linalg.LinAlgError:
        bad = np.linalg.eigvalsh(cs)[:, 0] <= 0
        k = int(np.flatnonzero(bad)[0])
        raise InvalidReadings(f"the readings' covariance is not positive definite on the readings used "
                              f"(first at flat index {k}: {cov[k].tolist()} m^2, used {used[k].tolist()})") from None
    w = np.linalg.inv(cs) / (d[:, :, None] * d[:, None, :])
    w = 0.5 * (w + np.swapaxes(w, -1, -2))
    return np.where(m2, w, 0.0), np.where(m2, cov, 0.0)


def _gauss_newton(home, s, c, y, w, z0):
    """Weighted Gauss-Newton from z0 (n, 3): (z, done, iterations)."""
    z = np.array(z0, dtype=np.result_type(z0, y, home, c))
    l = None
    done = np.zeros(len(z), bool)
    it = 0
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for it in range(1, MAX_ITER + 1):
            _, l, lz, _ = frame_model(home, s, z, c, l)
            e = y - np.concatenate([z, l], axis=-1)
            htw = _htw(lz, w)
            step = solve3(np.einsum("nij,njk->nik", htw[..., 3:], lz) + htw[..., :3], np.einsum("nij,nj->ni", htw, e))
            z = z + step
            done = np.max(np.abs(step), axis=-1) <= STEP_TOL
            if np.all(done | ~np.all(np.isfinite(np.real(step)), -1)):
                break
    return z, done & np.all(np.isfinite(z), -1), it


def _htw(lz, w):
    """H^T W (n, 3, 6) for H = [I; lz]."""
    return w[..., :3, :] + np.einsum("nji,njk->nik", lz, w[..., 3:, :])


def _chi2(home, s, c, y, w, z):
    _, l, _, ok = frame_model(home, s, z, c, None)
    e = np.real(y - np.concatenate([z, l], axis=-1))
    return np.einsum("ni,nij,nj->n", e, w, e), ok


# ---- input -------------------------------------------------------------------------------
def _points(x, name, width, allow_nan):
    a = np.asarray(x)
    if not np.iscomplexobj(a):
        a = a.astype(float)
    if a.shape[-1:] != (width,):
        raise InvalidReadings(f"{name} must have shape (..., {width}), got {a.shape}")
    bad = np.isinf(a) if allow_nan else ~np.isfinite(a)
    if np.any(bad):
        raise InvalidReadings(f"{name} must be finite{' (NaN marks a missing reading)' if allow_nan else ''}, "
                              f"got {a[bad].ravel()[:3].tolist()} at flat index {int(np.flatnonzero(bad)[0])}")
    return a


def _covariance_array(cov):
    c = np.asarray(cov, dtype=float)
    if c.shape[-2:] != (6, 6):
        raise InvalidReadings(f"covariance must have shape (..., 6, 6), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise InvalidReadings("covariance must be finite")
    if not np.allclose(c, np.swapaxes(c, -1, -2), rtol=1e-9, atol=0):
        raise InvalidReadings("covariance must be symmetric")
    return c


def _ambiguity_threshold(dof):
    from scipy import stats  # 0.6 s to import: only when a fused estimate is made

    return stats.chi2.ppf(AMBIGUITY_P, np.maximum(dof, 1))


def fuse(geometry: Geometry, encoders, lengths, covariance, *, use=None, initial=None, leg_angles=None,
         path_offsets=None, strict: bool = True, statistics=True) -> FusedEstimate:
    """The fused estimate from encoders and leg lengths (module docstring).

    Parameters
    ----------
    geometry : Geometry               the model: motor paths and (default) leg angles
    encoders : (..., 3) m             motor encoder readings; NaN: missing
    lengths : (..., 3) m              leg lengths from the lasers; NaN: missing
    covariance : (..., 6, 6) m^2, or callable
        The readings' covariance C (:data:`READINGS` order), or ``f(motors (n, 3)) -> (n, 6, 6)``
        evaluated at the start and again at the converged state (then a second pass).
    use : (..., 6) bool, optional     readings to use (a sensor switched off: False)
    initial : (..., 3) m, optional    coarse motor coordinates, the start for missing encoders
    leg_angles : (..., 3) rad, optional   the model's frame angles (default the geometry's)
    path_offsets : (..., 3, 3) m, optional  shifts ``o_i`` of the motor paths' home points
    strict : bool
        True: raise :class:`Unobservable` (or :class:`SingularConfiguration` where the
        iteration fails); False: ``ok`` False and NaN there.
    statistics : bool, or a collection of the names of :data:`STATISTICS`
        False: only tip, motors, pivots, lengths, ok (the covariances, sensitivity, residual
        and chi2 are None), for Monte Carlo loops; names: only those (the others None; each
        the same as with True).

    Returns
    -------
    FusedEstimate
    """
    _wanted_statistics(statistics)  # bad names: before any work
    enc = _points(encoders, "encoders", 3, True)
    lns = _points(lengths, "lengths", 3, True)
    beta = np.asarray(geometry.leg_angles if leg_angles is None else leg_angles)
    offs = np.zeros((3, 3)) if path_offsets is None else np.asarray(path_offsets)
    if beta.shape[-1:] != (3,) or offs.shape[-2:] != (3, 3):
        raise InvalidReadings(f"leg_angles must be (..., 3) and path_offsets (..., 3, 3), got "
                              f"{beta.shape} and {offs.shape}")
    shapes = [enc.shape[:-1], lns.shape[:-1], beta.shape[:-1], offs.shape[:-2]]
    if use is not None:
        use = np.asarray(use, dtype=bool)
        shapes.append(use.shape[:-1])
    if initial is not None:
        initial = _points(initial, "initial", 3, False)
        shapes.append(initial.shape[:-1])
    cov_fn = covariance if callable(covariance) else None
    if cov_fn is None:
        covariance = _covariance_array(covariance)
        shapes.append(covariance.shape[:-2])
    try:
        batch = np.broadcast_shapes(*shapes)
    except ValueError:
        raise InvalidReadings(f"the inputs' batch shapes do not broadcast: {shapes}") from None
    n = int(np.prod(batch, dtype=np.int64))
    if n == 0:
        raise InvalidReadings(f"no readings: the batch shape is {batch}")

    def rows_of(a, tail):
        """a's rows for the flat batch: (source array (k, *tail), index (n,) into it)."""
        a = np.asarray(a)
        own = a.shape[:a.ndim - len(tail)]
        index = np.broadcast_to(np.arange(int(np.prod(own, dtype=np.int64))).reshape(own), batch).reshape(-1)
        return a.reshape((-1,) + tail), index

    src = {k: rows_of(v, t) for k, v, t in (("enc", enc, (3,)), ("lns", lns, (3,)), ("beta", beta, (3,)),
                                             ("offs", offs, (3, 3)))}
    if use is not None:
        src["use"] = rows_of(use, (6,))
    if initial is not None:
        src["init"] = rows_of(initial, (3,))
    if cov_fn is None:  # the weights of each distinct covariance with every reading used
        cs, ci = rows_of(covariance, (6, 6))
        src["cov"] = (cs, ci)
        try:
            src["w_all"] = (_weight(cs, np.ones((len(cs), 6), bool)), ci)
        except InvalidReadings:  # not positive definite on all six: only per used block
            pass
    parts = []
    for start in range(0, n, _CHUNK):
        rows = slice(start, min(start + _CHUNK, n))
        take = {k: (a[i[rows]] if k != "w_all" else (a[0][i[rows]], a[1][i[rows]])) for k, (a, i) in src.items()}
        parts.append(_fuse_rows(geometry, take, cov_fn, statistics))
    iters = max(p.pop("iterations") for p in parts)
    out = {k: (None if parts[0][k] is None else np.concatenate([p[k] for p in parts])) for k in parts[0]}
    ok, reason, used = out.pop("ok"), out.pop("reason"), out.pop("used")
    if strict and not np.all(ok):
        k = int(np.flatnonzero(~ok)[0])
        where = f" (at index {tuple(int(v) for v in np.unravel_index(k, batch))})" if batch else ""
        msg = str(reason[k]) + where
        if "converge" in msg or "apex" in msg:
            raise SingularConfiguration(msg)
        raise Unobservable(msg, [READINGS[i] for i in np.flatnonzero(used[k])])
    shaped = {k: (None if v is None else v.reshape(batch + v.shape[1:])) for k, v in out.items()}
    return FusedEstimate(**shaped, dof=(used.sum(-1) - 3).reshape(batch), used=used.reshape(batch + (6,)),
                         iterations=int(iters), ok=ok.reshape(batch))


def _fuse_rows(geometry, take, cov_fn, statistics):
    """:func:`fuse` on flat rows (a chunk): dict of flat outputs, ``ok``, ``reason``, ``used``."""
    enc, lns = take["enc"], take["lns"]
    n = len(enc)
    used = reading_mask(enc, lns, take.get("use"))
    bad = used[:, 3:] & (np.real(lns) <= 0)
    if np.any(bad):
        raise InvalidReadings(f"leg lengths must be positive, got {lns[bad][:3].tolist()} m")
    y = np.where(used, np.concatenate([enc, lns], axis=-1), 0.0)
    c = np.cos(take["beta"])
    s = geometry.motor_direction
    home = geometry.pivot_home + take["offs"]
    init = take.get("init")
    cplx = np.iscomplexobj(y) or np.iscomplexobj(c) or np.iscomplexobj(home)
    full = used.all(-1)

    def weights(z, rows):
        """(W, C on the readings used) at the motors z of the points ``rows``."""
        if cov_fn is None and "w_all" in take and np.all(full[rows]):
            return take["w_all"][0][rows], take["w_all"][1][rows]
        cv = cov_fn(np.real(z)) if cov_fn is not None else take["cov"][rows]
        cv = np.asarray(cv, dtype=float)
        if cv.shape != (len(z), 6, 6) or not np.all(np.isfinite(cv)):
            raise InvalidReadings(f"the covariance function must return finite (n, 6, 6), got shape {cv.shape}")
        return _weight(cv, used[rows])

    n_enc = used[:, :3].sum(-1)
    reason = np.full(n, "", dtype=object)
    ok = np.ones(n, bool)
    z0 = np.where(used[:, :3], enc, np.nan if init is None else init)
    multi = np.isnan(np.real(z0)).any(-1)
    if cplx and np.any(multi):
        raise InvalidReadings("complex readings need all three encoders or `initial`")
    none = multi & (n_enc == 0)
    reason[none] = "no encoder: the lasers do not see the three motors moving together"
    ok &= ~none
    z = np.where(np.isnan(np.real(z0)), 0.0, z0).astype(np.result_type(z0, y, home, c))
    w = np.zeros((n, 6, 6))
    cy = np.zeros((n, 6, 6))
    single = np.flatnonzero(~multi)
    iters = 0
    if single.size:
        w[single], cy[single] = weights(z0[single], single)
        z[single], done, iters = _gauss_newton(home[single], s, c[single], y[single], w[single], z0[single])
        ok[single] &= done
        reason[single[~done]] = "Gauss-Newton did not converge"
    todo = multi & ~none
    if np.any(todo):
        _candidates(geometry, home, s, c, y, enc, lns, used, take["beta"], take["offs"], weights, z, ok, reason,
                    np.flatnonzero(todo))
    if cov_fn is not None:  # the weights at the estimate, then a second pass from there
        good = np.flatnonzero(ok)
        if good.size:
            w[good], cy[good] = weights(z[good], good)
            z[good], done, iters = _gauss_newton(home[good], s, c[good], y[good], w[good], z[good])
            ok[good] &= done
            reason[good[~done]] = "Gauss-Newton did not converge"
    elif np.any(todo):
        idx = np.flatnonzero(todo)
        w[idx], cy[idx] = weights(z[idx], idx)
    out = _finish(home, s, c, y, w, cy, z, used, ok, reason, cplx, statistics)
    out.update(ok=ok, reason=reason, used=used, iterations=iters)
    return out


def _candidates(geometry, home, s, c, y, enc, lns, used, beta, offs, weights, z, ok, reason, idx):
    """Missing encoders: start from both roots of Eqs (4)-(6) for each, keep the best fit."""
    pattern = used[idx].astype(int) @ (1 << np.arange(6))
    for pat in np.unique(pattern):
        rows = idx[pattern == pat]
        u = used[rows[0]]
        r = int(np.flatnonzero(u[:3])[0])
        missing = [j for j in range(3) if not u[j]]
        if not all(u[3 + k] for k in [r] + missing):
            reason[rows] = (f"encoder(s) {missing} missing and the lengths needed to compute them are "
                            "missing too: pass `initial`")
            ok[rows] = False
            continue
        roots = []
        for hint in (1.0, -1.0):  # far above / below: the upper and the lower root
            h = np.where(u[:3], enc[rows], hint)
            zr, okr = pivot_heights(geometry, lns[rows], enc[rows, r], h, reference=r,
                                    leg_angles=beta[rows], path_offsets=offs[rows],
                                    strict=False)
            roots.append(np.where(okr[:, None], zr, enc[rows, r][:, None]))  # no real root: level
        starts = []
        for signs in itertools.product((0, 1), repeat=len(missing)):
            z0 = np.where(u[:3], enc[rows], 0.0)
            for j, sg in zip(missing, signs):
                z0[:, j] = roots[sg][:, j]
            starts.append(z0)
        k = len(starts)
        z0 = np.concatenate(starts)
        rep = np.tile(rows, k)
        zc, done, _ = _gauss_newton(home[rep], s, c[rep], y[rep], weights(z0, rep)[0], z0)
        w = weights(zc, rep)[0]
        chi, ok_m = _chi2(home[rep], s, c[rep], y[rep], w, zc)
        chi = np.where(done & ok_m, chi, np.inf).reshape(k, len(rows))
        zc = zc.reshape(k, len(rows), 3)
        best = np.argmin(chi, axis=0)
        zb = zc[best, np.arange(len(rows))]
        thr = _ambiguity_threshold(u.sum() - 3)
        other = (np.max(np.abs(zc - zb), axis=-1) > _DISTINCT) & (chi <= thr)
        amb = np.any(other, axis=0)
        z[rows] = zb
        fit = np.isfinite(chi[best, np.arange(len(rows))])
        ok[rows] &= fit & ~amb
        reason[rows[~fit]] = "Gauss-Newton did not converge from any start"
        reason[rows[amb & fit]] = (f"more than one state fits readings {[READINGS[i] for i in np.flatnonzero(u)]} "
                                   "(e.g. the mirror z_j -> 2 z_r - z_j of Eq 5): pass `initial`")


#: the statistics of a :class:`FusedEstimate` (``fuse(..., statistics=...)``)
STATISTICS = ("covariance", "motor_covariance", "sensitivity", "residual", "residual_covariance", "chi2")


def _wanted_statistics(statistics) -> frozenset:
    """The names of :data:`STATISTICS` that ``fuse(..., statistics=)`` asks for."""
    if statistics is None or isinstance(statistics, (bool, np.bool_, int, np.integer)):
        return frozenset(STATISTICS) if statistics else frozenset()  # a truth value, as before names
    if isinstance(statistics, str):
        statistics = (statistics,)
    try:
        want = frozenset(statistics)
    except TypeError:
        raise InputError(f"statistics must be a bool or names among {STATISTICS}, got {statistics!r}") from None
    if not want <= set(STATISTICS):
        raise InputError(f"statistics must be a bool or names among {STATISTICS}, got {sorted(map(str, want))}")
    return want


def _finish(home, s, c, y, w, cov_y, z, used, ok, reason, cplx, statistics):
    """Observability, the tip and (``statistics``) the covariances; ``ok``/``reason`` updated."""
    n = len(z)
    zr = np.where(ok[:, None], z, 0.0)
    p, l, lz, ok_l = frame_model(home, s, zr, c, None)
    ok &= ok_l
    lzr = np.real(lz)
    htw = _htw(lzr, w)
    nmat = np.einsum("nij,njk->nik", htw[..., 3:], lzr) + htw[..., :3]
    with np.errstate(invalid="ignore", divide="ignore"):
        fin = np.all(np.isfinite(nmat), (-2, -1))
        ev = np.linalg.eigvalsh(np.where(fin[:, None, None], nmat, np.eye(3)))
        lam = np.where(fin & (ev[:, -1] > 0), ev[:, 0] / ev[:, -1], 0.0)
    unobs = ok & (lam < OBSERVABILITY_TOL)
    reason[unobs] = "the readings used do not fix three degrees of freedom (N is rank-deficient)"
    ok &= ~unobs
    if cplx:
        tip = trilaterate_plain(p, l)
    else:
        tip, ok_t = trilaterate(p, np.where(ok[:, None], l, 1.0), strict=False)
        reason[ok & ~ok_t] = "no apex below the pivots at the estimate"
        ok &= ok_t
    out = dict(tip=tip, motors=z, pivots=p, lengths=l)
    stats_out = dict.fromkeys(STATISTICS)
    want = _wanted_statistics(statistics)
    if want:
        d_dl, d_dp = trilateration_jacobians(np.real(tip), np.real(p), np.real(l))
        m = np.einsum("nkij,ij->nki", d_dp, s) + np.einsum("nij,njk->nik", d_dl, lzr)
        ninv = inv3(nmat)
        mn = np.einsum("nij,njk->nik", m, ninv)
        e = np.where(used, np.real(y - np.concatenate([z, l], axis=-1)), 0.0)
        stats_out = {}
        if "residual_covariance" in want:
            h = np.concatenate([np.broadcast_to(np.eye(3), lzr.shape), lzr], axis=-2)
            m2 = used[:, :, None] & used[:, None, :]
            with np.errstate(invalid="ignore"):
                stats_out["residual_covariance"] = np.where(m2, cov_y - np.einsum("nij,njk,nlk->nil", h, ninv, h),
                                                            0.0)
        make = {"covariance": lambda: np.einsum("nij,nkj->nik", mn, m), "motor_covariance": lambda: ninv,
                "sensitivity": lambda: np.einsum("nij,njk->nik", mn, htw),
                "residual": lambda: np.where(used, e, np.nan), "chi2": lambda: np.einsum("ni,nij,nj->n", e, w, e)}
        stats_out.update({k: make[k]() for k in STATISTICS if k in want and k in make})
        out.update(stats_out)
    for k, v in out.items():
        if not np.all(ok):
            out[k] = np.where(ok.reshape((n,) + (1,) * (v.ndim - 1)), v, np.nan)
    for k in STATISTICS:
        out.setdefault(k, None)
    return out
