"""The mechanism: motor heights <-> probe tip, for the simulator, planning and the workspace.

Forward: the pivots follow from the motors; the apex is the point that sees the three pivots
at the frame's leg angles. The pairwise pivot distances fix the leg lengths (law of cosines,
``|p_i - p_j|^2 = l_i^2 + l_j^2 - 2 l_i l_j cos(theta_ij)``, solved by Newton's method), and
trilateration (Eqs 1-3) gives the tip. Inverse: the motor heights at which the legs through
the pivots meet at the given tip at the frame's angles (Newton's method on the three motor
coordinates). Both are batched and exact to rounding (about 1e-16 m).
"""

from __future__ import annotations

import dataclasses
import math
import weakref

import numpy as np

from .exceptions import InputError, OutOfWorkspace, SingularConfiguration
from .geometry import PAIRS, Geometry
from .linalg import det3, inv3, solve3
from .trilateration import _kernel_1, trilaterate, trilateration_jacobians

__all__ = ["Pose", "forward", "inverse", "motor_jacobian", "singular_margin", "limit_violations",
           "home_pose", "home_leg_directions", "forward_groups", "inverse_each"]

_I = np.array([p[0] for p in PAIRS])
_J = np.array([p[1] for p in PAIRS])
_MAX_ITER = 40
_INVERSE_ITER = 80
_TRUST_START = 0.05  # m, largest first motor step of the inverse
_TRUST_MAX = 0.2
_TIP_TOL = 1e-15  # m, inverse stops here (or where no step improves the tip any more)
_TIP_ACCEPT = 1e-12  # m, inverse accepts a solution this close
_HOME_CACHE: "weakref.WeakKeyDictionary[Geometry, np.ndarray]" = weakref.WeakKeyDictionary()


@dataclasses.dataclass(frozen=True, eq=False)
class Pose:
    """A configuration of the machine (batched: every field has the batch shape first).

    Attributes
    ----------
    motors : (..., 3) m       motor coordinates z_a, z_b, z_c (pivot heights relative to home)
    tip : (..., 3) m          probe tip (the frame's apex)
    pivots : (..., 3, 3) m    pivot centres, legs a, b, c on axis -2
    lengths : (..., 3) m      leg lengths l_i = |p_i - tip|
    rotation : (..., 3, 3)    frame orientation: world = rotation @ body
    tilt : (..., 3) rad       angle of each leg from its home direction (spherical-joint tilt)
    ok : (...,) bool          False where no solution was found (non-strict calls only)
    """

    motors: np.ndarray
    tip: np.ndarray
    pivots: np.ndarray
    lengths: np.ndarray
    rotation: np.ndarray
    tilt: np.ndarray
    ok: np.ndarray

    def to_dict(self) -> dict:
        """JSON-ready SI values: ``motors``, ``tip``, ``pivots``, ``lengths``, ``rotation``, ``tilt``."""
        return {k: getattr(self, k).tolist() for k in
                ("motors", "tip", "pivots", "lengths", "rotation", "tilt")}


def _as_points(x, name) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[-1:] != (3,):
        raise InputError(f"{name} must have shape (..., 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite, got {a.tolist() if a.size < 10 else 'non-finite values'}")
    return a


def _pair_cos(geometry: Geometry) -> np.ndarray:
    return np.cos(geometry.leg_angles)


