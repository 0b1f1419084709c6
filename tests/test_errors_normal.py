"""The Monte Carlo's normal stream (errors._normal): the ziggurat against numpy's, the stream's
distribution, and the same bits from the numpy reference and the compiled kernel on any number of
threads (and so the same Monte Carlo)."""

import math

import numpy as np
import pytest
from scipy.special import ndtr

from errors import InputModel, NominalState, _normal, analytic_model, monte_carlo
from kinematics import jit, measuring_points

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
KEYS = _normal.block_keys(np.random.default_rng(2024))


@pytest.fixture(scope="module")
def draws():
    return _normal.normal_rows(KEYS, 4, 250_000)  # 10^6 draws, rows of 250 000


def test_ziggurat_is_numpys_given_the_same_words():
    """Fed PCG64's words in numpy's order of use, the transform gives numpy's standard_normal:
    the tables (built here from their definition) and the fast path, wedges and tails."""
    n = 40_000
    raw = iter(int(v) for v in np.random.PCG64(5).random_raw(3 * n))
    word = lambda: next(raw)  # noqa: E731
    ours = np.array([_normal.one_normal(word(), word) for _ in range(n)])
    ref = np.random.Generator(np.random.PCG64(5)).standard_normal(n)
    assert np.sum(np.abs(ref) > _normal.ZIGGURAT_R) >= 3  # the tail branch ran
    assert np.max(np.abs(ours - ref) / np.maximum(np.abs(ref), 1e-3)) < 1e-13


def test_stream_is_standard_normal(draws):
    z = np.sort(draws.ravel())
    n = z.size
    ks = np.max(np.maximum(np.arange(1, n + 1) / n - ndtr(z), ndtr(z) - np.arange(n) / n))
    assert ks < 1.95 / math.sqrt(n)  # Kolmogorov-Smirnov at the 0.1 % level
    assert abs(z.mean()) < 4 / math.sqrt(n) and abs(z.var() - 1) < 4 * math.sqrt(2 / n)
    tail = 2 * ndtr(-_normal.ZIGGURAT_R)  # beyond the last strip: the tail algorithm's share
    assert abs(np.mean(np.abs(z) > _normal.ZIGGURAT_R) - tail) < 5 * math.sqrt(tail / n)
    k4 = np.mean(z**4)
    assert abs(k4 - 3) < 5 * math.sqrt(96 / n)


def test_stream_draws_are_uncorrelated(draws):
    n = draws.shape[1]
    for a, b in ((draws[0, :-1], draws[0, 1:]), (draws[0], draws[1]), (draws[2], draws[3])):
        assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(n)


def test_keys_make_the_stream():
    a = _normal.normal_rows(KEYS, 2, 1000)
    assert np.array_equal(a, _normal.normal_rows(KEYS, 2, 1000))
    assert not np.any(a == _normal.normal_rows(_normal.block_keys(np.random.default_rng(2025)), 2, 1000))
    # element j = r m + t: the first row's draws are the first m of one long row
    assert np.array_equal(_normal.normal_rows(KEYS, 1, 2000)[0, :1000], a[0])


@needs_numba
def test_kernel_gives_the_references_bits_on_any_threads():
    import numba

    kern = jit.kernels("errors._kernels_mc")
    m = 3 * kern.NORMAL_CHUNK + 17  # chunks of a row, a partial one last
    rows = np.array([5, 1, 7], dtype=np.int64)
    sigma = np.array([2e-6, 1.0, 3.5])
    ref = _normal.normal_rows(KEYS, 3, m) * sigma[:, None]
    before = numba.get_num_threads()
    outs = []
    try:
        for t in sorted({1, 2, before}):
            numba.set_num_threads(t)
            out = np.zeros((9, m))
            kern.normal_rows(np.uint64(KEYS[0]), np.uint64(KEYS[1]), rows, sigma, out, *_normal.tables())
            outs.append(out)
    finally:
        numba.set_num_threads(before)
    for out in outs:
        assert np.array_equal(out[rows], ref)
        assert not np.any(np.delete(out, rows, axis=0))


@needs_numba
@pytest.mark.parametrize("probe", [False, True])
def test_monte_carlo_is_bit_identical_for_any_threads_and_per_seed(geometry, probe):
    import numba

    state = NominalState.from_tips(geometry, measuring_points(geometry)[:6])
    inputs = InputModel.from_table(geometry, "design", probe=probe)
    am = analytic_model(state, inputs).covariance
    before = numba.get_num_threads()
    runs = []
    try:
        with jit.policy("1"):
            for t in (1, 2):
                numba.set_num_threads(t)
                runs.append(monte_carlo(state, inputs, np.random.default_rng(7), trials=3000, am_covariance=am))
    finally:
        numba.set_num_threads(before)
    with jit.policy("0"):
        runs.append(monte_carlo(state, inputs, np.random.default_rng(7), trials=3000, am_covariance=am))
        other = monte_carlo(state, inputs, np.random.default_rng(8), trials=3000, am_covariance=am)
    for r in runs[1:]:
        for f in ("mean", "sigma", "covariance", "low", "high", "coverage_factor", "am_coverage"):
            assert np.array_equal(getattr(r, f), getattr(runs[0], f)), f
    assert not np.array_equal(other.sigma, runs[0].sigma)
