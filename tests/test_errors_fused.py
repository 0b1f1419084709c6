"""errors.fused: the mechanism and fused modes' Jacobians, the readings' covariance, the bound."""

import numpy as np
import pytest

import errors.model
from errors import (INDEX, N_PARAMETERS, InputError, InputModel, NominalState, ReadingModel, analytic_model,
                    cramer_rao, fused_estimate, jacobian, measured_tip, numerical_jacobian, reading_jacobian)
from errors.alarm import synthetic_readings
from errors.fused import frame_maps, fused_sensitivity
from errors.jacobian import input_maps
from kinematics import MODES, measuring_points

from conftest import random_motors

REL = 1e-7


@pytest.fixture(scope="module")
def points_state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


@pytest.fixture(scope="module")
def states(geometry, points_state):
    rng = np.random.default_rng(31)
    return [points_state, NominalState.from_motors(geometry, random_motors(geometry, rng, 50))]


def _rel_err(a, b):
    return np.max(np.abs(a - b), axis=(-2, -1)) / np.max(np.abs(a), axis=(-2, -1))


def test_modes_defined_once():
    assert errors.model.MODES is MODES
    assert MODES == ("encoder", "paper", "mechanism", "fused")


@pytest.mark.parametrize("values", ["design", "actual"])
@pytest.mark.parametrize("method", ["central", "complex"])
@pytest.mark.parametrize("mode", ["mechanism", "fused"])
def test_jacobian_vs_differences(geometry, states, values, method, mode):
    inputs = InputModel.from_table(geometry, values)
    for st in states:
        ja = jacobian(st, mode=mode, inputs=inputs)
        jn = numerical_jacobian(st, mode=mode, method=method, inputs=inputs)
        assert np.all(_rel_err(ja, jn) < (1e-12 if method == "complex" else REL))


def test_zero_columns_and_nominal_tip(geometry, points_state):
    inputs = InputModel.from_table(geometry, "actual")
    jm = jacobian(points_state, mode="mechanism")
    assert np.all(jm[..., INDEX.length] == 0) and np.all(jm[..., INDEX.common_length] == 0)  # no lasers
    assert np.all(np.linalg.norm(jm[..., INDEX.etheta], axis=-1) > 0.3)  # etheta is (m/rad: about the leg length)
    # a bore offset turns the lines pivot-tip: first order in the frame's modes (zero in encoder mode)
    assert np.all(np.linalg.norm(jm[..., INDEX.bore], axis=-2) > 0.1)
    jf = jacobian(points_state, mode="fused", inputs=inputs)
    assert np.all(np.abs(jf).max(axis=-2) > 0)  # every parameter reaches the fused tip
    for mode in ("mechanism", "fused"):
        tip, ok = measured_tip(points_state, np.zeros(N_PARAMETERS), mode=mode, inputs=inputs)
        assert np.all(ok) and np.max(np.abs(tip - points_state.tip)) <= 1e-12