def _solve_lengths(pivots, cos_pair):
    """Leg lengths from the pivots' pairwise distances and the frame's angles (Newton)."""
    d2 = np.sum((pivots[..., _I, :] - pivots[..., _J, :]) ** 2, axis=-1)  # (..., 3) pairs
    # start: each pair as an isosceles triangle, l = d / sqrt(2 (1 - cos theta)), averaged per leg
    iso = np.sqrt(d2 / (2.0 * (1.0 - cos_pair)))
    l = 0.5 * (iso + iso[..., [2, 0, 1]])  # leg a in pairs 0 and 2, b in 0 and 1, c in 1 and 2
    rows = np.arange(3)
    converged = np.zeros(l.shape[:-1], dtype=bool)
    for _ in range(_MAX_ITER):
        li, lj = l[..., _I], l[..., _J]
        r = li * li + lj * lj - 2.0 * cos_pair * li * lj - d2
        jac = np.zeros(l.shape[:-1] + (3, 3))
        jac[..., rows, _I] = 2.0 * (li - cos_pair * lj)
        jac[..., rows, _J] = 2.0 * (lj - cos_pair * li)
        step = solve3(jac, r)
        l = l - step
        converged = np.max(np.abs(step), axis=-1) <= 1e-15 * np.max(np.abs(l), axis=-1)
        if np.all(converged):
            break
    ok = converged & np.all(l > 0, axis=-1) & np.all(np.isfinite(l), axis=-1)
    return l, ok


def _assemble(geometry, motors, pivots, lengths, ok):
    tip, ok_t = trilaterate(pivots, np.where(ok[..., None], lengths, 1.0), strict=False)
    ok = ok & ok_t
    u = (pivots - tip[..., None, :]) / lengths[..., None]  # (..., 3 legs, 3) unit vectors
    body = geometry.leg_directions  # rows a, b, c
    # rotation maps body leg directions onto the world ones: R [v_a v_b v_c] = [u_a u_b u_c]
    rotation = np.swapaxes(u, -1, -2) @ np.linalg.inv(body.T)
    ok = ok & (rotation[..., 2, 2] > 0)  # the frame stands upright: apex down
    return tip, u, rotation, ok


def home_pose(geometry: Geometry) -> Pose:
    """The machine at motors = 0."""
    return forward(geometry, np.zeros(3), check_limits=False)


def home_leg_directions(geometry: Geometry) -> np.ndarray:
    """Unit leg vectors (tip to pivot, rows a, b, c) at home, in world coordinates (cached)."""
    u = _HOME_CACHE.get(geometry)
    if u is None:
        pivots = geometry.pivots(np.zeros(3))
        lengths, ok = _solve_lengths(pivots, _pair_cos(geometry))
        _, u, _, ok = _assemble(geometry, np.zeros(3), pivots, lengths, ok)
        if not ok:
            raise SingularConfiguration("the machine has no solution at home (motors = 0)")
        u.setflags(write=False)
        _HOME_CACHE[geometry] = u
    return u


def _tilt(u, home_u):
    return np.arccos(np.clip(np.sum(u * home_u, axis=-1), -1.0, 1.0))


def limit_violations(geometry: Geometry, pose: Pose) -> dict[str, np.ndarray]:
    """Boolean masks (batch shape) of the limits each configuration violates.

    Keys: ``motor_stroke``, ``leg_length``, ``joint_tilt`` (only if the machine sets a tilt
    limit), ``no_solution`` (the mechanism has no solution there).
    """
    lo, hi = geometry.motor_stroke
    lmin, lmax = geometry.leg_length_limits
    with np.errstate(invalid="ignore"):
        out = {
            "motor_stroke": np.any((pose.motors < lo) | (pose.motors > hi), axis=-1),
            "leg_length": np.any((pose.lengths < lmin) | (pose.lengths > lmax), axis=-1),
        }
        if geometry.joint_tilt_max is not None:
            out["joint_tilt"] = np.any(pose.tilt > geometry.joint_tilt_max, axis=-1)
    out["no_solution"] = ~pose.ok
    return out


