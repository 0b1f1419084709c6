"""Batched closed-form 3x3 linear algebra (faster than ``numpy.linalg`` on many small matrices)."""

from __future__ import annotations

import math

import numpy as np

from . import jit
from .exceptions import InputError

__all__ = ["det3", "inv3", "solve3", "eigvalsh3", "DEGENERATE"]

#: 1 - |r| (module docstring of :func:`eigvalsh3`) below which LAPACK takes over
DEGENERATE = 1e-5
_BREAK_EVEN_EIG = 10_000_000  # matrices on which numpy costs what loading numba does


def _cof(m):
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # adjugate (transpose of the cofactor matrix), row-major
    adj = np.stack([
        e * i - f * h, c * h - b * i, b * f - c * e,
        f * g - d * i, a * i - c * g, c * d - a * f,
        d * h - e * g, b * g - a * h, a * e - b * d,
    ], axis=-1).reshape(m.shape)
    det = a * adj[..., 0, 0] + b * adj[..., 1, 0] + c * adj[..., 2, 0]
    return adj, det


def _numeric(a) -> np.ndarray:
    """``a`` as float, or as complex if it is complex (complex-step derivatives pass through)."""
    a = np.asarray(a)
    return a if np.iscomplexobj(a) else a.astype(float, copy=False)


def det3(m) -> np.ndarray:
    """Determinant of (..., 3, 3) matrices (float, or complex for complex input)."""
    return _cof(_numeric(m))[1]


def inv3(m) -> np.ndarray:
    """Inverse of (..., 3, 3) matrices by the adjugate (singular: inf/NaN entries).

    Float, or complex for complex input (the adjugate is analytic: complex-step safe). A few
    real matrices (the single points of a probing run): the same operations on Python floats
    (IEEE double, each rounded as numpy rounds it: the same bits, tested), without numpy's
    per-call cost."""
    a = _numeric(m)
    if a.dtype == np.float64 and a.ndim >= 2 and a.size <= 9 * _SCALAR_INV and a.shape[-2:] == (3, 3):
        out = _inv3_scalar(a)
        if out is not None:
            return out
    adj, det = _cof(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        return adj / det[..., None, None]


#: matrices up to which :func:`inv3` runs on Python floats
_SCALAR_INV = 8


def _inv3_scalar(m):
    """:func:`_cof` and the division of :func:`inv3` on Python floats, the same operations in the
    same order; None where a determinant is 0 or not finite (numpy's inf/NaN there)."""
    rows = m.reshape(-1, 9).tolist()
    out = []
    for a, b, c, d, e, f, g, h, i in rows:
        adj = (e * i - f * h, c * h - b * i, b * f - c * e,
               f * g - d * i, a * i - c * g, c * d - a * f,
               d * h - e * g, b * g - a * h, a * e - b * d)
        det = a * adj[0] + b * adj[3] + c * adj[6]
        if not (det != 0.0 and math.isfinite(det)):
            return None
        out.append([v / det for v in adj])
    return np.array(out).reshape(m.shape)


def solve3(m, b) -> np.ndarray:
    """Solve m x = b for (..., 3, 3) m and (..., 3) b (complex input stays complex)."""
    return np.einsum("...ij,...j->...i", inv3(m), _numeric(b))


def eigvalsh3(m) -> np.ndarray:
    """Eigenvalues, ascending, of symmetric (..., 3, 3) matrices (their lower triangle is read,
    as by ``numpy.linalg.eigvalsh``).

    The trigonometric method (O. K. Smith, Comm. ACM 4 (1961) 168): with q = tr(A) / 3,
    B = A - q I, p^2 = tr(B^2) / 6 and r = det(B) / (2 p^3), the eigenvalues are
    ``q + 2 p cos(acos(r) / 3 + 2 pi j / 3)``. Its error is about eps |A| / sqrt(1 - |r|), so
    where two eigenvalues nearly coincide (``1 - |r| < DEGENERATE``; an AM covariance with
    sigma_x ~ sigma_y is such a matrix) the pair comes from deflation: the third eigenvalue
    (well determined) gives its eigenvector v (the largest cross product of two rows of
    A - lambda I), and the pair are the eigenvalues of A on v's orthogonal complement (a
    2 x 2, by the cancellation-free formula), to eps |A|. Matrices without a well-determined
    third eigenvalue go to LAPACK. Non-finite matrices give NaN.
    """
    a = np.asarray(m, dtype=float)
    if a.shape[-2:] != (3, 3):
        raise InputError(f"matrices must have shape (..., 3, 3), got {a.shape}")
    batch = a.shape[:-2]
    flat = np.ascontiguousarray(a.reshape(-1, 3, 3))
    n = flat.shape[0]
    if jit.use(n, _BREAK_EVEN_EIG):
        w, close = np.empty((n, 3)), np.empty(n, dtype=bool)
        jit.kernels().eigvalsh3_rows(flat, w, close)
    else:
        w, close = _eigvalsh3_numpy(flat)
    finite = np.all(np.isfinite(flat), axis=(-2, -1))
    w[~finite] = np.nan
    redo = close & finite
    if np.any(redo):
        w[redo] = np.linalg.eigvalsh(flat[redo])
    return w.reshape(batch + (3,))


def _eigvalsh3_numpy(a):
    """The trigonometric eigenvalues of a (n, 3, 3) and the too-close flags (n,)."""
    a00, a11, a22 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    a01, a02, a12 = a[:, 1, 0], a[:, 2, 0], a[:, 2, 1]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.sqrt(p2)
        det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
               + a02 * (a01 * a12 - b11 * a02))
        r = det / (2.0 * p2 * p)
        close = ~(1.0 - np.abs(r) >= DEGENERATE) & (p2 != 0.0)
        phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
        hi = q + 2.0 * p * np.cos(phi)
        lo = q + 2.0 * p * np.cos(phi + 2.0 * math.pi / 3.0)
    iso = p2 == 0.0
    hi[iso] = lo[iso] = q[iso]
    mid = 3.0 * q - hi - lo
    w = np.stack([lo, mid, hi], axis=-1)
    if np.any(close):
        k = np.flatnonzero(close)
        w[k], close[k] = _deflated(a[k], np.clip(r[k], -1.0, 1.0), lo[k], hi[k], p2[k])
    return w, close


