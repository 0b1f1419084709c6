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


def test_spectral_norm_closed_form_equals_the_svd(geometry, rng):
    """kinematics.linalg.norm2_3 (the gain's 2-norm) against LAPACK's SVD: random matrices, the
    gains of every mode on random configurations, and matrices with coincident, vanishing or
    widely spread singular values (deflation and the LAPACK fallback), to a few eps (random) and to
    its bound, eps / (2 sqrt(DEGENERATE)) + 2 eps < 200 eps, everywhere; zero matrices 0, tiny and huge
    ones through the SVD, NaN ones NaN."""
    from kinematics.linalg import norm2_3

    a = rng.standard_normal((5000, 3, 3)) * rng.uniform(1e-3, 1e3, (5000, 1, 1))
    q = np.linalg.qr(rng.standard_normal((300, 3, 3)))[0]
    special = [(q * np.array(s, float)) @ np.swapaxes(q[::-1], -1, -2)
               for s in ([1, 1, 1], [2, 2, 1], [3, 1, 1], [2, 0, 0], [2, 1, 0], [1e8, 1, 1e-8], [1, 1 + 1e-9, 0.5])]
    pose = forward(geometry, random_motors(geometry, rng, 500))
    gains = []
    for mode in ("encoder", "paper"):
        m = measure(geometry, pose.motors, pose.lengths, mode=mode, strict=False)
        gains.append(m.gain[np.isfinite(m.gain)])
    eps = np.finfo(float).eps
    ref = np.linalg.norm(a, ord=2, axis=(-2, -1))
    assert np.max(np.abs(norm2_3(a) - ref) / ref) <= 16 * eps
    for x in special:
        ref = np.linalg.norm(x, ord=2, axis=(-2, -1))
        assert np.max(np.abs(norm2_3(x) - ref) / ref) <= 200 * eps
    assert np.all(gains[0] > 1) and np.all(gains[1] >= gains[0].min())
    mixed = np.concatenate([a[:40], np.stack([np.diag([1e-200, 1e-201, 0.0]), np.full((3, 3), 1e200),
                                              np.zeros((3, 3)), np.full((3, 3), np.nan)])])
    got = norm2_3(mixed)
    np.testing.assert_allclose(got[:42], np.linalg.norm(mixed[:42], ord=2, axis=(-2, -1)), rtol=16 * eps, atol=0)
    assert got[40] == 1e-200 and got[42] == 0 and np.isnan(got[43])
    few = a[:5]  # small batches: the SVD itself
    np.testing.assert_array_equal(norm2_3(few), np.linalg.norm(few, ord=2, axis=(-2, -1)))
    assert norm2_3(np.zeros((0, 3, 3))).shape == (0,) and norm2_3(np.eye(3)).shape == ()
    assert np.isnan(norm2_3(np.full((3, 3), np.nan)))


def test_gain_is_the_spectral_norm_of_d_tip_d_lengths(geometry, rng):
    """measure's gain against the SVD 2-norm of d tip / d lengths, encoder mode (trilateration's
    Jacobian) and fused (its sensitivity to the lengths), to the closed form's bound (< 200 eps)."""
    from errors import InputModel, reading_model
    from kinematics import fuse, trilateration_jacobians

    pose = forward(geometry, random_motors(geometry, rng, 300))
    enc = measure(geometry, pose.motors, pose.lengths, mode="encoder")
    d_dl, _ = trilateration_jacobians(enc.tip, enc.pivots, enc.lengths)
    ref = np.linalg.norm(d_dl, ord=2, axis=(-2, -1))
    assert np.max(np.abs(enc.gain - ref) / ref) <= 200 * np.finfo(float).eps
    cov = reading_model(InputModel.from_table(geometry, "actual")).weights(geometry)
    fus = measure(geometry, pose.motors, pose.lengths, mode="fused", covariance=cov)
    ref = np.linalg.norm(fuse(geometry, pose.motors, pose.lengths, cov).sensitivity[..., 3:], ord=2, axis=(-2, -1))
    assert np.max(np.abs(fus.gain - ref) / ref) <= 200 * np.finfo(float).eps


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