def _raise_first_violation(geometry, pose):
    for name, mask in limit_violations(geometry, pose).items():
        if np.any(mask):
            k = int(np.flatnonzero(mask.reshape(-1))[0])
            flat = lambda a: a.reshape((-1,) + a.shape[mask.ndim:])[k]  # noqa: E731
            if name == "no_solution":
                raise SingularConfiguration(f"no mechanism solution for motors {flat(pose.motors).tolist()} m")
            detail = {
                "motor_stroke": f"motors {flat(pose.motors).tolist()} m outside stroke "
                                f"{geometry.motor_stroke.tolist()} m",
                "leg_length": f"leg lengths {flat(pose.lengths).tolist()} m outside "
                              f"{geometry.leg_length_limits.tolist()} m",
                "joint_tilt": f"joint tilt {np.degrees(flat(pose.tilt)).tolist()} deg beyond "
                              f"{np.degrees(geometry.joint_tilt_max or 0):.1f} deg",
            }[name]
            where = f" (at index {k})" if mask.ndim else ""
            raise OutOfWorkspace(name, detail + f" at tip {flat(pose.tip).tolist()} m" + where)


def forward(geometry: Geometry, motors, *, strict: bool = True, check_limits: bool = True) -> Pose:
    """Mechanism forward kinematics: motor coordinates -> :class:`Pose`.

    Parameters
    ----------
    motors : (..., 3) m
        Motor coordinates z_a, z_b, z_c (pivot heights relative to home).
    strict : bool
        True: raise where there is no solution or (with ``check_limits``) a limit is broken.
        False: return every point with ``pose.ok`` False (and NaN) where there is no solution.
    check_limits : bool
        With ``strict``: raise :class:`OutOfWorkspace` naming the first limit violated.
    """
    z = _as_points(motors, "motors")
    small = None
    if z.size == 3:  # one point: plain-Python arithmetic (the same bits, no per-call cost; several
        # points stay batched: the batch's Newton runs until all converge, in numpy's layouts)
        try:
            small = _forward_small(geometry, z)
        except (_Exceptional, ValueError, ZeroDivisionError, OverflowError):
            small = None
    if small is not None:
        tip, pivots, lengths, rotation, u, ok = small
    else:
        pivots = geometry.pivots(z)
        lengths, ok = _solve_lengths(pivots, _pair_cos(geometry))
        tip, u, rotation, ok = _assemble(geometry, z, pivots, lengths, ok)
    pose = Pose(motors=z, tip=tip, pivots=pivots, lengths=lengths, rotation=rotation,
                tilt=_tilt(u, home_leg_directions(geometry)), ok=ok)
    if strict:
        if check_limits:
            _raise_first_violation(geometry, pose)
        elif not np.all(ok):
            raise SingularConfiguration("no mechanism solution for some motor coordinates")
    return pose


@dataclasses.dataclass(frozen=True)
class _PoseView:
    """The fields of a :class:`Pose` that :func:`motor_jacobian` reads."""

    tip: np.ndarray
    pivots: np.ndarray
    lengths: np.ndarray


def motor_jacobian(geometry: Geometry, pose: Pose) -> np.ndarray:
    """d tip / d motors at ``pose``: (..., 3, 3), ``[..., k, i] = d x_k / d z_i``.

    Analytic: the leg lengths follow the pivots through the law-of-cosines system
    ``A dl = K dz`` and the tip follows pivots and lengths through trilateration
    (:func:`~kinematics.trilateration.trilateration_jacobians`).
    """
    p, l, s = pose.pivots, pose.lengths, geometry.motor_direction
    c = _pair_cos(geometry)
    d_dl, d_dp = trilateration_jacobians(pose.tip, p, l)
    rows = np.arange(3)
    li, lj = l[..., _I], l[..., _J]
    a = np.zeros(l.shape[:-1] + (3, 3))
    a[..., rows, _I] = 2.0 * (li - c * lj)
    a[..., rows, _J] = 2.0 * (lj - c * li)
    dpp = p[..., _I, :] - p[..., _J, :]
    k = np.zeros(l.shape[:-1] + (3, 3))
    k[..., rows, _I] = 2.0 * np.sum(dpp * s[_I], -1)
    k[..., rows, _J] = -2.0 * np.sum(dpp * s[_J], -1)
    return np.einsum("...kij,ij->...ki", d_dp, s) + d_dl @ (inv3(a) @ k)


