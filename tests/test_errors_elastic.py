"""The elastic terms (errors.elastic): the group, its sources (machine file, "all" only), its columns
against finite differences of the closed form, and the default "table" figures unchanged."""

import dataclasses
import tomllib

import numpy as np
import pytest

import kinematics as kin
from errors import (COMPENSATED_MODES, ELASTIC_MODES, EXTRA_SOURCES, INDEX, InputModel, NominalState, ReadingModel,
                    analytic_model, jacobian, measured_tip, numerical_jacobian, parameter_index)
from errors.compensation import _angles, _pose, standard_frame
from errors.compliance import respond
from errors.elastic import angle_errors, elastic_angle_map


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, kin.measuring_points(geometry)[::3])


def test_the_sources_are_the_machine_files_and_only_under_all(geometry, state):
    raw = tomllib.loads(kin.default_machine_path().read_text())["frame"]["legs"]
    legs = geometry.physics.legs
    assert (legs.youngs_modulus_epsilon, legs.wall_epsilon) == (raw["youngs_modulus_epsilon_rel"], raw["wall_epsilon_m"])
    assert legs.youngs_modulus_epsilon > 0 and legs.wall_epsilon > 0 and "elastic" in EXTRA_SOURCES
    for values in ("design", "actual"):
        table = InputModel.from_table(geometry, values)
        full = InputModel.from_table(geometry, values, sources="all")
        assert not np.any(table.epsilon[INDEX.elastic]) and "youngs_modulus" not in table.sources
        assert full.epsilon[INDEX.elastic].tolist() == [legs.youngs_modulus_epsilon, legs.wall_epsilon]
        assert {"youngs_modulus", "wall"} <= set(full.extra_sources)
        # the default's AM is Table 1's columns' alone; "all" adds the elastic columns' own J A J^T
        j = jacobian(state, mode="mechanism")
        others = np.delete(np.arange(j.shape[-1]), np.r_[INDEX.elastic, INDEX.thermal, INDEX.components])
        jo = j[..., others] * table.sigma[others]
        np.testing.assert_allclose(analytic_model(state, table, mode="mechanism").covariance,
                                   jo @ np.swapaxes(jo, -1, -2), rtol=1e-12, atol=0)
        je = j[..., INDEX.elastic] * full.sigma[INDEX.elastic]
        jt = j[..., np.r_[INDEX.thermal, INDEX.components]] * full.sigma[np.r_[INDEX.thermal, INDEX.components]]
        np.testing.assert_allclose(analytic_model(state, full, mode="mechanism").covariance,
                                   jo @ np.swapaxes(jo, -1, -2) + jt @ np.swapaxes(jt, -1, -2)
                                   + je @ np.swapaxes(je, -1, -2), rtol=1e-10, atol=1e-24)


def test_the_encoder_columns_are_zero_and_the_compensated_modes_are_not(geometry, state):
    assert ELASTIC_MODES == COMPENSATED_MODES == ("paper", "mechanism", "fused")
    assert not np.any(jacobian(state, mode="encoder")[..., INDEX.elastic])
    rm = ReadingModel(InputModel.from_table(geometry, "actual", sources="all"))
    for mode in ELASTIC_MODES:
        j = jacobian(state, mode=mode, inputs=rm)[..., INDEX.elastic]
        ok = np.all(np.isfinite(j), axis=(-2, -1))
        assert ok.sum() >= 6 and np.all(np.abs(j[ok]).max(axis=-2) > 0), mode


@pytest.mark.parametrize("mode", ["paper", "mechanism", "fused"])
def test_the_columns_match_finite_differences_of_the_closed_form(geometry, state, mode):
    rm = ReadingModel(InputModel.from_table(geometry, "actual", sources="all"))
    kw = {"inputs": rm} if mode == "fused" else {}
    j = jacobian(state, mode=mode, **kw)[..., INDEX.elastic]
    cs = numerical_jacobian(state, mode=mode, method="complex", **kw)[..., INDEX.elastic]
    # central differences of the nonlinear model (the closed form's angles at E (1 -+ h), wall -+ h)
    fd = np.zeros_like(j)
    for c, h in enumerate((1e-5, 1e-8)):
        dx = np.zeros(j.shape[:-2] + (jacobian(state).shape[-1],))
        dx[..., INDEX.elastic[c]] = h
        fd[..., c] = (measured_tip(state, dx, mode=mode, **kw)[0] - measured_tip(state, -dx, mode=mode, **kw)[0]) / (2 * h)
    ok = np.all(np.isfinite(j), axis=(-2, -1)) & (np.abs(j).max(axis=(-2, -1)) < 1.0)  # paper: off its singular points
    scale = np.abs(j[ok]).max(axis=(0, 1))
    assert np.all(np.abs(j[ok] - cs[ok]).max(axis=(0, 1)) <= 1e-9 * scale)
    assert np.all(np.abs(j[ok] - fd[ok]).max(axis=(0, 1)) <= 1e-4 * scale)
    wrong = j * np.array([1.0, 1.02])  # a column 2 % off fails the same comparison
    assert np.abs(wrong[ok] - fd[ok]).max(axis=(0, 1))[1] > 1e-4 * scale[1]


