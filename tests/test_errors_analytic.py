"""errors.analytic and errors.significance: Eq (10), the 95 % ellipsoid, variance shares."""

import math

import numpy as np
import pytest
from scipy import stats

from errors import (K95_3D, InputModel, NominalState, analytic_model, epsilon_for_sigma, jacobian,
                    propagate, significance, tightening)
from kinematics import measuring_points


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


def test_coverage_factor_3d():
    assert K95_3D == pytest.approx(2.7955, abs=1e-4)
    assert K95_3D == pytest.approx(math.sqrt(stats.chi2.ppf(0.95, 3)), rel=1e-15)


def test_propagate_diagonal_equals_full(state, geometry):
    m = InputModel.from_table(geometry, "actual")
    j = jacobian(state)
    full = j @ m.covariance @ np.swapaxes(j, -1, -2)
    np.testing.assert_allclose(propagate(j, m.covariance), full, rtol=1e-12, atol=1e-13 * full.max())


def test_am_sigma_and_volumetric(state, geometry):
    m = InputModel.from_table(geometry, "actual")
    am = analytic_model(state, m)
    np.testing.assert_allclose(am.sigma ** 2, np.diagonal(am.covariance, axis1=-2, axis2=-1), rtol=1e-12)
    np.testing.assert_allclose(am.volumetric_3sigma, 3 * np.sqrt((am.sigma ** 2).sum(-1)), rtol=1e-12)
    np.testing.assert_allclose(am.semi_axes ** 2 / K95_3D ** 2,
                               np.linalg.eigvalsh(am.covariance), rtol=1e-10)
    assert np.all(am.first_order_ok)


def test_encoder_volumetric_is_rotation_invariant(state, geometry):
    """Isotropic pivot errors and equal length errors: tr(J A J^T) depends only on the frame's
    leg directions, which the rigid frame only rotates, so volumetric 3 sigma is one number."""
    am = analytic_model(state, InputModel.from_table(geometry, "design"))
    np.testing.assert_allclose(am.volumetric_3sigma, am.volumetric_3sigma[0], rtol=1e-9)


@pytest.mark.parametrize("values", ["design", "actual"])
@pytest.mark.parametrize("mode", ["encoder", "paper"])
def test_shares_sum_to_one(state, geometry, values, mode):
    m = InputModel.from_table(geometry, values)
    am = analytic_model(state, m, mode=mode)
    sig = significance(am.jacobian[am.first_order_ok], m)
    np.testing.assert_allclose(sig.parameter_share.sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(sig.source_share.sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(sig.workspace_share("source").sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(sig.workspace_share("parameter").sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(sig.total_variance[..., :3], am.sigma[am.first_order_ok] ** 2, rtol=1e-12)
    assert np.all(sig.parameter_share >= 0)


def test_shares_sum_to_one_correlated(state, geometry):
    base = InputModel.from_table(geometry, "actual")
    r = np.eye(15)
    r[9, 10] = r[10, 9] = -0.5
    m = InputModel(epsilon=base.epsilon, correlation=r, source_epsilon=base.source_epsilon)
    am = analytic_model(state, m)
    sig = significance(am.jacobian, m)
    np.testing.assert_allclose(sig.parameter_share.sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(sig.total_variance[..., :3], am.sigma ** 2, rtol=1e-12)


def test_ranking_and_halving(state, geometry):
    m = InputModel.from_table(geometry, "actual")
    am = analytic_model(state, m)
    sig = significance(am.jacobian, m)
    rank = sig.ranking()
    assert rank[0][0] == "ed" and rank[1][0] == "eb"  # lasers first, runner blocks second
    t = tightening(am.jacobian, m, 0.5)
    assert t[0].source == "ed"
    # halving a source removes 3/4 of its variance share: exact in the linear model
    share = dict(rank)["ed"]
    v = am.volumetric_3sigma
    var_after = (v ** 2) * (1 - 0.75 * sig.source_share[:, 3, list(sig.sources).index("ed")])
    assert t[0].mean_after == pytest.approx(np.sqrt(var_after).mean(), rel=1e-10)
    assert 0 < share < 1


def test_epsilon_for_sigma_round_trip(state, geometry):
    m = InputModel.from_table(geometry, "design")
    am = analytic_model(state, m)
    target = 70e-9
    es = epsilon_for_sigma(am.jacobian, m, "es", target, axis=0)
    m2 = InputModel.from_table(geometry, "design").scaled("es", es / 1e-6)
    am2 = analytic_model(state, m2)
    assert np.sqrt(np.mean(am2.sigma[:, 0] ** 2)) == pytest.approx(target, rel=1e-9)