def test_z_error_is_an_encoder_error(geometry, points_state):
    """z_i moves the model's pivot along its path: exactly an encoder reading error."""
    g = reading_jacobian(points_state)
    for i in range(3):
        np.testing.assert_allclose(g[:, :, INDEX.pivot[i, 2]], np.tile(np.eye(6)[i], (30, 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(g[:, 3:, INDEX.length], np.tile(np.eye(3), (30, 1, 1)), rtol=0, atol=1e-15)


@pytest.mark.parametrize("values", ["design", "actual"])
def test_fused_am_is_the_bound_and_others_are_above(geometry, points_state, values):
    inputs = InputModel.from_table(geometry, values)
    crb = cramer_rao(points_state, inputs)
    am = analytic_model(points_state, inputs, mode="fused")
    scale = np.trace(crb.covariance, axis1=1, axis2=2)[:, None]
    assert np.max(np.abs(am.covariance - crb.covariance) / scale[..., None]) <= 1e-9
    for mode in ("encoder", "paper", "mechanism"):
        a = analytic_model(points_state, inputs, mode=mode)
        ok = a.first_order_ok
        assert ok.sum() >= 20
        gap = np.linalg.eigvalsh(a.covariance[ok] - crb.covariance[ok])
        assert np.all(gap >= -1e-9 * scale[ok])  # J_mode A J_mode^T >= CRB (PSD order)
        assert np.all(a.sigma[ok] >= crb.sigma[ok] * (1 - 1e-9))


def test_encoder_mode_is_a_function_of_the_readings(geometry, points_state):
    """J_encoder = K_encoder G with K_encoder = [T_P S, T_L]: the map G of the parameters onto the
    readings carries the encoder mode's error model exactly (same parameters, same signs)."""
    maps = frame_maps(points_state)
    s9 = np.zeros((9, 3))
    for i in range(3):
        s9[3 * i:3 * i + 3, i] = geometry.motor_direction[i]
    k_enc = np.concatenate([maps["T_P"] @ s9, maps["T_L"]], axis=-1)
    np.testing.assert_allclose(k_enc @ reading_jacobian(points_state), jacobian(points_state), rtol=0, atol=1e-12)
    inputs = InputModel.from_table(geometry, "actual")
    np.testing.assert_allclose(fused_sensitivity(points_state, inputs) @ reading_jacobian(points_state),
                               jacobian(points_state, mode="fused", inputs=inputs), rtol=0, atol=1e-14)


def test_synthetic_machines_agree_with_the_error_model(geometry, points_state, rng):
    """Readings of true machines drawn with delta = model input - truth: the readings estimator's
    error is the error model's J q (second order apart), with W at its own state."""
    model = ReadingModel(InputModel.from_table(geometry, "actual"))
    syn = synthetic_readings(points_state, model, rng, 200)
    est = fused_estimate(geometry, syn.encoders, syn.lengths, model)
    err = est.tip - syn.tip
    lin = np.einsum("pij,mpj->mpi", jacobian(points_state, mode="fused", inputs=model), syn.parameters)
    assert np.max(np.linalg.norm(err - lin, axis=-1)) <= 1e-3 * np.max(np.linalg.norm(err, axis=-1))
    # the error model's nonlinear fused mode (weights at the nominal state) on the same draws
    tip, ok = measured_tip(points_state, syn.parameters, mode="fused", inputs=model)
    assert np.all(ok)
    assert np.max(np.linalg.norm(tip - points_state.tip - lin, axis=-1)) <= 1e-3 * np.max(np.linalg.norm(err, axis=-1))


def test_fused_mode_needs_its_weights(points_state):
    with pytest.raises(InputError, match="the fused mode needs its weights"):
        jacobian(points_state, mode="fused")
    with pytest.raises(InputError, match="the fused mode needs its weights"):
        measured_tip(points_state, np.zeros(N_PARAMETERS), mode="fused")
    with pytest.raises(InputError, match="input_maps is the map of the trilateration modes"):
        input_maps(points_state, mode="mechanism")
    with pytest.raises(InputError, match=rf"dx must have shape \(\.\.\., {N_PARAMETERS}\)"):
        measured_tip(points_state, np.zeros(3), mode="mechanism")
    with pytest.raises(InputError, match="noise must be 6 finite"):
        ReadingModel(InputModel(np.zeros(N_PARAMETERS)), noise=-1.0)
    with pytest.raises(InputError, match="singular"):
        cramer_rao(points_state, InputModel(np.zeros(N_PARAMETERS)))


def _einsum_pivot_map(x, dpdq, skip):
    """The reference of errors.fused._times_pivot_map: the full product of the dense map."""
    return np.einsum("...ij,...jk->...ik", x, dpdq())


@pytest.mark.parametrize("values", ["design", "actual"])
def test_structured_products_are_the_dense_products_to_the_bit(geometry, states, monkeypatch, values):
    """The frame modes' x @ dP/dq by its structure (errors.fused._times_pivot_map, dP/dq not formed
    where only its unit pivot columns are read) against the dense einsum it replaces: G, the
    readings' covariance, and the mechanism and fused Jacobians (every column, and only some
    columns asked for), bit for bit; also at a point where the frame maps are not finite."""
    import errors.fused as fused

    rm = fused.reading_model(InputModel.from_table(geometry, values))
    sing = NominalState(geometry, *(np.concatenate([a, a[:1]]) for a in
                                    (states[1].tip, states[1].motors, states[1].pivots, states[1].lengths)))
    maps = frame_maps(sing)
    maps["X_P"][-1, 0, 0] = np.inf  # a non-finite map: the dense product's NaN columns
    cols = np.concatenate([INDEX.pivot.ravel(), INDEX.length, INDEX.bore.ravel()])

    def run():
        out = []
        for st in states:
            out += [reading_jacobian(st), rm.covariance(st), jacobian(st, mode="mechanism"),
                    jacobian(st, mode="fused", inputs=rm), jacobian(st, mode="fused", inputs=rm, columns=cols),
                    jacobian(st, mode="mechanism", columns=cols)]
        for skip in (frozenset(), fused._variance_skip(rm)):
            out += list(fused._mech_and_lengths(sing, maps, skip))
        return out

    new = run()
    monkeypatch.setattr(fused, "_times_pivot_map", _einsum_pivot_map)
    ref = run()
    for a, b in zip(ref, new):
        np.testing.assert_array_equal(a, b)
    assert np.isnan(new[-3][-1]).any() and np.isfinite(new[-3][:-1]).all()  # j: the dense NaN kept
