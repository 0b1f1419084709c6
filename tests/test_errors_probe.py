"""The probe error ep: the extra tip term kept out of the paper's 15 parameters."""

import dataclasses

import numpy as np
import pytest

from errors import InputError, InputModel, NominalState, analytic_model, monte_carlo, significance
from kinematics import measuring_points


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry)[:8])


def test_the_probe_adds_its_variance_to_the_tip(geometry, state):
    off = InputModel.from_table(geometry, "actual")
    on = InputModel.from_table(geometry, "actual", probe=True)
    assert on.probe_epsilon == geometry.error_table("actual").ep == 0.5e-6 and off.probe_epsilon == 0
    assert on.sources[-1] == "ep" and "ep" not in off.sources
    a0, a1 = analytic_model(state, off), analytic_model(state, on)
    assert np.allclose(a1.covariance - a0.covariance, (0.5e-6 / 3) ** 2 * np.eye(3), rtol=0, atol=1e-24)
    assert np.allclose(analytic_model(state, on.scaled("ep", 0.0)).covariance, a0.covariance, rtol=0, atol=0)


def test_shares_with_the_probe_sum_to_one(geometry, state):
    inputs = dataclasses.replace(InputModel.from_table(geometry, "design", probe=True), probe_epsilon=1e-6)
    sig = significance(analytic_model(state, inputs).jacobian, inputs)
    assert np.allclose(sig.source_share.sum(axis=-1), 1.0, atol=1e-12)
    share = dict(sig.ranking(axis="x"))
    # sigma_p = 333 nm per axis against ~420 nm from es on x
    assert 0.3 < share["ep"] < 0.5


def test_monte_carlo_agrees_with_the_am_with_the_probe(geometry, state):
    inputs = dataclasses.replace(InputModel.from_table(geometry, "design", probe=True), probe_epsilon=1e-6)
    am = analytic_model(state, inputs)
    mc = monte_carlo(state, inputs, np.random.default_rng(5), trials=10_000)
    assert np.all(np.abs(mc.sigma / am.sigma - 1) < 0.03)


def test_bad_probe_values_raise(geometry):
    with pytest.raises(InputError, match="probe_epsilon"):
        dataclasses.replace(InputModel.from_table(geometry, "design"), probe_epsilon=-1.0)
    with pytest.raises(InputError, match="unknown source 'ep'"):
        InputModel.from_table(geometry, "design").scaled("ep", 0.5)
