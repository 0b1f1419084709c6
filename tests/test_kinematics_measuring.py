import numpy as np
import pytest

from kinematics import (NoIntersection, forward, laser_readings, lengths_from_lasers, measure,
                        pivot_heights)

from conftest import random_motors


def test_paper_mode_agrees_with_encoder_mode(geometry, rng):
    pose = forward(geometry, random_motors(geometry, rng, 2000))
    enc = measure(geometry, pose.motors, pose.lengths, mode="encoder")
    pap = measure(geometry, pose.motors, pose.lengths, mode="paper")
    assert np.max(np.abs(enc.tip - pose.tip)) <= 1e-12
    # paper mode is exact but amplifies rounding by its gain (large near level pivots)
    err = np.linalg.norm(pap.tip - pose.tip, axis=-1)
    assert np.all(err <= 1e-15 * np.maximum(pap.gain, 1.0) * 10 + 1e-13)
    assert np.max(np.abs(pap.motors - pose.motors)[pap.gain < 100]) <= 1e-12


def test_pivot_heights_are_eqs_4_to_6(geometry):
    pose = forward(geometry, [0.03, -0.02, 0.01])
    z = pivot_heights(geometry, pose.lengths, -0.02, pose.motors, reference="b")
    assert np.allclose(z, pose.motors, atol=1e-14)
    # Eqs 5-6 written out for the vertical paths: dz^2 = d^2 - b^2
    la, lb = pose.lengths[0], pose.lengths[1]
    d2 = la**2 + lb**2 - 2 * la * lb * np.cos(geometry.leg_angles[0])
    b2 = np.sum((geometry.pivot_home[0, :2] - geometry.pivot_home[1, :2]) ** 2)
    assert np.sqrt(d2 - b2) == pytest.approx(0.03 - (-0.02), abs=1e-14)
    # the hint chooses the sign: the mirrored root is the other solution of Eq 5
    z_wrong = pivot_heights(geometry, pose.lengths, -0.02, [-0.1, 0.0, -0.1], reference="b")
    assert z_wrong[0] == pytest.approx(-0.02 - 0.05, abs=1e-14)


def test_paper_gain_grows_as_heights_meet(geometry):
    gains = []
    for dz in (0.05, 0.005, 0.0005):
        pose = forward(geometry, [dz, 0.0, -0.7 * dz])
        m = measure(geometry, pose.motors, pose.lengths, mode="paper")
        h = 1e-9
        num = np.stack([(measure(geometry, pose.motors, pose.lengths + h * e, mode="paper").tip
                         - measure(geometry, pose.motors, pose.lengths - h * e, mode="paper").tip) / (2 * h)
                        for e in np.eye(3)], -1)
        assert m.gain == pytest.approx(np.linalg.norm(num, 2), rel=1e-5)
        gains.append(float(m.gain))
    assert 8 < gains[0] < 13 and gains[1] > 9 * gains[0] and gains[2] > 9 * gains[1]
    enc = measure(geometry, pose.motors, pose.lengths, mode="encoder")
    assert enc.gain < 2


def test_lasers_round_trip(geometry):
    lengths = np.array([0.4, 0.41, 0.42])
    assert np.allclose(lengths_from_lasers(geometry, laser_readings(geometry, lengths)), lengths, atol=1e-16)
    assert np.allclose(laser_readings(geometry, lengths), lengths - [0.294047, 0.289906, 0.289402])


def test_bad_input_raises(geometry):
    pose = forward(geometry, [0.01, 0.0, 0.0])
    with pytest.raises(ValueError, match="mode"):
        measure(geometry, pose.motors, pose.lengths, mode="laser")
    with pytest.raises(ValueError, match="leg"):
        measure(geometry, pose.motors, pose.lengths, mode="paper", reference="d")
    with pytest.raises(NoIntersection, match="Eq \\(5\\)"):
        measure(geometry, pose.motors, [0.2, 0.425, 0.425], mode="paper")
    m = measure(geometry, np.stack([pose.motors] * 2), [[0.2, 0.425, 0.425], pose.lengths],
                mode="paper", strict=False)
    assert m.ok.tolist() == [False, True] and np.isnan(m.tip[0]).all()


def test_gain_is_the_spectral_norm_of_d_tip_d_lengths(geometry, rng):
    """measure's gain is the SVD 2-norm of d tip / d lengths, encoder mode (trilateration's
    Jacobian) and fused (its sensitivity to the lengths), to the bit."""
    from errors import InputModel, reading_model
    from kinematics import fuse, trilateration_jacobians

    pose = forward(geometry, random_motors(geometry, rng, 300))
    enc = measure(geometry, pose.motors, pose.lengths, mode="encoder")
    d_dl, _ = trilateration_jacobians(enc.tip, enc.pivots, enc.lengths)
    np.testing.assert_array_equal(enc.gain, np.linalg.norm(d_dl, ord=2, axis=(-2, -1)))
    cov = reading_model(InputModel.from_table(geometry, "actual")).weights(geometry)
    fus = measure(geometry, pose.motors, pose.lengths, mode="fused", covariance=cov)
    ref = np.linalg.norm(fuse(geometry, pose.motors, pose.lengths, cov).sensitivity[..., 3:], ord=2, axis=(-2, -1))
    np.testing.assert_array_equal(fus.gain, ref)


def test_inv3_of_a_few_matrices_on_floats_is_numpys_to_the_bit(rng):
    """kinematics.linalg.inv3 of up to _SCALAR_INV real matrices (Python floats) against the numpy
    adjugate it replaces there, bit for bit: scales from 1e-8 to 1e8, one matrix or a few, singular
    ones (numpy's inf/NaN) and NaN entries; complex input stays on numpy (complex-step safe)."""
    from kinematics import linalg

    def reference(m):
        adj, det = linalg._cof(np.asarray(m))
        with np.errstate(divide="ignore", invalid="ignore"):
            return adj / det[..., None, None]

    cases = []
    for k in range(3000):
        n = int(rng.integers(1, linalg._SCALAR_INV + 1))
        m = rng.standard_normal((n, 3, 3) if k % 3 else (3, 3)) * 10.0 ** rng.uniform(-8, 8)
        if k % 17 == 0:
            m[..., 2, :] = 2.0 * m[..., 1, :]  # singular
        if k % 29 == 0:
            m[..., 0, 1] = np.nan
        cases.append(m)
    cases.append(np.zeros((2, 3, 3)))
    for m in cases:
        got = linalg.inv3(m)
        assert got.shape == m.shape and got.dtype == np.float64
        np.testing.assert_array_equal(got, reference(m))
    z = rng.standard_normal((2, 3, 3)) + 1e-30j
    assert np.iscomplexobj(linalg.inv3(z)) and np.allclose(linalg.inv3(z) @ z, np.eye(3))
