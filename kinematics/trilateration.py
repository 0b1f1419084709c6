"""The measuring model's core: the probe tip from three pivots and three leg lengths.

The tip x satisfies the paper's Eqs (1)-(3), ``|x - p_i| = l_i``. Subtracting the equations
pairwise leaves two planes (linear in x); their line meets the spheres in two points, mirror
images through the plane of the pivots; the machine's apex is the one below it.

:func:`trilaterate` is that closed form written around the pivot plane's normal n =
(p_b - p_a) x (p_c - p_a): the same algebra as Eqs (7)-(9), but it divides only by
``|n|^2`` (zero only for collinear pivots). The paper's own elimination (Eqs 7-9, kept as
:func:`trilaterate_eqs7to9` for the record and tested against this one) divides by pivot
height differences, which vanish at home where the three pivots are level.

Two implementations of the closed form: numpy (:func:`_kernel` on chunks, two threads), the
reference, and a fused numba kernel (:func:`kinematics._kernels.trilaterate_rows`: the same
operations in the same order, one pass over the data, prange over points), which runs when
:mod:`kinematics.jit` says the job is large enough to pay for loading numba.
"""

from __future__ import annotations

import math
import os

import numpy as np

from . import jit
from .exceptions import InputError, NoIntersection, SingularConfiguration
from .linalg import inv3

__all__ = [
    "trilaterate",
    "trilaterate_eqs7to9",
    "trilaterate_plain",
    "trilateration_jacobians",
    "COLLINEAR_TOLERANCE",
]

# |n|^2 / (|e|^2 |f|^2) = sin^2 of the angle at pivot a below which the pivots count as collinear.
COLLINEAR_TOLERANCE = 1e-12
_CHUNK = 32768  # points per kernel call: temporaries stay in cache, ufunc overhead stays small
_THREADS = max(1, min(2, os.cpu_count() or 1))
_POOL = None  # concurrent.futures.ThreadPoolExecutor, made on first use
# points on which the numpy path (1.1e7 points/s) costs what loading numba once does (kinematics.jit)
_BREAK_EVEN = 5_000_000
_BREAK_EVEN_JAC = 1_500_000  # the same for trilateration_jacobians (3.3e6 points/s in numpy)


def _pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=_THREADS, thread_name_prefix="trilaterate")
    return _POOL


def _kernel(p, l, out, ok):
    """Closed form on one contiguous chunk: p (n, 9) row-major a,b,c; l (n, 3); out (n, 3).

    ``ok`` (n,) bool receives whether the point has a unique apex-below root; the reason for
    a failure is worked out again by :func:`_diagnose` (rare path).
    """
    ax, ay, az = p[:, 0], p[:, 1], p[:, 2]
    ex = p[:, 3] - ax
    ey = p[:, 4] - ay
    ez = p[:, 5] - az
    fx = p[:, 6] - ax
    fy = p[:, 7] - ay
    fz = p[:, 8] - az
    nx = ey * fz
    nx -= ez * fy
    ny = ez * fx
    ny -= ex * fz
    nz = ex * fy
    nz -= ey * fx
    ee = ex * ex
    ee += ey * ey
    ee += ez * ez
    ff = fx * fx
    ff += fy * fy
    ff += fz * fz
    ef = ex * fx
    ef += ey * fy
    ef += ez * fz
    nn = ee * ff
    nn -= ef * ef  # = |n|^2 (Lagrange identity), det of the Gram matrix of e, f
    la, lb, lc = l[:, 0], l[:, 1], l[:, 2]
    la2 = la * la
    k1 = ee + la2
    k1 -= lb * lb
    k1 *= 0.5
    k2 = ff + la2
    k2 -= lc * lc
    k2 *= 0.5
    # x = p_a + s e + t f + h n, with (s, t) from the Gram system, h from |x - p_a| = l_a.
    inv = np.divide(1.0, nn)
    s = k1 * ff
    s -= k2 * ef
    s *= inv
    t = k2 * ee
    t -= k1 * ef
    t *= inv
    h = s * k1
    h += t * k2  # |s e + t f|^2 = s k1 + t k2
    np.subtract(la2, h, out=h)
    h *= inv
    # valid: collinearity margin, real root, plane not vertical (nz != 0 picks "below")
    ee *= ff
    ee *= COLLINEAR_TOLERANCE
    np.greater(nn, ee, out=ok)
    ok &= h >= 0.0
    ok &= nz != 0.0
    np.sqrt(h, out=h)
    h *= np.sign(nz)
    np.negative(h, out=h)  # the root below the pivot plane
    o = out[:, 0]
    np.multiply(s, ex, out=o)
    o += ax
    ex = t * fx
    o += ex
    ex = h * nx
    o += ex
    o = out[:, 1]
    np.multiply(s, ey, out=o)
    o += ay
    ey = t * fy
    o += ey
    ey = h * ny
    o += ey
    o = out[:, 2]
    np.multiply(s, ez, out=o)
    o += az
    ez = t * fz
    o += ez
    ez = h * nz
    o += ez


