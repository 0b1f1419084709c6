"""The compiled kernels of kinematics against their numpy references (kinematics.jit)."""

import numpy as np
import pytest

from kinematics import NoIntersection, SingularConfiguration, jit, trilaterate, trilateration_jacobians
from kinematics.linalg import DEGENERATE, eigvalsh3
from conftest import numpy_and_kernel

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


def _configurations(geometry, rng, n):
    """Random pivots and lengths with every kind of bad point mixed in."""
    pivots = geometry.pivots(rng.uniform(*geometry.motor_stroke, size=(n, 3)))
    tips = np.array([0.0, 0.0, -0.33]) + rng.normal(0.0, 0.04, size=(n, 3))
    lengths = np.linalg.norm(pivots - tips[:, None, :], axis=-1)
    k = rng.permutation(n)[:60].reshape(6, 10)
    lengths[k[0], 1] = np.nan  # NaN input
    pivots[k[1], 2, 0] = np.nan
    lengths[k[2]] = 0.05  # spheres that do not meet
    lengths[k[3], 0] = -lengths[k[3], 0]  # a negative length
    pivots[k[4]] = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])  # collinear
    pivots[k[5]] = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.1]])  # vertical plane
    return pivots, lengths, k


def test_trilaterate_kernel_equals_numpy_with_bad_points(geometry, rng):
    pivots, lengths, bad = _configurations(geometry, rng, 4000)
    (tip0, ok0), (tip1, ok1) = numpy_and_kernel(trilaterate, pivots, lengths, strict=False)
    assert np.array_equal(ok0, ok1)
    assert not ok1[bad.ravel()].any() and ok1.sum() == 4000 - bad.size
    assert np.all(np.isnan(tip1[~ok1]))
    scale = np.max(np.abs(tip0[ok0]))
    assert np.max(np.abs(tip1[ok1] - tip0[ok0])) <= 1e-12 * scale


def test_trilaterate_kernel_raises_as_numpy(geometry, rng):
    pivots, lengths, bad = _configurations(geometry, rng, 500)
    for rows, exc in ((bad[2], NoIntersection), (bad[4], SingularConfiguration), (bad[5], SingularConfiguration)):
        first = int(rows.min())
        good = np.setdiff1d(np.arange(500), bad.ravel())
        sel = np.concatenate([good[good < first], [first], good[good > first]])
        messages = []
        for policy in ("0", "1"):
            with jit.policy(policy), pytest.raises(exc) as info:
                trilaterate(pivots[sel], lengths[sel])
            messages.append(str(info.value))
        assert messages[0] == messages[1] and "at index" in messages[1]


def test_trilaterate_kernel_shapes_and_strict_results(geometry, rng):
    pivots, lengths, bad = _configurations(geometry, rng, 240)
    keep = np.setdiff1d(np.arange(240), bad.ravel())[:120]
    p, l = pivots[keep].reshape(2, 3, 20, 3, 3), lengths[keep].reshape(2, 3, 20, 3)
    ref, fast = numpy_and_kernel(trilaterate, p, l)
    assert fast.shape == (2, 3, 20, 3)
    assert np.max(np.abs(fast - ref)) <= 1e-12 * np.max(np.abs(ref))
    ref, fast = numpy_and_kernel(trilaterate, p[0, 0, 0], l[0, 0, 0])  # a single point
    assert fast.shape == (3,) and np.max(np.abs(fast - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_trilateration_jacobians_kernel_equals_numpy(geometry, rng):
    pivots, lengths, bad = _configurations(geometry, rng, 3000)
    tip, ok = trilaterate(pivots, lengths, strict=False)
    (dl0, dp0), (dl1, dp1) = numpy_and_kernel(trilateration_jacobians, tip[ok], pivots[ok], lengths[ok])
    assert dl1.shape == dl0.shape and dp1.shape == dp0.shape
    for a, b in ((dl0, dl1), (dp0, dp1)):
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))
    # broadcasting of a single tip against many pivots
    (dl0, dp0), (dl1, dp1) = numpy_and_kernel(trilateration_jacobians, tip[0], pivots[:50], lengths[:50])
    assert dp1.shape == (50, 3, 3, 3) and np.allclose(dp1, dp0, rtol=0, atol=1e-12 * np.abs(dp0).max())


def _rotations(rng, n):
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[:, None, :]


def _symmetric(rng, eigenvalues):
    q = _rotations(rng, len(eigenvalues))
    a = q @ (eigenvalues[:, :, None] * np.swapaxes(q, -1, -2))
    return 0.5 * (a + np.swapaxes(a, -1, -2))


