"""numba kernel of :func:`kinematics.reachable` (imported only through :mod:`kinematics.jit`).

One point at a time, the operations of the numpy reference in its order (no fastmath): the
mechanism's forward (the law-of-cosines Newton on the leg lengths, trilateration, the frame's
upright test), its analytic motor Jacobian, the damped Newton of the inverse with its trust
radius, then the limits, the joints' tilt and the singular margin at the solution, exactly as
:func:`kinematics.workspace.reachable` states them. The one difference from the numpy path: the
batched code iterates the law-of-cosines Newton until every row of its batch has converged,
this kernel each row until it has, so a row's last bits may differ; the tests hold the kernel's
motors to the reference's at 1e-12 m and its verdicts (every limit's mask) equal.
Parallel over points (each point independent). Every constant comes in as an argument, so the
cache holds no value of another file but the inlined trilateration (``kinematics/_kernels.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import jit
from ._kernels import tip_from_pivots

__all__ = ["reachable_rows", "flood_step", "FLAGS"]

_OPTS = dict(cache=True, error_model="numpy", fastmath=False)
#: the flags' columns of :func:`reachable_rows`, in the order of the reference's ``rejected`` dict
FLAGS = ("motor_stroke", "leg_length", "joint_tilt", "no_solution", "singularity")
_PI = (0, 1, 2)  # the pairs (a, b), (b, c), (c, a): kinematics.geometry.PAIRS
_PJ = (1, 2, 0)


@nb.njit(inline="always", **_OPTS)
def _inv3(a, b, c, d, e, f, g, h, i):
    """kinematics.linalg.inv3 of one row-major matrix: the adjugate over the determinant."""
    m00 = e * i - f * h
    m01 = c * h - b * i
    m02 = b * f - c * e
    m10 = f * g - d * i
    m11 = a * i - c * g
    m12 = c * d - a * f
    m20 = d * h - e * g
    m21 = b * g - a * h
    m22 = a * e - b * d
    det = a * m00 + b * m10 + c * m20
    return (m00 / det, m01 / det, m02 / det, m10 / det, m11 / det, m12 / det, m20 / det, m21 / det, m22 / det)


@nb.njit(inline="always", **_OPTS)
def _det3(a, b, c, d, e, f, g, h, i):
    """kinematics.linalg.det3 (the adjugate's first column)."""
    return a * (e * i - f * h) + b * (f * g - d * i) + c * (d * h - e * g)


@nb.njit(inline="always", **_OPTS)
def _pivots(z0, z1, z2, ph, md):
    return (ph[0, 0] + z0 * md[0, 0], ph[0, 1] + z0 * md[0, 1], ph[0, 2] + z0 * md[0, 2],
            ph[1, 0] + z1 * md[1, 0], ph[1, 1] + z1 * md[1, 1], ph[1, 2] + z1 * md[1, 2],
            ph[2, 0] + z2 * md[2, 0], ph[2, 1] + z2 * md[2, 1], ph[2, 2] + z2 * md[2, 2])


@nb.njit(inline="always", **_OPTS)
def _d2(p, i, j):
    dx = p[3 * i] - p[3 * j]
    dy = p[3 * i + 1] - p[3 * j + 1]
    dz = p[3 * i + 2] - p[3 * j + 2]
    return dx * dx + dy * dy + dz * dz


@nb.njit(**_OPTS)
def forward_point(z0, z1, z2, ph, md, cos, max_iter):
    """forward() at motors (z0, z1, z2): (pivots (9,) row-major, lengths (3,), tip (3,), ok) as tuples;
    the tip NaN where trilateration fails; ok: converged, positive lengths, trilateration (not the
    upright test: :func:`upright`)."""
    p = _pivots(z0, z1, z2, ph, md)
    d0, d1, d2 = _d2(p, 0, 1), _d2(p, 1, 2), _d2(p, 2, 0)  # the pairs (a, b), (b, c), (c, a)
    c0, c1, c2 = cos[0], cos[1], cos[2]
    iso0 = math.sqrt(d0 / (2.0 * (1.0 - c0)))
    iso1 = math.sqrt(d1 / (2.0 * (1.0 - c1)))
    iso2 = math.sqrt(d2 / (2.0 * (1.0 - c2)))
    la = 0.5 * (iso0 + iso2)
    lb = 0.5 * (iso1 + iso0)
    lc = 0.5 * (iso2 + iso1)
    conv = False
    for _ in range(max_iter):
        # residuals and Jacobian of the pairs: row k has its legs i = PAIRS[k][0], j = PAIRS[k][1]
        r0 = la * la + lb * lb - 2.0 * c0 * la * lb - d0
        r1 = lb * lb + lc * lc - 2.0 * c1 * lb * lc - d1
        r2 = lc * lc + la * la - 2.0 * c2 * lc * la - d2
        m = _inv3(2.0 * (la - c0 * lb), 2.0 * (lb - c0 * la), 0.0,
                  0.0, 2.0 * (lb - c1 * lc), 2.0 * (lc - c1 * lb),
                  2.0 * (la - c2 * lc), 0.0, 2.0 * (lc - c2 * la))
        s0 = m[0] * r0 + m[1] * r1 + m[2] * r2
        s1 = m[3] * r0 + m[4] * r1 + m[5] * r2
        s2 = m[6] * r0 + m[7] * r1 + m[8] * r2
        la = la - s0
        lb = lb - s1
        lc = lc - s2
        conv = max(abs(s0), max(abs(s1), abs(s2))) <= 1e-15 * max(abs(la), max(abs(lb), abs(lc)))
        if conv:  # NaN: never, as numpy's
            break
    ok = conv and la > 0.0 and lb > 0.0 and lc > 0.0 and np.isfinite(la) and np.isfinite(lb) and np.isfinite(lc)
    ta, tb, tc = (la, lb, lc) if ok else (1.0, 1.0, 1.0)
    x, y, w, ok_t = tip_from_pivots(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], ta, tb, tc)
    if not ok_t:
        x = y = w = np.nan
    return p, (la, lb, lc), (x, y, w), ok and ok_t


