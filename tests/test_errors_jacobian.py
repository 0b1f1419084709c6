"""errors.jacobian: the analytic 3 x N Jacobian against central differences and complex step."""

import numpy as np
import pytest

from errors import INDEX, N_PARAMETERS, NominalState, jacobian, measured_tip, numerical_jacobian, parameter_index
from errors.model import _paper_pivots
from kinematics import measure, measuring_points, trilaterate_plain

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
        tip, ok = measured_tip(points_state, np.zeros(N_PARAMETERS), mode=mode)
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
        assert np.all(ja[..., INDEX.etheta] == 0)  # etheta unused in encoder mode
        assert np.all(ja[..., INDEX.bore] == 0)  # bore offsets: second order in encoder mode


def test_paper_jacobian_complex_step(points_state):
    ja = jacobian(points_state, mode="paper")
    jc = numerical_jacobian(points_state, mode="paper", method="complex")
    good = _paper_dz(points_state) > 1e-3  # away from the singularity (level pivots)
    assert good.sum() >= 20
    assert np.all(_rel_err(ja[good], jc[good]) < REL)
    assert np.all(ja[good][..., [parameter_index("z_a"), parameter_index("z_c")]] == 0)  # encoders not used (ref b)
    # z_b, the reference encoder, lifts the whole computed configuration: the tip moves with it
    np.testing.assert_allclose(ja[good][..., parameter_index("z_b")], np.tile([0.0, 0.0, 1.0], (good.sum(), 1)), atol=1e-12)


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
    assert np.all(ja[good][..., [parameter_index("z_b"), parameter_index("z_c")]] == 0)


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
    dx = np.zeros((int(good.sum()), N_PARAMETERS))
    dx[:, INDEX.length] = rng.normal(0, 1e-5, (len(dx), 3))
    dx[:, parameter_index("ecos")] = 2e-6
    dx[:, INDEX.etheta] = 1e-4
    tip, ok = measured_tip(st, dx, mode="paper")
    lengths = st.lengths + dx[:, INDEX.length] + 2e-6
    m = measure(geometry, st.motors, lengths, mode="paper", leg_angles=geometry.leg_angles + 1e-4)
    assert np.all(ok)
    np.testing.assert_allclose(tip, m.tip, rtol=0, atol=1e-12)


def test_bad_mode_raises(points_state):
    from errors import InputError

    with pytest.raises(InputError, match="mode must be one of"):
        jacobian(points_state, mode="laser")
    with pytest.raises(InputError, match="leg must be one of"):
        jacobian(points_state, mode="paper", reference="d")
    with pytest.raises(InputError, match=rf"dx must have shape \(\.\.\., {N_PARAMETERS}\)"):
        measured_tip(points_state, np.zeros(3))


def _bore_dx(n, bore):
    dx = np.zeros((n, N_PARAMETERS))
    dx[:, INDEX.bore.ravel()] = np.reshape(bore, (-1, 6))
    return dx


@pytest.mark.parametrize("mode", ["encoder", "paper"])
def test_model_with_bore_offsets_is_the_mechanism_with_bore_offsets(points_state, geometry, mode):
    """measured_tip's nonlinear bore term against an independent solve of the same mechanism (the
    calibration's predict: axis distances by Newton, then a rigid fit): told the machine's true bore
    offsets, the model returns the machine's true tip from its encoders and lasers."""
    from errors.calibration import predict
    from kinematics import lengths_from_lasers

    good = _paper_dz(points_state) > 1e-3
    z = points_state.motors[good]
    bore = np.random.default_rng(4).normal(0, 40e-6, 6)  # a large offset: the nonlinear term matters
    tip_true, lasers = predict(geometry, z, bore)
    lengths = lengths_from_lasers(geometry, lasers)
    state = NominalState(geometry, tip_true, z, geometry.pivots(z), lengths)
    tip, ok = measured_tip(state, _bore_dx(len(z), bore), mode=mode)
    assert np.all(ok)
    np.testing.assert_allclose(tip, tip_true, rtol=0, atol=1e-12)
    # not told: the encoder mode misses by the second-order length error, the paper mode by far more
    tip0, _ = measured_tip(state, np.zeros(N_PARAMETERS), mode=mode)
    miss = np.linalg.norm(tip0 - tip_true, axis=-1)
    assert (miss.max() < 1e-8) if mode == "encoder" else (miss.max() > 1e-6)


