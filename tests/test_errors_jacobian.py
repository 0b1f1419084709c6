"""errors.jacobian: the analytic 3 x 15 Jacobian against central differences and complex step."""

import numpy as np
import pytest

from errors import NominalState, jacobian, measured_tip, numerical_jacobian
from kinematics import measure, measuring_points

from conftest import random_motors

REL = 1e-7


@pytest.fixture(scope="module")
def points_state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


def _rel_err(a, b):
    """max |a - b| per point relative to the point's largest Jacobian entry."""
    return np.max(np.abs(a - b), axis=(-2, -1)) / np.max(np.abs(a), axis=(-2, -1))


def _paper_dz(state):
    return np.abs(state.motors - state.motors[..., 1:2])[..., [0, 2]].min(axis=-1)


def test_zero_deviation_is_the_nominal_tip(points_state):
    for mode in ("encoder", "paper"):
        tip, ok = measured_tip(points_state, np.zeros(15), mode=mode)
        ok_pts = _paper_dz(points_state) > 1e-6 if mode == "paper" else np.ones(30, bool)
        assert np.all(ok[ok_pts])
        np.testing.assert_allclose(tip[ok_pts], points_state.tip[ok_pts], rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", ["central", "complex"])
def test_encoder_jacobian(points_state, geometry, rng, method):
    states = [points_state, NominalState.from_motors(geometry, random_motors(geometry, rng, 50))]
    for st in states:
        ja = jacobian(st)
        jn = numerical_jacobian(st, method=method)
        assert np.all(_rel_err(ja, jn) < REL)
        assert np.all(ja[..., 14] == 0)  # etheta unused in encoder mode


def test_paper_jacobian_complex_step(points_state):
    ja = jacobian(points_state, mode="paper")
    jc = numerical_jacobian(points_state, mode="paper", method="complex")
    good = _paper_dz(points_state) > 1e-3  # away from the singularity (level pivots)
    assert good.sum() >= 20
    assert np.all(_rel_err(ja[good], jc[good]) < REL)
    assert np.all(ja[good][..., [6, 8]] == 0)  # z_a, z_c: encoders not used with reference b
    # z_b, the reference encoder, lifts the whole computed configuration: the tip moves with it
    np.testing.assert_allclose(ja[good][..., 7], np.tile([0.0, 0.0, 1.0], (good.sum(), 1)), atol=1e-12)


def test_paper_jacobian_central_where_smooth(points_state, geometry):
    ja = jacobian(points_state, mode="paper")
    jn = numerical_jacobian(points_state, mode="paper", method="central")
    smooth = _paper_dz(points_state) > 0.02  # dz > 20 mm: h^2 curvature term far below 1e-7
    assert smooth.sum() >= 15
    assert np.all(_rel_err(ja[smooth], jn[smooth]) < REL)


def test_paper_jacobian_other_reference(points_state):
    ja = jacobian(points_state, mode="paper", reference="a")
    jc = numerical_jacobian(points_state, mode="paper", reference="a", method="complex")
    dz = np.abs(points_state.motors[:, 1:] - points_state.motors[:, :1]).min(axis=-1)
    good = dz > 1e-3
    assert np.all(_rel_err(ja[good], jc[good]) < REL)
    assert np.all(ja[good][..., [7, 8]] == 0)


def test_paper_jacobian_not_finite_at_level_pivots(points_state):
    ja = jacobian(points_state, mode="paper")
    level = _paper_dz(points_state) < 1e-9
    assert level.any()
    big = ~np.isfinite(ja[level]).all(axis=(-2, -1)) | (np.abs(ja[level]).max(axis=(-2, -1)) > 1e6)
    assert np.all(big)


def test_model_matches_kinematics_paper_mode(points_state, geometry, rng):
    """measured_tip's paper mode is the kinematics' Eqs 4-6 (lengths and leg angles perturbed)."""
    good = _paper_dz(points_state) > 1e-3
    st = points_state[good]
    dx = np.zeros((int(good.sum()), 15))
    dx[:, 9:12] = rng.normal(0, 1e-5, (len(dx), 3))
    dx[:, 12] = 2e-6
    dx[:, 14] = 1e-4
    tip, ok = measured_tip(st, dx, mode="paper")
    lengths = st.lengths + dx[:, 9:12] + dx[:, 12:13]
    m = measure(geometry, st.motors, lengths, mode="paper", leg_angles=geometry.leg_angles + 1e-4)
    assert np.all(ok)
    np.testing.assert_allclose(tip, m.tip, rtol=0, atol=1e-12)


def test_bad_mode_raises(points_state):
    from errors import InputError

    with pytest.raises(InputError, match="mode must be one of"):
        jacobian(points_state, mode="laser")
    with pytest.raises(InputError, match="leg must be one of"):
        jacobian(points_state, mode="paper", reference="d")
    with pytest.raises(InputError, match=r"dx must have shape \(\.\.\., 15\)"):
        measured_tip(points_state, np.zeros(3))
