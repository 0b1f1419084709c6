"""errors.montecarlo and errors.validation: MC through the nonlinear model vs the AM."""

import math

import numpy as np
import pytest

from errors import (InputError, InputModel, NominalState, adaptive_monte_carlo, analytic_model,
                    compare, monte_carlo, numerical_tolerance)
from kinematics import measuring_points

SEED = 12345


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


@pytest.fixture(scope="module")
def runs(state, geometry):
    out = {}
    for values in ("design", "actual"):
        m = InputModel.from_table(geometry, values)
        am = analytic_model(state, m)
        mc = monte_carlo(state, m, np.random.default_rng(SEED), trials=10_000,
                         am_covariance=am.covariance)
        out[values] = (m, am, mc)
    return out


@pytest.mark.parametrize("values", ["design", "actual"])
def test_am_vs_mc_sigma_within_3_percent(runs, values):
    _, am, mc = runs[values]
    assert mc.trials == 10_000 and mc.sigma.shape == (30, 3)
    ratio = mc.sigma / am.sigma
    assert np.all(np.abs(ratio - 1) < 0.03), ratio


@pytest.mark.parametrize("values", ["design", "actual"])
def test_am_ellipsoid_coverage(runs, values):
    _, am, mc = runs[values]
    p = 0.95
    se = math.sqrt(p * (1 - p) / mc.trials)  # 0.0022 at 10^4
    assert np.all(np.abs(mc.am_coverage - p) < 4 * se)
    assert abs(mc.am_coverage.mean() - p) < 2 * se  # 0.0044: the band, on the mean
    # the MC hyperellipsoid's own k_p (S2 §7.7.2) agrees with 2.796
    assert np.all(np.abs(mc.coverage_factor - am.k) < 0.05)


def test_no_failures_and_first_order_ok_in_encoder_mode(runs):
    for values in ("design", "actual"):
        _, am, mc = runs[values]
        c = compare(am, mc)
        assert np.all(mc.failed == 0)
        assert np.all(c.first_order_ok), c.reasons


def test_sigma_standard_error(runs):
    _, _, mc = runs["design"]
    np.testing.assert_allclose(mc.sigma_se / mc.sigma, 1 / math.sqrt(2 * 10_000), rtol=0.1)


def test_same_seed_same_numbers(state, geometry):
    m = InputModel.from_table(geometry, "actual")
    a = monte_carlo(state[:5], m, np.random.default_rng(7), trials=2000)
    b = monte_carlo(state[:5], m, np.random.default_rng(7), trials=2000)
    c = monte_carlo(state[:5], m, np.random.default_rng(8), trials=2000)
    np.testing.assert_array_equal(a.sigma, b.sigma)
    np.testing.assert_array_equal(a.low, b.low)
    assert not np.array_equal(a.sigma, c.sigma)
    with pytest.raises(InputError, match="numpy.random.Generator"):
        monte_carlo(state, m, 7)


def test_uniform_inputs(state, geometry):
    base = InputModel.from_table(geometry, "actual")
    m = InputModel(epsilon=base.epsilon, distribution="uniform", source_epsilon=base.source_epsilon)
    am = analytic_model(state[:6], m)
    mc = monte_carlo(state[:6], m, np.random.default_rng(SEED), trials=10_000)
    assert np.all(np.abs(mc.sigma / am.sigma - 1) < 0.03)


def test_numerical_tolerance():
    np.testing.assert_allclose(numerical_tolerance([420e-9, 7.03e-8, 1.5e-5], 2),
                               [5e-9, 0.5e-9, 0.5e-6], rtol=1e-12)
    assert numerical_tolerance(420e-9, 1) == pytest.approx(50e-9)


def test_adaptive_converges_and_validates(state, geometry):
    m = InputModel.from_table(geometry, "actual")
    st = state[:3]
    am = analytic_model(st, m)
    mc = adaptive_monte_carlo(st, m, np.random.default_rng(SEED), am_covariance=am.covariance,
                              max_trials=2_000_000)
    assert mc.converged and mc.blocks >= 2 and mc.trials == mc.blocks * 10_000
    assert np.all(mc.converged_points)
    c = compare(am, mc)
    assert np.all(c.s1_status != "not validated"), (c.d_low / c.delta, c.d_high / c.delta)
    assert np.all(np.abs(mc.sigma / am.sigma - 1) < 0.01)


def test_paper_mode_first_order_failure_detected(state, geometry):
    """Level pivots (dz = 0): singular Jacobian, half the trials without a root of Eq 5.
    Far from it the paper mode agrees with its AM."""
    m = InputModel.from_table(geometry, "actual")
    am = analytic_model(state, m, mode="paper")
    mc = monte_carlo(state, m, np.random.default_rng(SEED), mode="paper", am_covariance=am.covariance)
    c = compare(am, mc)
    dz = np.abs(state.motors - state.motors[:, 1:2])[:, [0, 2]].min(axis=-1)
    level = dz < 1e-9
    assert level.sum() >= 3
    assert not np.any(c.first_order_ok[level])
    assert np.all(mc.failed[level] > 0.3 * mc.trials)
    far = dz > 0.02
    assert far.sum() >= 10
    assert np.all(c.first_order_ok[far]), [c.reasons[i] for i in np.flatnonzero(far)]
    assert np.all(np.abs(c.sigma_ratio[far] - 1) < 0.03)
    # in between: where the AM flags rho > 0.1, the MC confirms a real disagreement or failures
    flagged = (am.nonlinearity > 0.1) & ~level
    assert flagged.any()
    bad = (mc.failed[flagged] > 0) | np.any(np.abs(c.sigma_ratio[flagged] - 1) > 0.03, axis=-1)
    assert np.all(bad)


def test_adaptive_does_not_claim_convergence_when_every_point_has_failures(state, geometry):
    """Only level points (paper mode): every point has failed trials, so no point may decide."""
    dz = np.abs(state.motors - state.motors[:, 1:2])[:, [0, 2]].min(axis=-1)
    level = np.flatnonzero(dz < 1e-9)[:2]
    m = InputModel.from_table(geometry, "actual")
    mc = adaptive_monte_carlo(state[level], m, np.random.default_rng(SEED), mode="paper", block=2000,
                              max_trials=8000)
    assert np.all(mc.failed > 0)
    assert not mc.converged and not np.any(mc.converged_points)


def test_ellipsoid_coverage_follows_p(state, geometry):
    m = InputModel.from_table(geometry, "design")
    am = analytic_model(state[:5], m)
    mc = monte_carlo(state[:5], m, np.random.default_rng(SEED), trials=10_000, am_covariance=am.covariance, p=0.5)
    se = math.sqrt(0.25 / 10_000)
    assert np.all(np.abs(mc.am_coverage - 0.5) < 4 * se), mc.am_coverage