def test_encoder_bore_term_is_second_order(points_state):
    """A bore offset o of leg a lengthens the line pivot-tip by |o|^2 / 2l: the encoder-mode tip moves
    by d tip / d l_a times that (1.9 nm at 40 um), and its Jacobian column is 0."""
    o = np.array([30e-6, -26.5e-6])  # |o| = 40 um
    dx = np.zeros(N_PARAMETERS)
    dx[INDEX.bore[0]] = o
    tip, _ = measured_tip(points_state, dx)
    l_a = points_state.lengths[:, 0]
    predicted = jacobian(points_state)[..., parameter_index("l_a")] * (o @ o / (2 * l_a))[:, None]
    np.testing.assert_allclose(tip - points_state.tip, predicted, rtol=1e-4, atol=2e-16)  # rounding of 0.3 m tips
    assert 1e-9 < np.linalg.norm(tip - points_state.tip, axis=-1).max() < 5e-9


def test_paper_bore_columns_are_the_angle_change(points_state, geometry):
    """Paper mode: a bore offset acts through Eq (6)'s angle, d gamma_rj = -(v_r . o_j / l_j + v_j . o_r / l_r)
    / sin beta: its column is the etheta column of that pair times d gamma / d eb (here: leg a's
    offset, which changes the angle a-b only; reference b)."""
    good = _paper_dz(points_state) > 1e-3
    st = points_state[good]
    ja = jacobian(st, mode="paper")
    v, u = geometry.leg_directions, geometry.leg_frames[:, :, :2]
    beta_ab = geometry.leg_angles[0]
    # Eq (6)'s angle of the pair (a, b) alone: tip change per rad, by complex step through the model
    h = 1e-30
    lengths = st.lengths.astype(complex)
    dbeta = np.zeros((len(st), 3), complex)
    dbeta[:, 0] = 1j * h
    pivots, _ = _paper_pivots(st, np.zeros((len(st), 3, 3)), lengths, dbeta, 1)
    d_tip_d_beta_ab = trilaterate_plain(pivots, lengths).imag / h
    for k in range(2):
        dgamma = -(v[1] @ u[0, :, k]) / st.lengths[:, 0] / np.sin(beta_ab)
        np.testing.assert_allclose(ja[..., INDEX.bore[0, k]], d_tip_d_beta_ab * dgamma[:, None],
                                   rtol=1e-9, atol=1e-9 * np.abs(ja[..., INDEX.bore[0, k]]).max())
    assert np.all(np.isfinite(ja[..., INDEX.bore])) and np.abs(ja[..., INDEX.bore]).max() > 1.0


def test_leg_rotations_turn_the_lines_about_the_apex(points_state, geometry):
    """The legs' rotations (Table 1's etheta as the twin realises it): line_geometry turns each leg's
    line about the apex by er1 x_i + er2 y_i (its bore offset with it): the lengths stay, the pair
    angles are those of the turned lines (checked with an independent rotation, scipy's), and
    rotation_angle_jacobian is their first order (central differences); a turn of the whole frame,
    projected on the legs, changes no angle."""
    from scipy.spatial.transform import Rotation

    from errors.model import line_geometry, rotation_angle_jacobian
    from kinematics import PAIRS

    st = points_state[:5]
    frames, v = geometry.leg_frames, geometry.leg_directions
    rng = np.random.default_rng(11)
    rot = rng.normal(0, 2e-3, (3, 2))
    bore = rng.normal(0, 40e-6, (3, 2))
    lengths, dgamma = line_geometry(geometry, st.lengths, np.broadcast_to(bore, (5, 3, 2)),
                                    rotation=np.broadcast_to(rot, (5, 3, 2)))
    plain, _ = line_geometry(geometry, st.lengths, np.broadcast_to(bore, (5, 3, 2)))
    np.testing.assert_allclose(lengths, plain, rtol=1e-15)
    for n in range(5):
        q = [Rotation.from_rotvec(frames[i, :, :2] @ rot[i]).apply(st.lengths[n, i] * v[i] + frames[i, :, :2] @ bore[i])
             for i in range(3)]
        gamma = [np.arccos(q[i] @ q[j] / (np.linalg.norm(q[i]) * np.linalg.norm(q[j]))) for i, j in PAIRS]
        np.testing.assert_allclose(dgamma[n], np.array(gamma) - geometry.leg_angles, rtol=0, atol=1e-12)
    # first order: d gamma / d rotation, central differences at o = 0
    jac = rotation_angle_jacobian(geometry)
    h = 1e-6
    zero = np.zeros((1, 3, 2))
    for i in range(3):
        for k in range(2):
            r = np.zeros((1, 3, 2))
            r[0, i, k] = h
            up = line_geometry(geometry, st.lengths[:1], zero, rotation=r)[1]
            down = line_geometry(geometry, st.lengths[:1], zero, rotation=-r)[1]
            np.testing.assert_allclose((up - down)[0] / (2 * h), jac[:, i, k], rtol=1e-6, atol=1e-9)
    assert np.all(np.abs(jac).sum(axis=(1, 2)) > 0.5)  # every pair angle responds
    omega = rng.normal(size=3)  # the whole frame turned: no angle changes
    whole = np.einsum("icq,c->iq", frames[:, :, :2], omega)
    np.testing.assert_allclose(np.einsum("pik,ik->p", jac, whole), 0.0, atol=1e-12)


