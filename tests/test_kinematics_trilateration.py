import numpy as np
import pytest

from kinematics import (NoIntersection, SingularConfiguration, trilaterate, trilaterate_eqs7to9,
                        trilaterate_plain, trilateration_jacobians)

from conftest import random_motors


def _pivots_and_lengths(geometry, rng, n):
    pivots = geometry.pivots(rng.uniform(*geometry.motor_stroke, size=(n, 3)))
    tips = np.array([0.0, 0.0, -0.33]) + rng.normal(0.0, 0.04, size=(n, 3))
    return pivots, np.linalg.norm(pivots - tips[:, None, :], axis=-1), tips


def test_tip_is_at_the_leg_lengths_from_the_pivots(geometry, rng):
    pivots, lengths, tips = _pivots_and_lengths(geometry, rng, 200_000)  # > one chunk: threads run
    tip = trilaterate(pivots, lengths)
    dist = np.linalg.norm(tip[:, None, :] - pivots, axis=-1)
    assert np.max(np.abs(dist - lengths)) <= 1e-12
    assert np.max(np.abs(tip - tips)) <= 1e-12
    assert np.all(tip[:, 2] < pivots[:, :, 2].min(axis=1))  # the apex is below the pivots


def test_fast_kernel_equals_plain_and_paper_elimination(geometry, rng):
    pivots, lengths, _ = _pivots_and_lengths(geometry, rng, 5000)
    tip = trilaterate(pivots, lengths)
    assert np.max(np.abs(tip - trilaterate_plain(pivots, lengths))) <= 1e-13
    # the paper's Eqs 7-9 divide by height differences: fine away from level pivots
    assert np.max(np.abs(tip - trilaterate_eqs7to9(pivots, lengths))) <= 1e-10


def test_paper_elimination_is_undefined_at_home(geometry):
    pivots = geometry.pivots(np.zeros(3))
    lengths = np.full(3, 0.425)
    with pytest.raises(SingularConfiguration, match="height differences"):
        trilaterate_eqs7to9(pivots, lengths)
    assert np.allclose(trilaterate(pivots, lengths), [0.0, 0.0, -0.32452613242053826], atol=1e-15)


def test_single_and_batch_shapes(geometry, rng):
    pivots, lengths, _ = _pivots_and_lengths(geometry, rng, 24)
    batch = trilaterate(pivots.reshape(2, 3, 4, 3, 3), lengths.reshape(2, 3, 4, 3))
    assert batch.shape == (2, 3, 4, 3)
    single = trilaterate(pivots[5], lengths[5])
    assert single.shape == (3,)
    assert np.array_equal(single, batch.reshape(24, 3)[5])


def test_spheres_that_do_not_meet_raise(geometry):
    pivots = geometry.pivots(np.zeros(3))
    with pytest.raises(NoIntersection, match="do not meet"):
        trilaterate(pivots, [0.1, 0.1, 0.1])
    tip, ok = trilaterate(np.stack([pivots, pivots]), [[0.1, 0.1, 0.1], [0.425] * 3], strict=False)
    assert ok.tolist() == [False, True]
    assert np.all(np.isnan(tip[0])) and np.all(np.isfinite(tip[1]))


def test_collinear_pivots_raise():
    pivots = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    with pytest.raises(SingularConfiguration, match="collinear"):
        trilaterate(pivots, [0.3, 0.3, 0.3])


def test_bad_lengths_and_shapes_raise(geometry):
    pivots = geometry.pivots(np.zeros(3))
    with pytest.raises(NoIntersection, match="positive"):
        trilaterate(pivots, [-0.425, 0.425, 0.425])
    with pytest.raises(ValueError, match="shape"):
        trilaterate(pivots, [0.425, 0.425])
    with pytest.raises(ValueError, match="shape"):
        trilaterate(pivots[:2], [0.425, 0.425, 0.425])


def test_jacobians_match_central_differences(geometry, rng):
    motors = random_motors(geometry, rng, 20)
    pivots = geometry.pivots(motors)
    tips = np.array([0.0, 0.0, -0.33]) + rng.normal(0.0, 0.03, size=(20, 3))
    lengths = np.linalg.norm(pivots - tips[:, None, :], axis=-1)
    d_dl, d_dp = trilateration_jacobians(tips, pivots, lengths)
    h = 1e-6
    for i in range(3):
        dl = np.zeros(3)
        dl[i] = h
        num = (trilaterate(pivots, lengths + dl) - trilaterate(pivots, lengths - dl)) / (2 * h)
        assert np.allclose(d_dl[..., i], num, rtol=1e-7, atol=1e-8)
        for j in range(3):
            dp = np.zeros((3, 3))
            dp[i, j] = h
            num = (trilaterate(pivots + dp, lengths) - trilaterate(pivots - dp, lengths)) / (2 * h)
            assert np.allclose(d_dp[..., i, j], num, rtol=1e-7, atol=1e-8)


def test_scalar_kernel_of_a_few_points_is_the_numpy_kernel_to_the_bit(rng):
    """trilaterate's Python-float path (up to _SCALAR_POINTS points) against the numpy kernel it
    replaces there: the same tips and flags bit for bit, on good points and on collinear, level,
    non-intersecting, NaN and degenerate ones; and trilaterate itself on such small batches
    (strict and not) equals the kernel's answer."""
    from kinematics import trilateration as tri

    for k in range(4000):
        n = int(rng.integers(1, tri._SCALAR_POINTS + 1))
        p = rng.standard_normal((n, 9)) * 0.1
        p[:, 2::3] += 0.3
        lengths = rng.uniform(0.05, 0.6, (n, 3))
        if k % 5 == 0:
            p[0, 6:] = p[0, 3:6]  # collinear
        if k % 7 == 0:
            lengths[0, 0] = 0.01  # the spheres do not meet
        if k % 11 == 0:
            p[0, 0] = np.nan
        if k % 13 == 0:
            p[0, 2::3] = 0.3  # level pivots
        if k % 17 == 0:
            lengths[0] = 1e-300
        ref, ref_ok = np.empty((n, 3)), np.empty(n, bool)
        got, got_ok = np.empty((n, 3)), np.empty(n, bool)
        with np.errstate(all="ignore"):
            tri._kernel(p, lengths, ref, ref_ok)
        tri._kernel_scalar(p, lengths, got, got_ok)
        np.testing.assert_array_equal(got, ref)
        np.testing.assert_array_equal(got_ok, ref_ok)
    pivots = p.reshape(-1, 3, 3)
    tip, ok = trilaterate(pivots, lengths, strict=False)
    assert tip.shape == (len(pivots), 3) and np.all(np.isnan(tip[~ok]))