def _diagnose(p9, l3):
    """The reason one point failed (the slow path of :func:`trilaterate`)."""
    a, b, c = p9.reshape(3, 3)
    e, f = b - a, c - a
    n = np.cross(e, f)
    if not n @ n > COLLINEAR_TOLERANCE * (e @ e) * (f @ f):
        return SingularConfiguration(f"pivots are collinear: {p9.reshape(3, 3).tolist()} m")
    if n[2] == 0.0:
        return SingularConfiguration("the pivot plane is vertical: no root lies below it")
    if np.any(l3 <= 0) or not np.all(np.isfinite(l3)):
        return NoIntersection(f"leg lengths must be positive and finite, got {l3.tolist()} m")
    return NoIntersection(
        f"spheres |x - p_i| = l_i do not meet: lengths {l3.tolist()} m "
        f"for pivots {p9.reshape(3, 3).tolist()} m")


#: points up to which :func:`trilaterate` runs :func:`_kernel_scalar` (numpy's per-call cost dominates)
_SCALAR_POINTS = 8


def _kernel_scalar(p, l, out, ok):
    """:func:`_kernel` on Python floats, for a few points (:func:`_kernel_1` row by row)."""
    for r, (row, lr) in enumerate(zip(p.tolist(), l.tolist())):
        out[r, 0], out[r, 1], out[r, 2], ok[r], _ = _kernel_1(*row, *lr)