@pytest.mark.parametrize("sources", ["table", "all"])
def test_wanted_columns_are_the_full_jacobians_to_the_bit(geometry, rng, sources):
    """jacobian(columns=...) leaves out the groups none of whose columns is asked for (zero there but
    in the fused mode's weights) and gives every column asked for as the full Jacobian does; the fused weights' covariance forms
    no column without variance and is the same to the bit."""
    from errors import InputModel, reading_covariance, reading_jacobian, reading_model
    from errors.jacobian import SKIPPABLE, skipped_groups

    state = NominalState.from_motors(geometry, random_motors(geometry, rng, 40))
    rm = reading_model(InputModel.from_table(geometry, "actual", sources=sources))
    full_g = reading_jacobian(state)
    assert np.array_equal(reading_covariance(state, rm), reading_covariance(state, rm, full_g))
    base = np.concatenate([INDEX.pivot.ravel(), INDEX.length])
    asks = [np.concatenate([base, INDEX.bore.ravel()]), np.concatenate([base, [INDEX.etheta]]), INDEX.thermal,
            np.ravel(INDEX.rotation), np.arange(N_PARAMETERS)]
    for mode in ("encoder", "paper", "mechanism", "fused"):
        full = jacobian(state, mode=mode, inputs=rm)
        for cols in asks:
            part = jacobian(state, mode=mode, inputs=rm, columns=cols)
            assert np.array_equal(part[..., cols], full[..., cols], equal_nan=True), (mode, cols)
            for grp in skipped_groups(cols) if mode != "fused" else ():  # (fused: G keeps its weights' columns)
                assert not np.any(part[..., np.ravel(getattr(INDEX, grp))])
            if mode != "encoder" and cols is asks[0]:  # something is left out there
                assert {"thermal", "elastic", "components"} <= skipped_groups(cols) <= set(SKIPPABLE)
                assert np.any(full[..., INDEX.elastic] != 0) or mode == "encoder"


@pytest.mark.parametrize("sources", ["table", "all"])
def test_reading_covariance_in_chunks_is_one_pass_to_the_bit(geometry, rng, sources, monkeypatch):
    """A long batch's readings' covariance, formed in chunks of rows (the last taking the remainder),
    is the one pass's to the bit; a chunk size that changed any row would fail it."""
    import errors.fused as fused
    from errors import InputModel, reading_covariance, reading_model

    state = NominalState.from_motors(geometry, random_motors(geometry, rng, 1100))
    rm = reading_model(InputModel.from_table(geometry, "actual", sources=sources))
    one = fused._covariance(state, rm)
    assert fused._COV_ROWS < len(state)  # the default chunks this batch (two chunks, the last of 588 rows)
    chunks = reading_covariance(state, rm)
    assert np.array_equal(chunks, one)
    for rows in (64, 100, 333):  # other splits, remainders of every size
        monkeypatch.setattr(fused, "_COV_ROWS", rows)
        assert np.array_equal(reading_covariance(state, rm), one), rows
    # a batch with more than one axis is one pass
    monkeypatch.setattr(fused, "_COV_ROWS", 8)
    small = state[:60]
    two_d = NominalState(geometry, *(a.reshape((6, 10) + a.shape[1:]) for a in
                                     (small.tip, small.motors, small.pivots, small.lengths)))
    assert np.array_equal(reading_covariance(two_d, rm).reshape(60, 6, 6), one[:60])
