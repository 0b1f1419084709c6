"""numba kernels of the Monte Carlo (imported only through :mod:`kinematics.jit`).

- :func:`mc_encoder_block`: one Monte Carlo block in encoder mode, fused: per point, every
  trial's perturbed pivots and lengths (as :func:`errors.model.measured_tip`), the tip
  (:func:`kinematics._kernels.tip_from_pivots`), then the point's statistics while its
  deviations are still in cache; the (M, n, 3) deviations never exist as one array.
- :func:`block_stats`: the same statistics of deviations computed elsewhere (paper mode).
- :func:`normal_rows`: the block's normal draws (:mod:`errors._normal`: a counter-based
  stream, so the parallel chunks give the numpy reference's bits on any number of threads).

The statistics repeat the numpy reference (:func:`errors.montecarlo._block_stats`):
sums over the trials in trial order (as numpy's reduction over axis 0), two passes
(mean, then centred moments), the reference's Mahalanobis form, and the quantiles of
``numpy.quantile`` (``linear``) and ``inverted_cdf`` -- the exact order statistics, found by
selection: one pass collects each tail beyond a threshold put where a normal distribution
would have 1.5 times the tail's probability (a coordinate's two tails in one row, split
after), and the order statistics are selected among those candidates (a few hundred values,
branch-free Lomuto rounds); if the candidates do not reach the wanted rank (a far from normal
distribution) the rank is selected among all values instead. Either way the answer is the
same order statistic.
"""

from __future__ import annotations

import contextlib
import math

import numba as nb
import numpy as np

from kinematics import jit
from kinematics._kernels import tip_from_pivots

from ._normal import GAMMA, SLOW_WORDS, ZIGGURAT_R

__all__ = ["mc_encoder_block", "block_stats", "normal_rows", "work_size", "threads", "one_point_chunks",
           "thread_count"]

_OPTS = dict(cache=True, error_model="numpy", fastmath=False)


# ---- selection ------------------------------------------------------------------------------
@nb.njit(**_OPTS)
def _select(a, n, k):
    """Partially order a[:n] in place so that a[k] is its k-th smallest (0-based); return it."""
    lo, hi = 0, n - 1
    while hi > lo:
        mid = (lo + hi) >> 1
        # median of three as the pivot, moved to a[lo]
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[hi] < a[mid]:
            a[hi], a[mid] = a[mid], a[hi]
        a[lo], a[mid] = a[mid], a[lo]
        piv = a[lo]
        i, j = lo + 1, hi
        while True:
            while i <= j and a[i] < piv:
                i += 1
            while i <= j and a[j] > piv:
                j -= 1
            if i >= j:
                break
            a[i], a[j] = a[j], a[i]
            i += 1
            j -= 1
        a[lo], a[j] = a[j], a[lo]
        if j == k:
            return a[k]
        if j < k:
            lo = j + 1
        else:
            hi = j - 1
    return a[k]


@nb.njit(**_OPTS)
def _select_lomuto(a, n, k):
    """:func:`_select`'s answer (and partial order), faster on distinct values: branch-free
    Lomuto rounds (the comparison feeds an index, not a branch the data would mispredict),
    finished by :func:`_select` on the last few values or after a poor split (ties)."""
    lo, hi = 0, n - 1
    while hi - lo > 16:
        mid = (lo + hi) >> 1
        x, y, z = a[lo], a[mid], a[hi]  # the median of three to a[hi]
        if (x <= y) == (y <= z):
            a[mid], a[hi] = z, y
        elif (y <= x) == (x <= z):
            a[lo], a[hi] = z, x
        piv = a[hi]
        j = lo
        for i in range(lo, hi):  # a[lo:j] < piv <= a[j:i]
            v = a[i]
            a[i] = a[j]
            a[j] = v
            j += v < piv
        a[hi] = a[j]
        a[j] = piv
        if j == k:
            return piv
        size = hi - lo
        if k < j:
            hi = j - 1
        else:
            lo = j + 1
        if 8 * (hi - lo) > 7 * size:
            break
    return _select_range(a, lo, hi, k)


@nb.njit(**_OPTS)
def _select_range(a, lo, hi, k):
    """_select on a[lo:hi + 1] for the overall rank k (lo <= k <= hi)."""
    return _select(a[lo:hi + 1], hi - lo + 1, k - lo)