@nb.njit(inline="always", **_OPTS)
def upright(p, ln, tip, bcol):
    """The frame stands upright (rotation[2, 2] > 0: the apex below the pivots)."""
    u0 = (p[2] - tip[2]) / ln[0]
    u1 = (p[5] - tip[2]) / ln[1]
    u2 = (p[8] - tip[2]) / ln[2]
    return (u0 * bcol[0] + u1 * bcol[1] + u2 * bcol[2]) > 0.0


@nb.njit(inline="always", **_OPTS)
def _kk(p, md, i, j):
    d0 = p[3 * i] - p[3 * j]
    d1 = p[3 * i + 1] - p[3 * j + 1]
    d2 = p[3 * i + 2] - p[3 * j + 2]
    return (2.0 * (d0 * md[i, 0] + d1 * md[i, 1] + d2 * md[i, 2]),
            -2.0 * (d0 * md[j, 0] + d1 * md[j, 1] + d2 * md[j, 2]))


@nb.njit(**_OPTS)
def motor_jacobian_point(tip, p, ln, md, cos):
    """kinematics.motor_jacobian at one pose: (9,) row-major ``[3 k + i] = d x_k / d z_i``."""
    x0, x1, x2 = tip
    n = (x0 - p[0], x1 - p[1], x2 - p[2], x0 - p[3], x1 - p[4], x2 - p[5], x0 - p[6], x1 - p[7], x2 - p[8])
    ni = _inv3(n[0], n[1], n[2], n[3], n[4], n[5], n[6], n[7], n[8])
    la, lb, lc = ln
    c0, c1, c2 = cos[0], cos[1], cos[2]
    ai = _inv3(2.0 * (la - c0 * lb), 2.0 * (lb - c0 * la), 0.0,
               0.0, 2.0 * (lb - c1 * lc), 2.0 * (lc - c1 * lb),
               2.0 * (la - c2 * lc), 0.0, 2.0 * (lc - c2 * la))
    k00, k01 = _kk(p, md, 0, 1)
    k11, k12 = _kk(p, md, 1, 2)
    k22, k20 = _kk(p, md, 2, 0)
    kk = (k00, k01, 0.0, 0.0, k11, k12, k20, 0.0, k22)
    # inv3(a) @ k
    mk = (ai[0] * kk[0] + ai[1] * kk[3] + ai[2] * kk[6], ai[0] * kk[1] + ai[1] * kk[4] + ai[2] * kk[7],
          ai[0] * kk[2] + ai[1] * kk[5] + ai[2] * kk[8],
          ai[3] * kk[0] + ai[4] * kk[3] + ai[5] * kk[6], ai[3] * kk[1] + ai[4] * kk[4] + ai[5] * kk[7],
          ai[3] * kk[2] + ai[4] * kk[5] + ai[5] * kk[8],
          ai[6] * kk[0] + ai[7] * kk[3] + ai[8] * kk[6], ai[6] * kk[1] + ai[7] * kk[4] + ai[8] * kk[7],
          ai[6] * kk[2] + ai[7] * kk[5] + ai[8] * kk[8])
    out = np.empty(9)
    for k in range(3):
        d0, d1, d2 = ni[3 * k] * la, ni[3 * k + 1] * lb, ni[3 * k + 2] * lc  # d_dl[k, :]
        for i in range(3):
            e = ni[3 * k + i]
            j1 = e * n[3 * i] * md[i, 0] + e * n[3 * i + 1] * md[i, 1] + e * n[3 * i + 2] * md[i, 2]
            out[3 * k + i] = j1 + (d0 * mk[i] + d1 * mk[3 + i] + d2 * mk[6 + i])
    return (out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], out[8])