def singular_margin(geometry: Geometry, pose: Pose) -> np.ndarray:
    """det(d tip / d motors) relative to its value at home, (...,).

    1 at home, 0 on the singular surface, negative beyond it (where the map from motors to
    tip folds over and the tip no longer tells the configuration).
    """
    home = motor_jacobian(geometry, home_pose(geometry))
    return det3(motor_jacobian(geometry, pose)) / det3(home)


#: rows from which one start shared by every row (home, or a trajectory block's ``initial``) has its
#: forward computed on this many rows and broadcast (the rows are alike: each row's bits are the
#: same whatever the batch, above the few points of the Python-float paths; tested)
_SHARED_START = 16


def _inverse_batch(geometry, xf, z):
    """inverse()'s damped Newton on (n, 3) tips from (n, 3) starts: (z, err)."""
    def rows(motors):
        pose = forward(geometry, motors, strict=False, check_limits=False)
        return pose.tip, pose.pivots, pose.lengths, pose.ok

    n = len(z)
    if n > _SHARED_START and not np.any(z != z[0]):  # one start for every row: its forward once
        start = tuple(np.broadcast_to(a[:1], (n,) + a.shape[1:]) for a in rows(z[:_SHARED_START]))
    else:
        start = rows(z)
    z, err, _ = _damped_newton(geometry, xf, z, start, rows)
    return z, err


def _damped_newton(geometry, xf, z, start, rows):
    """The damped Newton of :func:`inverse` on (n, 3) tips ``xf`` from motors ``z`` (changed in
    place) whose forward is ``start`` ``(tip, pivots, lengths, ok)``, each trial's forward by
    ``rows(motors)`` (the same tuple): ``(z, err, (tip, pivots, lengths, ok))`` at the result."""
    n = len(xf)
    cur_tip, cur_piv, cur_len, ok = (a.copy() for a in start)
    err = np.linalg.norm(cur_tip - xf, axis=-1)
    err[~ok] = np.inf
    radius = np.full(n, _TRUST_START)
    active = np.flatnonzero(err > _TIP_TOL)
    for _ in range(_INVERSE_ITER):
        if active.size == 0:
            break
        here = _PoseView(cur_tip[active], cur_piv[active], cur_len[active])
        step = -solve3(motor_jacobian(geometry, here), here.tip - xf[active])
        norm = np.linalg.norm(step, axis=-1)
        scale = np.minimum(1.0, radius[active] / np.maximum(norm, 1e-300))
        trial = z[active] + scale[:, None] * step
        ttip, tpiv, tlen, tok = rows(trial)
        terr = np.linalg.norm(ttip - xf[active], axis=-1)
        better = tok & (terr < err[active])
        take = active[better]
        z[take] = trial[better]
        err[take] = terr[better]
        cur_tip[take], cur_piv[take], cur_len[take] = ttip[better], tpiv[better], tlen[better]
        ok[take] = True
        radius[active] = np.where(better, np.minimum(2.0 * radius[active], _TRUST_MAX), 0.25 * radius[active])
        active = active[(err[active] > _TIP_TOL) & (radius[active] > 1e-12)]
    return z, err, (cur_tip, cur_piv, cur_len, ok)