def _deflated(a, r, lo, hi, p2):
    """The close pair of (n, 3, 3) matrices by deflation (see :func:`eigvalsh3`): eigenvalues
    (n, 3) and the flags (n,) of matrices without a well-determined third eigenvalue."""
    a00, a11, a22 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    a01, a02, a12 = a[:, 1, 0], a[:, 2, 0], a[:, 2, 1]
    lam = np.where(r > 0.0, hi, lo)
    c00, c11, c22 = a00 - lam, a11 - lam, a22 - lam
    rows = np.stack([np.stack([c00, a01, a02], -1), np.stack([a01, c11, a12], -1),
                     np.stack([a02, a12, c22], -1)], -2)
    cand = np.stack([np.cross(rows[:, 0], rows[:, 1]), np.cross(rows[:, 0], rows[:, 2]),
                     np.cross(rows[:, 1], rows[:, 2])], 1)  # (n, 3 candidates, 3)
    norms = np.sum(cand * cand, axis=-1)
    best = np.argmax(norms, axis=1)  # the first of equal norms, as the kernel
    idx = np.arange(len(a))
    v, nv = cand[idx, best], norms[idx, best]
    bad = ~(nv > 1e-20 * (p2 * p2))
    with np.errstate(invalid="ignore", divide="ignore"):
        v = v / np.sqrt(nv)[:, None]
        least = np.argmin(np.abs(v), axis=1)  # the first of equal magnitudes, as the kernel
        e = np.eye(3)[least]
        u = np.cross(v, e)  # v x e_k: (0, v2, -v1), (-v2, 0, v0), (v1, -v0, 0)
        u = u / np.sqrt(np.sum(u * u, axis=-1))[:, None]
        w = np.cross(v, u)
        m00 = np.einsum("ni,nij,nj->n", u, a, u)
        m11 = np.einsum("ni,nij,nj->n", w, a, w)
        m01 = np.einsum("ni,nij,nj->n", u, a, w)
        c, h = 0.5 * (m00 + m11), 0.5 * (m00 - m11)
        d = np.sqrt(h * h + m01 * m01)
    out = np.where((r > 0.0)[:, None], np.stack([c - d, c + d, hi], -1), np.stack([lo, c - d, c + d], -1))
    return out, bad