@nb.njit(**_OPTS)
def inverse_point(x0, x1, x2, z0, z1, z2, ph, md, cos, bcol, consts):
    """inverse()'s damped Newton at the tip (x0, x1, x2) from the motors (z0, z1, z2): (z0, z1, z2, err).
    consts: max_iter (lengths), inverse_iter, trust_start, trust_max, tip_tol."""
    max_iter, inv_iter = int(consts[0]), int(consts[1])
    trust_start, trust_max, tol = consts[2], consts[3], consts[4]
    p, ln, tip, ok = forward_point(z0, z1, z2, ph, md, cos, max_iter)
    ok = ok and upright(p, ln, tip, bcol)
    if ok:
        e0, e1, e2 = tip[0] - x0, tip[1] - x1, tip[2] - x2
        err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    else:
        err = np.inf
    radius = trust_start
    active = err > tol
    it = 0
    while it < inv_iter:
        it += 1
        if not active:
            break
        jac = motor_jacobian_point(tip, p, ln, md, cos)
        m = _inv3(jac[0], jac[1], jac[2], jac[3], jac[4], jac[5], jac[6], jac[7], jac[8])
        b0, b1, b2 = tip[0] - x0, tip[1] - x1, tip[2] - x2
        s0 = -(m[0] * b0 + m[1] * b1 + m[2] * b2)
        s1 = -(m[3] * b0 + m[4] * b1 + m[5] * b2)
        s2 = -(m[6] * b0 + m[7] * b1 + m[8] * b2)
        norm = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        den = norm if (norm >= 1e-300 or norm != norm) else 1e-300  # np.maximum: NaN propagates
        q = radius / den
        scale = q if (q < 1.0 or q != q) else 1.0  # np.minimum
        t0, t1, t2 = z0 + scale * s0, z1 + scale * s1, z2 + scale * s2
        tp, tln, ttip, tok = forward_point(t0, t1, t2, ph, md, cos, max_iter)
        tok = tok and upright(tp, tln, ttip, bcol)
        f0, f1, f2 = ttip[0] - x0, ttip[1] - x1, ttip[2] - x2
        terr = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        if tok and terr < err:
            z0, z1, z2, err = t0, t1, t2, terr
            p, ln, tip = tp, tln, ttip
            radius = min(2.0 * radius, trust_max)
        else:
            radius = 0.25 * radius
            if scale == 1.0:
                # a full step that failed: the next iterations repeat it (same motors, tip, Jacobian,
                # step) and fail the same way while the radius still admits the full step; each only
                # quarters the radius, so they are counted here without being computed
                while it < inv_iter and radius > 1e-12 and not (radius / den < 1.0):
                    it += 1
                    radius = 0.25 * radius
        active = err > tol and radius > 1e-12
    return z0, z1, z2, err