def forward_groups(geometry: Geometry, motors, groups=None):
    """Many :func:`forward` calls in one batch: ``(tip, pivots, lengths, rotation, ok)`` of rows
    ``motors`` (n, 3) m, each group of rows (``groups`` (n,) labels) one ``forward(strict=False)``
    call's batch, bit for bit: a group's law-of-cosines Newton runs until all its rows have
    converged (the batched code's rule; a row alone is the one-point path, the same bits), a
    finished group's rows are not stepped again. For callers that would make one call per
    configuration (the probe's trigger search, :mod:`sim.probing`)."""
    z = _as_points(motors, "motors").reshape(-1, 3)
    if groups is not None:  # None: every row alone
        labels, g, counts = np.unique(np.asarray(groups).reshape(-1), return_inverse=True, return_counts=True)
        if len(g) != len(z):
            raise InputError(f"groups must have one label per row, got {len(g)} for {len(z)} rows")
        batched = (counts > 1)[g]
        if not batched.any():
            groups = None
    pivots = geometry.pivots(z)
    cos_pair = _pair_cos(geometry)
    d2 = np.sum((pivots[..., _I, :] - pivots[..., _J, :]) ** 2, axis=-1)  # as _solve_lengths, row-wise
    iso = np.sqrt(d2 / (2.0 * (1.0 - cos_pair)))
    l = 0.5 * (iso + iso[..., [2, 0, 1]])
    rows = np.arange(3)
    converged = np.zeros(len(z), dtype=bool)
    active = np.arange(len(z))
    # solve3's einsum sums a row's three products in the order its operands' layout gives: a
    # one-row call ((0 + 2) + 1, contiguous right-hand side) and a batch's (the right-hand side
    # strided, the fancy index's layout: (0 + 1) + 2), written out per row as its group's call sums
    for _ in range(_MAX_ITER):
        la, d2a = l[active], d2[active]
        li, lj = la[..., _I], la[..., _J]
        r = li * li + lj * lj - 2.0 * cos_pair * li * lj - d2a
        jac = np.zeros(la.shape[:-1] + (3, 3))
        jac[..., rows, _I] = 2.0 * (li - cos_pair * lj)
        jac[..., rows, _J] = 2.0 * (lj - cos_pair * li)
        prod = inv3(jac) * r[..., None, :]
        if groups is None:
            step = (prod[..., 0] + prod[..., 2]) + prod[..., 1]
        else:
            step = np.where(batched[active, None], (prod[..., 0] + prod[..., 1]) + prod[..., 2],
                            (prod[..., 0] + prod[..., 2]) + prod[..., 1])
        la = la - step
        l[active] = la
        conv = np.max(np.abs(step), axis=-1) <= 1e-15 * np.max(np.abs(la), axis=-1)
        converged[active] = conv
        if conv.all():
            break
        if groups is None:
            active = active[~conv]
        else:
            still = np.zeros(len(labels), dtype=bool)
            still[g[active][~conv]] = True
            active = active[still[g[active]]]
    ok = converged & np.all(l > 0, axis=-1) & np.all(np.isfinite(l), axis=-1)
    tip, _, rotation, ok = _assemble(geometry, z, pivots, l, ok)
    return tip, pivots, l, rotation, ok


def inverse_each(geometry: Geometry, tip, initial, start=None):
    """Many one-point :func:`inverse` calls in one batch: ``(motors, err, pose)`` of tips (n, 3) m
    from starts ``initial`` (n, 3) m, each row's damped Newton on its own (its forward solves one
    group each, :func:`forward_groups`), bit for bit ``inverse(geometry, tip[k], initial=initial[k])``
    where ``err[k] <= 1e-12`` m (elsewhere that call raises or returns NaN). ``pose``
    ``(tip, pivots, lengths, ok)`` is the forward at the returned motors, which a next call
    started there takes as ``start`` (the forward at ``initial``, not recomputed)."""
    xf = _as_points(tip, "tip").reshape(-1, 3)
    z = _as_points(initial, "initial").reshape(-1, 3).copy()
    n = len(xf)
    if len(z) != n or (start is not None and len(start[0]) != n):
        raise InputError(f"inverse_each needs one start per tip: {n} tips, {len(z)} initial motors"
                         + ("" if start is None else f", {len(start[0])} start poses"))

    def rows(motors):  # the forward row by row
        tip_, piv, lengths, _, ok_ = forward_groups(geometry, motors)
        return tip_, piv, lengths, ok_

    return _damped_newton(geometry, xf, z, rows(z) if start is None else start, rows)