def _kernel_1(ax, ay, az, bx, by, bz, cx, cy, cz, la, lb, lc):
    """:func:`_kernel` at one point on Python floats: the same IEEE operations in the same order
    (so the same bits, tested), numpy's inf/NaN where it divides by zero or takes the root of a
    negative number. Returns ``(x, y, z, ok, nn)``, ``ok`` the kernel's (apex-below root of a
    non-degenerate triangle) and ``nn`` the triangle's squared doubled area (0: degenerate)."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    fx, fy, fz = cx - ax, cy - ay, cz - az
    nx = ey * fz - ez * fy
    ny = ez * fx - ex * fz
    nz = ex * fy - ey * fx
    ee = ex * ex + ey * ey + ez * ez
    ff = fx * fx + fy * fy + fz * fz
    ef = ex * fx + ey * fy + ez * fz
    nn = ee * ff - ef * ef
    la2 = la * la
    k1 = ((ee + la2) - lb * lb) * 0.5
    k2 = ((ff + la2) - lc * lc) * 0.5
    inv = 1.0 / nn if nn != 0.0 else math.copysign(math.inf, nn)
    s = (k1 * ff - k2 * ef) * inv
    t = (k2 * ee - k1 * ef) * inv
    h = (la2 - (s * k1 + t * k2)) * inv
    good = nn > ee * ff * COLLINEAR_TOLERANCE and h >= 0.0 and nz != 0.0
    h = math.sqrt(h) if h >= 0.0 else (h if math.isnan(h) else math.nan)
    sign = 1.0 if nz > 0.0 else (-1.0 if nz < 0.0 else (0.0 if nz == 0.0 else math.nan))
    h = -(h * sign)
    x = ((s * ex + ax) + t * fx) + h * nx
    y = ((s * ey + ay) + t * fy) + h * ny
    z = ((s * ez + az) + t * fz) + h * nz
    return x, y, z, good, nn


def trilaterate(pivots, lengths, *, strict: bool = True):
    """Probe tip from pivots and leg lengths, the root with the apex below the pivots.

    Closed form of Eqs. (1)-(3) (the paper's Eqs. (7)-(9) in a form without division by
    pivot height differences; see the module docstring).

    Parameters
    ----------
    pivots : (..., 3, 3) m
        Pivot centres, legs a, b, c on axis -2.
    lengths : (..., 3) m
        Leg lengths l_a, l_b, l_c (pivot centre to tip).
    strict : bool
        True: raise on any point without a unique answer. False: return ``(tip, ok)``
        with NaN rows where ``ok`` is False.

    Returns
    -------
    tip : (..., 3) m
        (and ``ok`` (...,) bool when ``strict`` is False)

    Raises
    ------
    SingularConfiguration
        Pivots collinear, or their plane vertical (no root is below it).
    NoIntersection
        The three spheres do not meet.
    """
    p = np.asarray(pivots, dtype=float)
    l = np.asarray(lengths, dtype=float)
    if p.shape[-2:] != (3, 3):
        raise InputError(f"pivots must have shape (..., 3, 3), got {p.shape}")
    if l.shape[-1:] != (3,) or l.shape[:-1] != p.shape[:-2]:
        raise InputError(f"lengths must have shape {p.shape[:-2] + (3,)}, got {l.shape}")
    batch = l.shape[:-1]
    n = int(np.prod(batch, dtype=np.int64))
    pf = np.ascontiguousarray(p.reshape(n, 9))
    lf = np.ascontiguousarray(l.reshape(n, 3))
    out = np.empty((n, 3))
    ok = np.empty(n, dtype=bool)
    if jit.use(n, _BREAK_EVEN):  # the fused kernel: same operations, one pass, both cores
        bad = jit.kernels().trilaterate_rows(pf, lf, out, ok, not strict)
        if strict:
            if bad:
                _raise_first(pf, lf, ok, batch)
            return out.reshape(batch + (3,))
        return out.reshape(batch + (3,)), ok.reshape(batch)
    starts = range(0, n, _CHUNK)
    if 0 < n <= _SCALAR_POINTS:
        starts = ()
        _kernel_scalar(pf, lf, out, ok)

    def job(i):
        j = min(i + _CHUNK, n)
        with np.errstate(all="ignore"):  # bad points are flagged in `ok`, not warned about
            _kernel(pf[i:j], lf[i:j], out[i:j], ok[i:j])

    if n > 4 * _CHUNK and _THREADS > 1:
        list(_pool().map(job, starts))
    else:
        for i in starts:
            job(i)
    ok &= np.all(lf > 0, axis=-1)  # NaN inputs fail here or propagate to NaN tips
    ok &= np.isfinite(out[:, 2])
    if strict:
        if not ok.all():
            _raise_first(pf, lf, ok, batch)
        return out.reshape(batch + (3,))
    out[~ok] = np.nan
    return out.reshape(batch + (3,)), ok.reshape(batch)


def _raise_first(pf, lf, ok, batch):
    k = int(np.argmin(ok))
    exc = _diagnose(pf[k], lf[k])
    where = f" (at index {tuple(int(v) for v in np.unravel_index(k, batch))})" if batch else ""
    raise type(exc)(str(exc) + where)


def trilaterate_plain(pivots, lengths):
    """The same closed form written plainly (whole-array numpy, no chunks, no checks).

    The reference for tests, the baseline of ``tetracmm bench``, and the complex-safe form for
    complex-step derivatives (the apex-below sign is taken from the real part of the normal).
    """
    p, l = np.asarray(pivots), np.asarray(lengths)
    a, b, c = p[..., 0, :], p[..., 1, :], p[..., 2, :]
    e, f = b - a, c - a
    n = np.stack([e[..., 1] * f[..., 2] - e[..., 2] * f[..., 1],
                  e[..., 2] * f[..., 0] - e[..., 0] * f[..., 2],
                  e[..., 0] * f[..., 1] - e[..., 1] * f[..., 0]], axis=-1)
    nn = np.sum(n * n, -1)
    ee, ff, ef = np.sum(e * e, -1), np.sum(f * f, -1), np.sum(e * f, -1)
    k1 = 0.5 * (ee + l[..., 0] ** 2 - l[..., 1] ** 2)
    k2 = 0.5 * (ff + l[..., 0] ** 2 - l[..., 2] ** 2)
    s = (k1 * ff - k2 * ef) / nn
    t = (k2 * ee - k1 * ef) / nn
    h = -np.sign(n[..., 2].real) * np.sqrt((l[..., 0] ** 2 - (s * k1 + t * k2)) / nn)
    return a + s[..., None] * e + t[..., None] * f + h[..., None] * n


def trilateration_jacobians(tip, pivots, lengths):
    """First-order sensitivities of the tip to the lengths and to the pivots.

    Differentiating ``|x - p_i|^2 = l_i^2`` gives ``N dx = diag(l) dl + (n_i . dp_i)_i`` with
    rows ``n_i = x - p_i`` of N.

    Returns
    -------
    d_dl : (..., 3, 3)
        ``d_dl[..., k, i] = d x_k / d l_i``.
    d_dp : (..., 3, 3, 3)
        ``d_dp[..., k, i, j] = d x_k / d p_{i, j}`` (pivot i, coordinate j).
    """
    x = np.asarray(tip, dtype=float)
    p = np.asarray(pivots, dtype=float)
    l = np.asarray(lengths, dtype=float)
    if x.shape[-1:] == (3,) and p.shape[-2:] == (3, 3) and l.shape[-1:] == (3,):
        batch = np.broadcast_shapes(x.shape[:-1], p.shape[:-2], l.shape[:-1])
        n = int(np.prod(batch, dtype=np.int64))
        if jit.use(n, _BREAK_EVEN_JAC):  # the same products, fused (kinematics._kernels)
            d_dl, d_dp = np.empty((n, 3, 3)), np.empty((n, 3, 3, 3))
            jit.kernels().trilateration_jacobian_rows(
                np.ascontiguousarray(np.broadcast_to(x, batch + (3,)).reshape(n, 3)),
                np.ascontiguousarray(np.broadcast_to(p, batch + (3, 3)).reshape(n, 9)),
                np.ascontiguousarray(np.broadcast_to(l, batch + (3,)).reshape(n, 3)), d_dl, d_dp)
            return d_dl.reshape(batch + (3, 3)), d_dp.reshape(batch + (3, 3, 3))
    nrows = x[..., None, :] - p
    ninv = inv3(nrows)  # (..., 3, 3), ninv[..., k, i]
    d_dl = ninv * l[..., None, :]
    d_dp = ninv[..., :, :, None] * nrows[..., None, :, :]
    return d_dl, d_dp


def trilaterate_eqs7to9(pivots, lengths, reference: int = 1):
    """The paper's explicit elimination, Eqs. (7)-(9), for the record.

    Coordinates are shifted so the reference pivot i (index 0, 1, 2 = a, b, c; the paper's
    Fig 4 holds b stationary) has z_i = 0, as in the paper ("the stationary point will have
    z = -z_i, and z_i = 0"). With c_k = l_k^2 - x_k^2 - y_k^2 - z_k^2, subtracting Eq (i)
    from Eqs (in) and (ip) gives two planes; eliminating z between them gives x = A + B y
    (Eq 9), back-substitution z = F + D y (Eq 8), and Eq (i) a quadratic u y^2 + v y + w = 0
    (Eq 7). The apex-below root is taken. Divides by z_in and by a 2x2 determinant of height
    differences: undefined (raises) where the pivots are level, e.g. at home.

    Parameters and returns as :func:`trilaterate` (strict).
    """
    p = np.array(pivots, dtype=float)
    l = np.asarray(lengths, dtype=float)
    i, inn, ip = reference, (reference + 1) % 3, (reference - 1) % 3
    shift = p[..., i, 2].copy()
    p[..., :, 2] -= shift[..., None]
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    c = l**2 - x**2 - y**2 - z**2
    # plane (k) - (i):  -2 (x_k - x_i) X - 2 (y_k - y_i) Y - 2 z_k Z = c_k - c_i   (z_i = 0)
    zin, zip_ = z[..., inn], z[..., ip]
    # eliminate Z: multiply (in) by z_ip and (ip) by z_in and subtract
    gin, gip = c[..., inn] - c[..., i], c[..., i] - c[..., ip]
    # (in): 2(x_i - x_in) X + 2(y_i - y_in) Y - 2 z_in Z = gin
    # (ip) rewritten as (i) - (ip): 2(x_ip - x_i) X + 2(y_ip - y_i) Y + 2 z_ip Z = gip
    ax_in, ay_in = 2 * (x[..., i] - x[..., inn]), 2 * (y[..., i] - y[..., inn])
    ax_ip, ay_ip = 2 * (x[..., ip] - x[..., i]), 2 * (y[..., ip] - y[..., i])
    # z_ip * (in) + z_in * (ip):  (z_ip ax_in + z_in ax_ip) X + (z_ip ay_in + z_in ay_ip) Y = z_ip gin + z_in gip
    cx = zip_ * ax_in + zin * ax_ip
    cy = zip_ * ay_in + zin * ay_ip
    rhs = zip_ * gin + zin * gip
    if np.any(np.abs(zin) < 1e-12) or np.any(np.abs(cx) < 1e-15):
        raise SingularConfiguration("Eqs (7)-(9) divide by pivot height differences, which are zero here")
    A = rhs / cx  # Eq (9): x = A + B y
    B = -cy / cx
    # Eq (8) from (in): Z = (ax_in X + ay_in Y - gin) / (2 z_in) = F + D y
    F = (ax_in * A - gin) / (2 * zin)
    D = (ax_in * B + ay_in) / (2 * zin)
    # Eq (7): (i) |X - p_i|^2 = l_i^2 with X = A + B y, Z = F + D y, z_i = 0
    u = 1 + B**2 + D**2
    v = 2 * D * F + 2 * B * (A - x[..., i]) - 2 * y[..., i]
    w = (A - x[..., i]) ** 2 + y[..., i] ** 2 + F**2 - l[..., i] ** 2
    disc = v**2 - 4 * u * w
    if np.any(disc < 0):
        raise NoIntersection("spheres do not meet (Eq 7 has no real root)")
    roots = np.stack([(-v + np.sqrt(disc)) / (2 * u), (-v - np.sqrt(disc)) / (2 * u)], -1)
    zs = F[..., None] + D[..., None] * roots
    k = np.argmin(zs, axis=-1)[..., None]
    yy = np.take_along_axis(roots, k, -1)[..., 0]
    return np.stack([A + B * yy, yy, F + D * yy + shift], axis=-1)