def test_the_angle_errors_are_the_closed_forms_response_for_the_true_tubes(geometry, state):
    """The nonlinear angle error against the tripod solved anew (errors.compliance.respond) with
    the true tubes: no basis, no linearisation."""
    frame = standard_frame(geometry)
    pose = _pose(geometry, state.tip, state.pivots)
    chords = state.pivots - state.tip[..., None, :]
    model = respond(frame, pose)
    for de, dw in ((0.03, 0.0), (0.0, 3e-4), (-0.02, -1e-4)):
        legs = frame.tube
        true = dataclasses.replace(frame, tube=dataclasses.replace(legs, youngs_modulus=legs.youngs_modulus * (1 - de),
                                                                   wall=legs.wall - dw))
        t = respond(true, pose)
        want = (_angles(chords + model.deflection + frame.bearing_compliance * model.forces)
                - _angles(chords + t.deflection + frame.bearing_compliance * t.forces))
        d = np.zeros(state.shape + (jacobian(state).shape[-1],))
        d[..., parameter_index("dE_rel")], d[..., parameter_index("dwall")] = de, dw
        got = angle_errors(state, d)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())

    def remainder(de, dw):  # the first order's remainder, largest over points and pairs
        d = np.zeros(state.shape + (jacobian(state).shape[-1],))
        d[..., parameter_index("dE_rel")], d[..., parameter_index("dwall")] = de, dw
        return np.abs(elastic_angle_map(state) @ np.array([de, dw]) - angle_errors(state, d)).max()

    # second order: a quarter of the size leaves a sixteenth of the remainder
    for de, dw in ((0.03, 0.0), (0.0, 3e-4), (0.02, -1e-4)):
        assert 14.0 <= remainder(de, dw) / remainder(de / 4, dw / 4) <= 18.0, (de, dw)
    assert angle_errors(state, np.zeros(jacobian(state).shape[-1])) == 0.0


def test_the_probing_forces_share_in_the_elastic_terms_is_computed(geometry, state):
    """The elastic columns under another load (loaded_state): a tip force's are linear in it (10x the
    force: 100x its variance alone), opposite forces' cross terms cancel (the mean of the +-F shares is
    the weight's plus the force's alone), and the weight-only state's columns are the error model's.
    The machine file's 1 mN: alone <= 1e-7 of the variance (measured 6.5e-9 at the 30 points)."""
    from errors import probing_force_share
    from errors.elastic import loaded_state

    inputs = InputModel.from_table(geometry, "design", sources="all")
    same = loaded_state(state)
    np.testing.assert_allclose(jacobian(same, mode="mechanism")[..., INDEX.elastic],
                               jacobian(state, mode="mechanism")[..., INDEX.elastic], rtol=1e-12, atol=0)
    one = probing_force_share(state, inputs, mode="mechanism")
    ten = probing_force_share(state, inputs, mode="mechanism", force=10 * one["force_N"])
    assert one["force_N"] == geometry.probe.probing_force
    for axis in "xyz":
        np.testing.assert_allclose(ten["force_alone"][axis], 100 * np.array(one["force_alone"][axis]), rtol=1e-6)
        mean = 0.5 * (np.array(ten["weight_and_force"]["+" + axis]) + np.array(ten["weight_and_force"]["-" + axis]))
        # to 1e-6: the angle map is taken at the deflected chords (second order in the load); the cross
        # term itself is ~4e-4 of the share at 10 mN
        np.testing.assert_allclose(mean, np.array(ten["weight"]) + np.array(ten["force_alone"][axis]), rtol=1e-6)
    assert 0 < one["force_alone_max"] < 1e-7 and 0 < one["change_max"] < 1e-3
    assert one["weight"][-1] > 1e-3  # the weight's share: percent-level in the design values
    assert probing_force_share(state, inputs, mode="encoder") is None
    assert probing_force_share(state, InputModel.from_table(geometry, "design"), mode="mechanism") is None