def inverse(geometry: Geometry, tip, *, initial=None, strict: bool = True, check_limits: bool = True):
    """Mechanism inverse kinematics: probe tip -> motor coordinates.

    Damped Newton's method on ``forward(z).tip = tip`` with the analytic
    :func:`motor_jacobian`, started at home (or at ``initial``), with a per-point trust
    radius on the motor step, so it follows the branch of configurations connected to home.

    Parameters
    ----------
    tip : (..., 3) m
    initial : (..., 3) m, optional
        Start for the motor coordinates (e.g. the solution at a neighbouring point).
    strict : bool
        True: return ``motors`` (..., 3) m, raising :class:`OutOfWorkspace` (``limit`` names
        the violated limit; ``unreachable`` where no configuration exists). False: return
        ``(motors, ok)`` with NaN rows where no configuration was found; limits are not
        checked (use :func:`limit_violations` on ``forward(geometry, motors, strict=False)``).
    """
    x = _as_points(tip, "tip")
    batch = x.shape[:-1]
    xf = x.reshape(-1, 3)
    n = len(xf)
    z = np.zeros((n, 3)) if initial is None else np.broadcast_to(
        _as_points(initial, "initial"), x.shape).reshape(-1, 3).copy()
    one = None
    if n == 1:  # one point: the same operations without numpy's per-call cost (below)
        try:
            one = _inverse_1(geometry, xf[0].tolist(), z[0].tolist())
        except (_Exceptional, ValueError, ZeroDivisionError, OverflowError):
            one = None
    if one is not None:
        z, err = np.array([one[0]]), np.array([one[1]])
    else:
        z, err = _inverse_batch(geometry, xf, z)
    ok = err <= _TIP_ACCEPT
    z[~ok] = np.nan
    z = z.reshape(batch + (3,))
    ok = ok.reshape(batch)
    if not strict:
        return z, ok
    if not np.all(ok):
        k = int(np.argmin(ok.reshape(-1)))
        raise OutOfWorkspace("unreachable", f"no configuration reaches tip {xf[k].tolist()} m")
    if check_limits:
        _raise_first_violation(geometry, forward(geometry, z, strict=False, check_limits=False))
    return z


# ---- one point: the same operations in plain Python ---------------------------------------------
# A single point's inverse (the probe's approach, one commanded centre at a time) costs numpy's
# per-call overhead several hundred times; these functions repeat the batched code's operations
# in the same order on Python floats (IEEE double, as numpy's element-wise loops), and leave to
# numpy the two operations whose summation it orders its own way (``einsum``, ``matmul``), so
# the result is the batched path's to the bit (tests/test_kinematics_mechanism.py). Anything
# exceptional (a zero determinant, a NaN start) goes back to the batched path.
class _Exceptional(Exception):
    pass


_SCALAR_CACHE: "weakref.WeakKeyDictionary[Geometry, tuple]" = weakref.WeakKeyDictionary()
_PI, _PJ = tuple(int(v) for v in _I), tuple(int(v) for v in _J)


def _scalar_constants(geometry):
    c = _SCALAR_CACHE.get(geometry)
    if c is None:
        binv = np.linalg.inv(geometry.leg_directions.T)
        c = (geometry.pivot_home.tolist(), geometry.motor_direction.tolist(), _pair_cos(geometry).tolist(),
             [float(binv[k, 2]) for k in range(3)], np.asarray(geometry.motor_direction, dtype=float))
        _SCALAR_CACHE[geometry] = c
    return c


def _inv3_1(m):
    """kinematics.linalg.inv3 of one matrix (nested lists), the same operations."""
    (a, b, c), (d, e, f), (g, h, i) = m
    adj = [e * i - f * h, c * h - b * i, b * f - c * e,
           f * g - d * i, a * i - c * g, c * d - a * f,
           d * h - e * g, b * g - a * h, a * e - b * d]
    det = a * adj[0] + b * adj[3] + c * adj[6]
    if det == 0.0 or det != det:
        raise _Exceptional
    return np.array(adj).reshape(3, 3) / det