@pytest.mark.parametrize("kind", ["spd", "ill-conditioned", "nearly-double", "nearly-isotropic", "exact"])
def test_eigvalsh3_equals_lapack(rng, kind):
    n = 4000
    if kind == "spd":
        w = rng.uniform(0.0, 1.0, (n, 3))
    elif kind == "ill-conditioned":
        w = np.exp(rng.uniform(-30.0, 0.0, (n, 3)))
    elif kind == "nearly-double":
        w = np.stack([np.ones(n), 1.0 + 10.0 ** rng.uniform(-16, -1, n), rng.uniform(0, 2, n)], -1)
    elif kind == "nearly-isotropic":
        w = 1.0 + 10.0 ** rng.uniform(-16, -4, (n, 3)) * rng.normal(size=(n, 3))
    else:
        w = np.repeat(rng.uniform(0.5, 2.0, (n, 1)), 3, axis=1)
        w[: n // 2, 0] *= 2.0  # half with an exact double eigenvalue, half isotropic
    a = _symmetric(rng, w)
    if kind == "exact":
        a[n // 2:] = w[n // 2:, :, None] * np.eye(3)  # exactly q I
    ref = np.linalg.eigvalsh(a)
    scale = np.abs(ref).max(axis=-1, keepdims=True)
    for policy in ("0", "1"):
        with jit.policy(policy):
            got = eigvalsh3(a)
        assert got.shape == (n, 3)
        assert np.max(np.abs(got - ref) / scale) <= 1e-12, policy


def test_eigvalsh3_deflates_close_pairs_without_lapack_and_handles_nan(rng):
    from kinematics.linalg import _eigvalsh3_numpy

    for upper in (False, True):  # the close pair below or above the third eigenvalue
        gap = 10.0 ** rng.uniform(-15, -1, 300)
        w = np.stack([np.ones(300), 1 + gap, np.full(300, 3.0 if not upper else -1.0)], -1)
        a = _symmetric(rng, w)
        ref = np.linalg.eigvalsh(a)
        raw, close = _eigvalsh3_numpy(a)  # trigonometric + deflation, no LAPACK
        assert not close.any()
        assert np.max(np.abs(raw - ref) / np.abs(ref).max(-1, keepdims=True)) <= 1e-13
    assert 0 < DEGENERATE < 1e-3
    a[3, 1, 1] = np.nan
    for policy in ("0", "1"):
        with jit.policy(policy):
            got = eigvalsh3(a[:10])
        assert np.all(np.isnan(got[3])) and np.all(np.isfinite(np.delete(got, 3, axis=0)))
    with pytest.raises(ValueError):
        eigvalsh3(np.zeros((4, 3, 2)))


def test_policy_rules(monkeypatch):
    with jit.policy("0"):
        assert not jit.use(10**9, 1.0)
    with jit.policy("1"):
        assert jit.use(1, 1e12)
    with jit.policy("auto"):
        monkeypatch.setattr(jit, "loaded", lambda: False)
        assert not jit.use(jit.WARM_MIN - 1, 1.0)  # too small to count
        assert not jit.use(400, 1000.0) and jit.use(600, 1000.0)  # the credit adds up to one
    with jit.policy("auto"):
        monkeypatch.setattr(jit, "loaded", lambda: True)
        assert jit.use(jit.WARM_MIN, 1e12)  # numba loaded: every call of WARM_MIN items or more
    with pytest.raises(ValueError):
        with jit.policy("sometimes"):
            pass


def test_without_numba_the_numpy_path_runs(geometry, rng, monkeypatch):
    monkeypatch.setattr(jit, "_available", False)
    with jit.policy("1"):
        assert not jit.use(10**9, 1.0)
        pivots, lengths, bad = _configurations(geometry, rng, 100)
        tip, ok = trilaterate(pivots, lengths, strict=False)
    assert ok.sum() == 100 - np.unique(bad).size


def test_a_broken_numba_falls_back_to_numpy_with_a_warning(geometry, rng, monkeypatch):
    import importlib
    import sys

    real = importlib.import_module

    def broken(name, *a, **kw):
        if name == "kinematics._kernels":
            raise ImportError("simulated")
        return real(name, *a, **kw)

    monkeypatch.delitem(sys.modules, "kinematics._kernels", raising=False)
    monkeypatch.setattr(importlib, "import_module", broken)
    monkeypatch.setattr(jit, "_available", True)
    with jit.policy("1"), pytest.warns(RuntimeWarning, match="numba could not be loaded"):
        tip = trilaterate(geometry.pivots(np.zeros(3)), np.full(3, 0.425))
    assert not jit.available()
    assert np.allclose(tip, [0.0, 0.0, -0.32452613242053826], atol=1e-15)


def test_the_kernel_cache_is_flushed_when_a_source_it_inlines_changes(tmp_path):
    class _Cache:
        cache_path = str(tmp_path / "cache")
        flushes = 0

        def flush(self):
            _Cache.flushes += 1

    class _Dispatcher:
        _cache = _Cache()

    src = tmp_path / "dep.py"
    src.write_text("X = 1\n")
    jit.refresh_stale_cache("mod", [_Dispatcher(), _Dispatcher()], sources=(str(src),))
    assert _Cache.flushes == 2  # no digest yet: flushed, digest written
    jit.refresh_stale_cache("mod", [_Dispatcher()], sources=(str(src),))
    assert _Cache.flushes == 2  # unchanged: kept
    src.write_text("X = 2\n")
    jit.refresh_stale_cache("mod", [_Dispatcher()], sources=(str(src),))
    assert _Cache.flushes == 3
    jit.refresh_stale_cache("other", [object()], sources=(str(src),))  # no numba cache API: no-op