@nb.njit(**_OPTS)
def _min_from(a, start, n):
    v = a[start]
    for i in range(start + 1, n):
        if a[i] < v:
            v = a[i]
    return v


@nb.njit(**_OPTS)
def _rank(cand, ncand, offset, rank, want_next, values, ok, scratch):
    """The rank-th (and, if ``want_next``, the next) smallest of the ok entries of ``values``.

    ``cand[:ncand]`` holds candidates: the ncand smallest of them (offset 0) or the ncand
    largest (offset = their count - ncand). If they do not contain the ranks, the ok values
    are gathered into ``scratch`` and the rank is selected among all of them.
    """
    r = rank - offset
    last = r + 1 if want_next else r
    if r >= 0 and last < ncand:
        a = _select_lomuto(cand, ncand, r)
        return a, (_min_from(cand, r + 1, ncand) if want_next else a)
    n = 0
    for t in range(values.shape[0]):
        if ok[t]:
            scratch[n] = values[t]
            n += 1
    a = _select_lomuto(scratch, n, rank)
    return a, (_min_from(scratch, rank + 1, n) if want_next else a)


@nb.njit(**_OPTS)
def _linear_quantile(cand, ncand, offset, values, ok, n, q, scratch):
    """numpy.quantile(values[ok], q) (method "linear") of the n ok values; NaN when n == 0."""
    if n == 0:
        return np.nan
    v = (n - 1) * q
    if v >= n - 1:  # numpy: both neighbours are the last value, gamma = v + 1
        a, b = _rank(cand, ncand, offset, n - 1, False, values, ok, scratch)
        t = v + 1.0
    else:
        prev = int(math.floor(v))
        a, b = _rank(cand, ncand, offset, prev, True, values, ok, scratch)
        t = v - prev
    d = b - a
    if t >= 0.5:
        return b - d * (1.0 - t)
    return a + d * t


@nb.njit(**_OPTS)
def _inverted_cdf_quantile(cand, ncand, offset, values, ok, n, q, scratch):
    """numpy.quantile(values[ok], q, method="inverted_cdf") of the n ok values; NaN if n == 0."""
    if n == 0:
        return np.nan
    v = n * q - 1.0
    prev = math.floor(v)
    idx = int(prev) if v - prev == 0.0 else int(prev) + 1
    if idx < 0:
        idx = 0
    a, _ = _rank(cand, ncand, offset, idx, False, values, ok, scratch)
    return a


# ---- per-point statistics -------------------------------------------------------------------
@nb.njit(**_OPTS)
def _split(both, n, lo, hi, low):
    """The values of both[:n] at most lo to low, those at least hi to the front of both (in
    place: each written behind the reads); returns their counts."""
    nl = nh = 0
    for i in range(n):
        v = both[i]
        low[nl] = v
        nl += v <= lo
        both[nh] = v
        nh += v >= hi
    return nl, nh