def _solve3_1(m, b):
    return _solve3_rows([m], [b])[0]


def _solve3_rows(ms, bs):
    """kinematics.linalg.solve3 of a batch of matrices (nested lists) and right-hand sides, as
    one einsum call on arrays laid out as the batched code's (einsum's result depends on the
    rows' alignment)."""
    inv = np.concatenate([_inv3_1(m)[None] for m in ms]) if len(ms) > 1 else _inv3_1(ms[0])[None]
    return np.einsum("...ij,...j->...i", inv, np.array(bs)).tolist()


def _forward_1(const, z, upright=True):
    """(tip, pivots, lengths, ok) of forward() at one motor vector z (3 floats) (``upright``
    False: ``ok`` without the frame's upright test, which the caller makes)."""
    return _forward_rows(const, [z], upright)[0]


def _forward_rows(const, zs, upright=True):
    """:func:`_forward_1` of rows iterated together (the law-of-cosines Newton until every row
    has converged, as the batched code's). Bit for bit the batched code's for one row only:
    with several, numpy's einsum sums in the order its operands' layouts give."""
    ph, md, cos, bcol, _ = const
    ps, d2s, ls = [], [], []
    for z in zs:
        p = [[ph[i][j] + z[i] * md[i][j] for j in range(3)] for i in range(3)]
        d2 = []
        for k in range(3):
            pi, pj = p[_PI[k]], p[_PJ[k]]
            dx, dy, dz = pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]
            d2.append(dx * dx + dy * dy + dz * dz)
        iso = [math.sqrt(d2[k] / (2.0 * (1.0 - cos[k]))) for k in range(3)]
        ps.append(p)
        d2s.append(d2)
        ls.append([0.5 * (iso[0] + iso[2]), 0.5 * (iso[1] + iso[0]), 0.5 * (iso[2] + iso[1])])
    conv = [False] * len(zs)
    for _ in range(_MAX_ITER):
        rs, jacs = [], []
        for d2, l in zip(d2s, ls):
            r, jac = [], [[0.0] * 3 for _ in range(3)]
            for k in range(3):
                li, lj = l[_PI[k]], l[_PJ[k]]
                r.append(li * li + lj * lj - 2.0 * cos[k] * li * lj - d2[k])
                jac[k][_PI[k]] = 2.0 * (li - cos[k] * lj)
                jac[k][_PJ[k]] = 2.0 * (lj - cos[k] * li)
            rs.append(r)
            jacs.append(jac)
        for q, step in enumerate(_solve3_rows(jacs, rs)):
            l = [ls[q][k] - step[k] for k in range(3)]
            ls[q] = l
            conv[q] = all(v == v for v in step + l) and max(abs(v) for v in step) <= 1e-15 * max(abs(v) for v in l)
        if all(conv):
            break
    out = []
    for p, l, c in zip(ps, ls, conv):
        ok = c and all(v > 0 for v in l) and all(math.isfinite(v) for v in l)
        tip, ok_t = _trilaterate_1(p, l if ok else [1.0, 1.0, 1.0])
        ok = ok and ok_t
        if upright:
            u2 = [(p[k][2] - tip[2]) / l[k] for k in range(3)]  # rotation[2, 2] = sum_k u_k,z binv[k, 2]
            ok = ok and (u2[0] * bcol[0] + u2[1] * bcol[1] + u2[2] * bcol[2]) > 0
        out.append((tip, p, l, ok))
    return out