@nb.njit(parallel=True, **_OPTS)
def reachable_rows(x, z0, ph, md, cos, bcol, home_u, det_home, limits, consts, motors, flags):
    """reachable() at the tips x (n, 3) from the starts z0 (n, 3).

    limits: motor stroke lo, hi, leg length min, max, joint tilt max (inf: none); consts:
    :func:`inverse_point`'s and the accepted tip error. Writes motors (n, 3) (NaN where no
    configuration was found) and flags (n, 5) bool, the columns :data:`FLAGS`.
    """
    for r in nb.prange(x.shape[0]):
        a, b, c, err = inverse_point(x[r, 0], x[r, 1], x[r, 2], z0[r, 0], z0[r, 1], z0[r, 2],
                                     ph, md, cos, bcol, consts)
        found = err <= consts[5]
        if not found:  # the pose at the motors found, at home where none was (as reachable() has it)
            motors[r, 0] = motors[r, 1] = motors[r, 2] = np.nan
            a = b = c = 0.0
        else:
            motors[r, 0], motors[r, 1], motors[r, 2] = a, b, c
        p, ln, tip, ok = forward_point(a, b, c, ph, md, cos, int(consts[0]))
        ok = ok and upright(p, ln, tip, bcol)
        stroke = a < limits[0] or a > limits[1] or b < limits[0] or b > limits[1] or c < limits[0] or c > limits[1]
        length = False
        tilt = False
        for k in range(3):
            length = length or ln[k] < limits[2] or ln[k] > limits[3]
            u0 = (p[3 * k] - tip[0]) / ln[k]
            u1 = (p[3 * k + 1] - tip[1]) / ln[k]
            u2 = (p[3 * k + 2] - tip[2]) / ln[k]
            cs = u0 * home_u[k, 0] + u1 * home_u[k, 1] + u2 * home_u[k, 2]
            if cs == cs:
                cs = min(1.0, max(-1.0, cs))
            tilt = tilt or math.acos(cs) > limits[4]
        j = motor_jacobian_point(tip, p, ln, md, cos)
        margin = _det3(j[0], j[1], j[2], j[3], j[4], j[5], j[6], j[7], j[8]) / det_home
        flags[r, 0] = stroke
        flags[r, 1] = length
        flags[r, 2] = tilt
        flags[r, 3] = (not found) or (not ok)
        flags[r, 4] = (not (margin > 0.0)) and found


@nb.njit(**_OPTS)
def flood_step(cells, ok, z, wave, wave_of, visited, motors, faces):
    """One wave of the workspace's flood fill after its cells were judged: cells (k, 3) int64 of this
    wave, ok (k,), z (k, 3) their motors. Records them in visited (nx, ny, nz) bool, wave_of (grid) int32
    (``wave`` where reached) and motors (grid, 3); returns the next wave, the unvisited face neighbours
    of the cells reached now, (m, 3) int64, and their starts (m, 3): each the motors of its first
    neighbour, in the order of ``faces`` (6, 3) int64, reached in this wave (as compute_workspace's numpy path)."""
    nx, ny, nz = visited.shape
    k = cells.shape[0]
    for q in range(k):
        i, j, l = cells[q, 0], cells[q, 1], cells[q, 2]
        visited[i, j, l] = True
        if ok[q]:
            wave_of[i, j, l] = wave
        motors[i, j, l, 0], motors[i, j, l, 1], motors[i, j, l, 2] = z[q, 0], z[q, 1], z[q, 2]
    nxt = np.empty((6 * k, 3), dtype=np.int64)
    m = 0
    for q in range(k):
        if not ok[q]:
            continue
        for f in range(6):
            i, j, l = cells[q, 0] + faces[f, 0], cells[q, 1] + faces[f, 1], cells[q, 2] + faces[f, 2]
            if 0 <= i < nx and 0 <= j < ny and 0 <= l < nz and not visited[i, j, l]:
                visited[i, j, l] = True  # marked now, so it is queued once (cleared below)
                nxt[m, 0], nxt[m, 1], nxt[m, 2] = i, j, l
                m += 1
    nxt = nxt[:m].copy()
    guess = np.empty((m, 3))
    for q in range(m):
        i, j, l = nxt[q, 0], nxt[q, 1], nxt[q, 2]
        visited[i, j, l] = False
        for f in range(6):
            a, b, c = i + faces[f, 0], j + faces[f, 1], l + faces[f, 2]
            if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz and wave_of[a, b, c] == wave:
                guess[q, 0], guess[q, 1], guess[q, 2] = motors[a, b, c, 0], motors[a, b, c, 1], motors[a, b, c, 2]
                break
    return nxt, guess


jit.refresh_stale_cache(__name__, [f for f in list(globals().values())
                                   if hasattr(f, "_cache") and getattr(f, "__module__", None) == __name__])