@nb.njit(**_OPTS)
def _inv3(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """kinematics.linalg.inv3 of one matrix (same operations), entries row-major."""
    a00 = m11 * m22 - m12 * m21
    a01 = m02 * m21 - m01 * m22
    a02 = m01 * m12 - m02 * m11
    a10 = m12 * m20 - m10 * m22
    a11 = m00 * m22 - m02 * m20
    a12 = m02 * m10 - m00 * m12
    a20 = m10 * m21 - m11 * m20
    a21 = m01 * m20 - m00 * m21
    a22 = m00 * m11 - m01 * m10
    det = m00 * a00 + m01 * a10 + m02 * a20
    return (a00 / det, a01 / det, a02 / det, a10 / det, a11 / det, a12 / det,
            a20 / det, a21 / det, a22 / det)


@nb.njit(inline="always", **_OPTS)
def _maha(ci, x, y, z):
    """errors.analytic.mahalanobis2 for one deviation (same operations)."""
    return (ci[0] * x * x + ci[4] * y * y + ci[8] * z * z
            + 2.0 * (ci[1] * x * y + ci[2] * x * z + ci[5] * y * z))


@nb.njit(inline="always", **_OPTS)
def _tail_flags(x, y, z, d2, lo0, lo1, lo2, hi0, hi1, hi2, t_d2):
    """Bits 0-2: the coordinate is in one of its tails; bit 3: d2 in its upper tail."""
    return (np.uint8((x <= lo0) | (x >= hi0)) | (np.uint8((y <= lo1) | (y >= hi1)) << np.uint8(1))
            | (np.uint8((z <= lo2) | (z >= hi2)) << np.uint8(2)) | (np.uint8(d2 >= t_d2) << np.uint8(3)))


@nb.njit(**_OPTS)
def _point_stats(dev, ok, k, par, am, has_am, work, n_ok_out, mean, cov, m4, low, high, kq, inside):
    """Statistics of one point's deviations dev (3, M) with ok (M,), written at index k.

    par: (q_low, q_high, z_tail_low, z_tail_high, d2_tail, p, k2_am); am: the point's AM
    covariance (3, 3) (inverted here as :func:`errors.analytic.mahalanobis2` does); work:
    scratch of at least :func:`work_size` (M) floats.
    """
    m = dev.shape[1]
    x0, x1, x2 = dev[0], dev[1], dev[2]
    n = 0
    s0 = s1 = s2 = 0.0
    for t in range(m):  # in trial order, as numpy's sum over axis 0
        if ok[t]:
            n += 1
            s0 += x0[t]
            s1 += x1[t]
            s2 += x2[t]
    mu0, mu1, mu2 = s0 / n, s1 / n, s2 / n
    c00 = c01 = c02 = c11 = c12 = c22 = 0.0
    q0 = q1 = q2 = 0.0
    for t in range(m):
        if ok[t]:
            x = x0[t] - mu0
            y = x1[t] - mu1
            z = x2[t] - mu2
            c00 += x * x
            c01 += x * y
            c02 += x * z
            c11 += y * y
            c12 += y * z
            c22 += z * z
            xx, yy, zz = x * x, y * y, z * z
            q0 += xx * xx
            q1 += yy * yy
            q2 += zz * zz
    dn = float(max(n - 1, 1))
    c00, c01, c02, c11, c12, c22 = c00 / dn, c01 / dn, c02 / dn, c11 / dn, c12 / dn, c22 / dn
    dm = float(max(n, 1))
    ci = _inv3(c00, c01, c02, c01, c11, c12, c02, c12, c22)
    # d2 of every trial with a flag per trial of the tails it belongs to (one straight-line
    # loop: vectorised), and the AM ellipsoid's count. NaN thresholds flag none (fallback).
    zl, zh, t_d2, k2 = par[2], par[3], par[4], par[6]
    lo0, lo1, lo2 = mu0 - zl * math.sqrt(c00), mu1 - zl * math.sqrt(c11), mu2 - zl * math.sqrt(c22)
    hi0, hi1, hi2 = mu0 + zh * math.sqrt(c00), mu1 + zh * math.sqrt(c11), mu2 + zh * math.sqrt(c22)
    cand = work[:7 * (m + 1)].reshape((7, m + 1))
    d2v = work[7 * (m + 1):7 * (m + 1) + m]
    scratch = work[7 * (m + 1) + m:7 * (m + 1) + 2 * m]
    # the flags and the flagged trials' indices borrow the fallback's scratch (used after them)
    flagged = scratch.view(np.int32)[:m]
    flags = scratch.view(np.uint8)[4 * m:5 * m]
    # with the AM ellipsoid's count in the same loop when there is one
    ci_am = _inv3(am[0, 0], am[0, 1], am[0, 2], am[1, 0], am[1, 1], am[1, 2], am[2, 0], am[2, 1], am[2, 2])
    cnt = 0
    if has_am:
        for t in range(m):
            x, y, z = x0[t], x1[t], x2[t]
            d2 = _maha(ci, x - mu0, y - mu1, z - mu2)
            d2v[t] = d2
            o = ok[t]
            flags[t] = _tail_flags(x, y, z, d2, lo0, lo1, lo2, hi0, hi1, hi2, t_d2) * np.uint8(o)
            cnt += (_maha(ci_am, x, y, z) <= k2) & o
    else:
        for t in range(m):
            x, y, z = x0[t], x1[t], x2[t]
            d2 = _maha(ci, x - mu0, y - mu1, z - mu2)
            d2v[t] = d2
            flags[t] = _tail_flags(x, y, z, d2, lo0, lo1, lo2, hi0, hi1, hi2, t_d2) * np.uint8(ok[t])
    # the flagged trials (about a quarter), then their values gathered into the candidate rows:
    # a coordinate's two tails in one row (rows 3-5), d2's upper tail in row 6, each
    # coordinate's row split after into its low tail (rows 0-2) and, in place, its high tail
    # (a value in both, thresholds crossed, goes to both). Branch-free: every value stored,
    # the count advanced where it belongs.
    nf = 0
    for t in range(m):
        flagged[nf] = t
        nf += flags[t] != 0
    ca, cb, cc, cd = cand[3], cand[4], cand[5], cand[6]
    na = nb_ = nc = nd = 0
    for i in range(nf):
        t = flagged[i]
        f = flags[t]
        ca[na] = x0[t]
        na += f & 1
        cb[nb_] = x1[t]
        nb_ += (f >> 1) & 1
        cc[nc] = x2[t]
        nc += (f >> 2) & 1
        cd[nd] = d2v[t]
        nd += (f >> 3) & 1
    nl0, nh0 = _split(ca, na, lo0, hi0, cand[0])
    nl1, nh1 = _split(cb, nb_, lo1, hi1, cand[1])
    nl2, nh2 = _split(cc, nc, lo2, hi2, cand[2])
    n_ok_out[k] = n
    mean[k, 0], mean[k, 1], mean[k, 2] = mu0, mu1, mu2
    cov[k, 0, 0], cov[k, 0, 1], cov[k, 0, 2] = c00, c01, c02
    cov[k, 1, 0], cov[k, 1, 1], cov[k, 1, 2] = c01, c11, c12
    cov[k, 2, 0], cov[k, 2, 1], cov[k, 2, 2] = c02, c12, c22
    m4[k, 0], m4[k, 1], m4[k, 2] = q0 / dm, q1 / dm, q2 / dm
    low[k, 0] = _linear_quantile(cand[0], nl0, 0, x0, ok, n, par[0], scratch)
    low[k, 1] = _linear_quantile(cand[1], nl1, 0, x1, ok, n, par[0], scratch)
    low[k, 2] = _linear_quantile(cand[2], nl2, 0, x2, ok, n, par[0], scratch)
    high[k, 0] = _linear_quantile(cand[3], nh0, n - nh0, x0, ok, n, par[1], scratch)
    high[k, 1] = _linear_quantile(cand[4], nh1, n - nh1, x1, ok, n, par[1], scratch)
    high[k, 2] = _linear_quantile(cand[5], nh2, n - nh2, x2, ok, n, par[1], scratch)
    kq[k] = _inverted_cdf_quantile(cand[6], nd, n - nd, d2v, ok, n, par[5], scratch)
    inside[k] = cnt / dm if has_am else np.nan


def work_size(m: int) -> int:
    """Scratch floats per thread for blocks of m trials: 7 candidate rows, d2, a gather, and
    (encoder blocks) the deviations."""
    return 7 * (m + 1) + 2 * m + 3 * m


def threads() -> int:
    """The size of numba's thread pool: numba.get_thread_id() is below it."""
    return nb.config.NUMBA_NUM_THREADS


def one_point_chunks():
    """Context: prange hands the points out one at a time (a busy core then takes fewer)."""
    return nb.parallel_chunksize(1)


@contextlib.contextmanager
def thread_count(n: int):
    """Context: this thread's parallel kernels run on n threads (numba's count is per thread)."""
    old, n = nb.get_num_threads(), max(1, min(int(n), threads()))
    if n == old:
        yield
        return
    nb.set_num_threads(n)
    try:
        yield
    finally:
        nb.set_num_threads(old)


@nb.njit(parallel=True, **_OPTS)
def block_stats(dev, ok, par, am, has_am, work, n_ok, mean, cov, m4, low, high, kq, inside):
    """Statistics of dev (n, 3, M), ok (n, M) per point (see :func:`_point_stats`).

    work: (threads, work_size(M)) scratch, reused across calls (fresh pages would cost
    more than the statistics), row ``numba.get_thread_id()`` for the thread at work.
    """
    for k in nb.prange(dev.shape[0]):
        _point_stats(dev[k], ok[k], k, par, am[k], has_am, work[nb.get_thread_id()], n_ok, mean,
                     cov, m4, low, high, kq, inside)


@nb.njit(inline="always", **_OPTS)
def _line_length(axial, o1, o2):
    """:func:`errors.model.line_geometry`'s L = sqrt(l^2 + |o|^2), as it computes it."""
    s2 = o1 * o1 + o2 * o2
    return axial + s2 / (axial + math.sqrt(axial * axial + s2))


@nb.njit(**_OPTS)
def _encoder_deviations(k, dxt, piv, ln, cl, bore, p0, l0, tip0, probe, has_probe, dev, ok):
    """dev (3, M) and ok (M,) of point k: see :func:`mc_encoder_block`."""
    m = dxt.shape[1]
    pa0, pa1, pa2 = p0[k, 0], p0[k, 1], p0[k, 2]
    pb0, pb1, pb2 = p0[k, 3], p0[k, 4], p0[k, 5]
    pc0, pc1, pc2 = p0[k, 6], p0[k, 7], p0[k, 8]
    la, lb, lc = l0[k, 0], l0[k, 1], l0[k, 2]
    t0, t1, t2 = tip0[k, 0], tip0[k, 1], tip0[k, 2]
    xa, ya, za = dxt[piv[0, 0]], dxt[piv[0, 1]], dxt[piv[0, 2]]
    xb, yb, zb = dxt[piv[1, 0]], dxt[piv[1, 1]], dxt[piv[1, 2]]
    xc, yc, zc = dxt[piv[2, 0]], dxt[piv[2, 1]], dxt[piv[2, 2]]
    da, db, dc, e1, e2 = dxt[ln[0]], dxt[ln[1]], dxt[ln[2]], dxt[cl[0]], dxt[cl[1]]
    oa1, oa2, ob1, ob2 = dxt[bore[0, 0]], dxt[bore[0, 1]], dxt[bore[1, 0]], dxt[bore[1, 1]]
    oc1, oc2 = dxt[bore[2, 0]], dxt[bore[2, 1]]
    for t in range(m):  # straight-line code (tip_from_pivots inlined): vectorised over trials
        e = e1[t] + e2[t]
        x, y, z, good = tip_from_pivots(
            pa0 + xa[t], pa1 + ya[t], pa2 + za[t],
            pb0 + xb[t], pb1 + yb[t], pb2 + zb[t],
            pc0 + xc[t], pc1 + yc[t], pc2 + zc[t],
            _line_length(la + (da[t] + e), oa1[t], oa2[t]),
            _line_length(lb + (db[t] + e), ob1[t], ob2[t]),
            _line_length(lc + (dc[t] + e), oc1[t], oc2[t]))
        dev[0, t] = x - t0
        dev[1, t] = y - t1
        dev[2, t] = z - t2
        ok[t] = good
    if has_probe:
        for t in range(m):
            dev[0, t] = dev[0, t] + probe[0, t]
            dev[1, t] = dev[1, t] + probe[1, t]
            dev[2, t] = dev[2, t] + probe[2, t]


@nb.njit(parallel=True, **_OPTS)
def mc_encoder_block(dxt, piv, ln, cl, bore, p0, l0, tip0, probe, has_probe, par, am, has_am, work,
                     okw, n_ok, mean, cov, m4, low, high, kq, inside):
    """One encoder-mode block: the trials dxt (N, M) (parameters first) at the n points
    p0 (n, 9), l0 (n, 3), tip0 (n, 3); piv (3, 3), ln (3,), cl (2,), bore (3, 2): the
    parameters' rows (:data:`errors.parameters.INDEX`).

    The tip of trial t at point k is the trilateration of pivots p0[k] + (x_i, y_i, z_i) with
    radii L_i = |(l0[k] + l_i + (ecos + eab)) v_i + o_i| (o_i the bore offsets), as
    :func:`errors.model.measured_tip`; its deviation from tip0[k], plus ``probe[:, t]`` (3, M)
    when ``has_probe``, feeds :func:`_point_stats`. work (threads, work_size(M)) and
    okw (threads, M): scratch as in :func:`block_stats`.
    """
    m = dxt.shape[1]
    for k in nb.prange(p0.shape[0]):
        c = nb.get_thread_id()
        w = work[c]
        dev = w[w.shape[0] - 3 * m:].reshape((3, m))
        _encoder_deviations(k, dxt, piv, ln, cl, bore, p0, l0, tip0, probe, has_probe, dev, okw[c])
        _point_stats(dev, okw[c], k, par, am[k], has_am, w, n_ok, mean, cov, m4, low, high,
                     kq, inside)


# ---- the normal draws (errors._normal) ------------------------------------------------------
_G = np.uint64(GAMMA)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S8, _S9, _S11, _S27, _S30, _S31 = (np.uint64(v) for v in (8, 9, 11, 27, 30, 31))
_ONE, _BYTE, _MASK52 = np.uint64(1), np.uint64(0xFF), np.uint64(0x000FFFFFFFFFFFFF)
_SLOW = np.uint64(SLOW_WORDS)
_TWO53 = 1.0 / 9007199254740992.0
#: trials per parallel chunk of a row (any fixed value gives the same numbers: counter-based)
NORMAL_CHUNK = 2048


@nb.njit(inline="always", **_OPTS)
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(**_OPTS)
def _slow_normal(w, j, k2, ki, wi, fi):
    """errors._normal.one_normal of a rejected word w of element j (its further words from k2)."""
    a = np.uint64(0)
    base = j * _SLOW
    while True:
        idx = np.intp(w & _BYTE)
        rabs = (w >> _S9) & _MASK52
        x = np.float64(rabs) * wi[idx]
        if (w >> _S8) & _ONE:
            x = -x
        if rabs < ki[idx]:
            return x
        if idx == 0:
            while True:
                u1 = np.float64(_mix(k2 + (base + a) * _G) >> _S11) * _TWO53
                a += _ONE
                u2 = np.float64(_mix(k2 + (base + a) * _G) >> _S11) * _TWO53
                a += _ONE
                xx = -math.log1p(-u1) / ZIGGURAT_R
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    return -(ZIGGURAT_R + xx) if (rabs >> _S8) & _ONE else ZIGGURAT_R + xx
        u = np.float64(_mix(k2 + (base + a) * _G) >> _S11) * _TWO53
        a += _ONE
        if (fi[idx - 1] - fi[idx]) * u + fi[idx] < math.exp(-0.5 * x * x):
            return x
        w = _mix(k2 + (base + a) * _G)
        a += _ONE


@nb.njit(**_OPTS)
def _words(k1, j0, n, w):
    """w[i] the first word of element j0 + i: straight-line integer code (vectorised)."""
    for i in range(n):
        w[i] = _mix(k1 + (j0 + np.uint64(i)) * _G)


@nb.njit(parallel=True, **_OPTS)
def normal_rows(k1, k2, rows, sigma, out, ki, wi, fi):
    """out[rows[r], t] = sigma[r] * z_j, z_j the N(0, 1) draw of element j = r m + t of the block
    with keys k1, k2 (uint64), m = out.shape[1]; the ziggurat tables ki, wi, fi
    (:func:`errors._normal.tables`). Parallel over fixed chunks of NORMAL_CHUNK trials; a
    chunk's first words are hashed in one vectorised loop, then the table steps follow."""
    m = out.shape[1]
    nch = (m + NORMAL_CHUNK - 1) // NORMAL_CHUNK
    for c in nb.prange(rows.shape[0] * nch):
        r = c // nch
        t0 = (c - r * nch) * NORMAL_CHUNK
        t1 = min(t0 + NORMAL_CHUNK, m)
        o = out[rows[r]]
        s = sigma[r]
        base = np.uint64(r) * np.uint64(m)
        words = np.empty(t1 - t0, np.uint64)
        _words(k1, base + np.uint64(t0), t1 - t0, words)
        for t in range(t0, t1):
            w = words[t - t0]
            idx = np.intp(w & _BYTE)
            rabs = (w >> _S9) & _MASK52
            x = np.float64(rabs) * wi[idx]
            if (w >> _S8) & _ONE:
                x = -x
            if rabs >= ki[idx]:
                x = _slow_normal(w, base + np.uint64(t), k2, ki, wi, fi)
            o[t] = x * s


# every cached function here: a helper's cache holds the machine code it inlined too (and the
# constants frozen from errors/_normal.py)
jit.refresh_stale_cache(__name__, [f for f in list(globals().values())
                                   if hasattr(f, "_cache") and getattr(f, "__module__", None) == __name__],
                        sources=(*jit.KERNEL_SOURCES, "errors/_normal.py"))
