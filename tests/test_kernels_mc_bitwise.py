"""The Monte Carlo's compiled path against its numpy reference, bit for bit (issue 12).

tests/test_kernels_errors.py holds the kernels to the reference at 1e-12; here every field of
the result must be the same float64 (NaN where the reference has NaN), on the bench's case
(10^4 trials at the 30 measuring points) and on odd sizes, and the selection that finds the
interval ends must give numpy's order statistics on ties, sorted and reversed input.
"""

import numpy as np
import pytest

from errors import InputModel, NominalState, analytic_model, monte_carlo
from errors import montecarlo as mcm
from kinematics import jit, measuring_points
from conftest import kernel_block_stats

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
FIELDS = ("failed", "mean", "sigma", "sigma_se", "covariance", "low", "high", "coverage_factor",
          "am_coverage", "interval_se", "tolerance", "converged_points")


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


def _bitwise(ref, fast):
    for f in FIELDS:
        a, b = np.asarray(getattr(ref, f)), np.asarray(getattr(fast, f))
        assert a.shape == b.shape, f
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)) if a.dtype == b.dtype == float else \
            np.array_equal(a, b), f


@pytest.mark.parametrize("trials, points, values, mode", [
    (10_000, 30, "design", "encoder"),  # the bench's row
    (1237, 7, "actual", "encoder"),
    (333, 1, "design", "encoder"),
    (2001, 5, "actual", "paper"),  # paper mode: failed trials at some points
])
def test_mc_kernel_equals_reference_bitwise(state, geometry, trials, points, values, mode):
    st = state[:points]
    inputs = InputModel.from_table(geometry, values)
    am = analytic_model(st, inputs, mode=mode).covariance
    out = []
    for policy in ("0", "1"):
        with jit.policy(policy):
            out.append(monte_carlo(st, inputs, np.random.default_rng(97 + trials), trials=trials,
                                   mode=mode, am_covariance=am))
    _bitwise(*out)


@pytest.mark.parametrize("kind", ["random", "ties", "sorted", "reversed", "constant", "two-values"])
def test_selection_gives_the_order_statistic_and_the_partial_order(rng, kind):
    kern = jit.kernels("errors._kernels_mc")
    n = 1001
    a = {"random": rng.normal(size=n), "ties": rng.integers(0, 7, n).astype(float),
         "sorted": np.arange(n, dtype=float), "reversed": np.arange(n, 0, -1.0),
         "constant": np.full(n, 2.5), "two-values": np.where(rng.random(n) < 0.9, 1.0, -1.0)}[kind]
    want = np.sort(a)
    for k in (0, 1, 17, 250, n // 2, n - 18, n - 2, n - 1):
        b = a.copy()
        v = kern._select_lomuto(b, n, k)
        assert v == want[k] and b[k] == want[k]
        assert np.all(b[:k] <= v) and np.all(b[k + 1:] >= v)
        assert np.array_equal(np.sort(b), want)  # a permutation of the input


def test_tails_split_when_the_thresholds_cross(rng):
    """p = 0.2: the tails' thresholds sit at the mean (z = 0), a value equal to both belongs to
    both tails; the intervals must still be numpy's quantiles."""
    m, n = 2001, 3
    dev = rng.normal(0, 1e-7, (m, n, 3))
    dev[::3, 0, 0] = 0.0  # many values at (near) the mean
    ok = np.ones((m, n), bool)
    for p in (0.2, 0.95):
        ref = mcm._block_stats(dev, ok, p, None)
        out = kernel_block_stats(dev, ok, p, None)
        assert np.array_equal(out[4], ref["low"]) and np.array_equal(out[5], ref["high"])
        assert np.array_equal(np.sqrt(out[6]), ref["k"])


def test_mc_same_bits_on_one_and_two_threads(state, geometry, monkeypatch):
    """The block's thread count follows the machine's free cores (montecarlo._free_threads);
    each count must give the same result."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here: 2 would be clamped to 1")
    inputs = InputModel.from_table(geometry, "design")
    am = analytic_model(state, inputs).covariance
    out = []
    before = numba.get_num_threads()
    for n in (1, 2):
        monkeypatch.setattr(mcm, "_free_threads", lambda pool, n=n: n)
        with jit.policy("1"):
            out.append(monte_carlo(state, inputs, np.random.default_rng(11), trials=3001, am_covariance=am))
        assert numba.get_num_threads() == before
    _bitwise(*out)
    assert 1 <= mcm._free_threads(numba.config.NUMBA_NUM_THREADS) <= numba.config.NUMBA_NUM_THREADS