def _forward_small(geometry, z):
    """forward()'s Pose fields at one motor vector z (3,) or (1, 3): the row in plain Python
    (:func:`_forward_1`), the frame's rotation and tilt by the batched code itself."""
    const = _scalar_constants(geometry)
    rows = _forward_rows(const, z.reshape(-1, 3).tolist(), upright=False)
    batch = z.shape[:-1]
    tip = np.array([r[0] for r in rows]).reshape(batch + (3,))
    pivots = np.array([r[1] for r in rows]).reshape(batch + (3, 3))
    lengths = np.array([r[2] for r in rows]).reshape(batch + (3,))
    ok = np.array([r[3] for r in rows], dtype=bool).reshape(batch)
    u = (pivots - tip[..., None, :]) / lengths[..., None]
    rotation = np.swapaxes(u, -1, -2) @ np.linalg.inv(geometry.leg_directions.T)
    ok = ok & (rotation[..., 2, 2] > 0)
    return tip, pivots, lengths, rotation, u, ok


def _trilaterate_1(p, l):
    """kinematics.trilateration._kernel and trilaterate's checks at one point."""
    x, y, z, ok, nn = _kernel_1(*p[0], *p[1], *p[2], *l)
    if nn == 0.0:
        raise _Exceptional
    ok = ok and l[0] > 0 and l[1] > 0 and l[2] > 0 and math.isfinite(z)
    return ([x, y, z] if ok else [math.nan] * 3), ok


def _motor_jacobian_1(const, tip, p, l):
    """motor_jacobian() at one pose (lists): (3, 3) array."""
    _, _, c, _, s = const
    nrows = [[tip[j] - p[i][j] for j in range(3)] for i in range(3)]
    ninv = _inv3_1(nrows)
    d_dl = ninv * np.array(l)
    d_dp = ninv[:, :, None] * np.array(nrows)[None, :, :]
    a, k = [[0.0] * 3 for _ in range(3)], [[0.0] * 3 for _ in range(3)]
    sl = s.tolist()
    for q in range(3):
        i, j = _PI[q], _PJ[q]
        li, lj = l[i], l[j]
        a[q][i] = 2.0 * (li - c[q] * lj)
        a[q][j] = 2.0 * (lj - c[q] * li)
        dpp = [p[i][m] - p[j][m] for m in range(3)]
        k[q][i] = 2.0 * (dpp[0] * sl[i][0] + dpp[1] * sl[i][1] + dpp[2] * sl[i][2])
        k[q][j] = -2.0 * (dpp[0] * sl[j][0] + dpp[1] * sl[j][1] + dpp[2] * sl[j][2])
    return (np.einsum("...kij,ij->...ki", d_dp[None], s)
            + d_dl[None] @ (_inv3_1(a)[None] @ np.array(k)[None]))[0]


def _norm_1(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _inverse_1(geometry, x, z):
    """inverse()'s loop at one tip x (3 floats) from z (3 floats): (z, err)."""
    const = _scalar_constants(geometry)
    tip, piv, ln, ok = _forward_1(const, z)
    err = _norm_1([tip[k] - x[k] for k in range(3)]) if ok else math.inf
    radius = _TRUST_START
    active = err > _TIP_TOL
    for _ in range(_INVERSE_ITER):
        if not active:
            break
        jac = _motor_jacobian_1(const, tip, piv, ln).tolist()
        step = [-v for v in _solve3_1(jac, [tip[k] - x[k] for k in range(3)])]
        norm = _norm_1(step)
        if norm != norm:
            raise _Exceptional
        scale = min(1.0, radius / max(norm, 1e-300))
        trial = [z[k] + scale * step[k] for k in range(3)]
        ttip, tpiv, tln, tok = _forward_1(const, trial)
        terr = _norm_1([ttip[k] - x[k] for k in range(3)])
        better = tok and terr < err
        if better:
            z, err, tip, piv, ln = trial, terr, ttip, tpiv, tln
        radius = min(2.0 * radius, _TRUST_MAX) if better else 0.25 * radius
        active = err > _TIP_TOL and radius > 1e-12
    return z, err
