"""kinematics.fuse: the fused estimate (exact on consistent readings, statistics, degenerate input)."""

import numpy as np
import pytest
from scipy import stats

from kinematics import (READINGS, InputError, InvalidReadings, SingularConfiguration, TetracmmError, Unobservable,
                        forward, frame_tip, fuse, home_pose, measure, random_configurations)

# encoders 1 um, lasers 10 um, correlated a little: a generic reading covariance
_SIG = np.array([1e-6, 1e-6, 1e-6, 1e-5, 1e-5, 1e-5])
_R = 0.3 * np.ones((6, 6)) + 0.7 * np.eye(6)
COV = _SIG[:, None] * _R * _SIG[None, :]


@pytest.fixture(scope="module")
def poses(geometry):
    return forward(geometry, random_configurations(geometry, np.random.default_rng(13), 1000))


def _random_spd(rng, n):
    a = rng.normal(size=(n, 6, 6)) * _SIG[:, None]
    return a @ np.swapaxes(a, -1, -2) + np.diag(_SIG ** 2) * 1e-3


def test_exact_on_consistent_readings(geometry, poses, rng):
    for cov in (COV, _random_spd(rng, len(poses.tip))):
        est = fuse(geometry, poses.motors, poses.lengths, cov)
        assert np.all(est.ok)
        assert np.max(np.abs(est.tip - poses.tip)) <= 1e-12
        assert np.max(np.abs(est.motors - poses.motors)) <= 1e-12
        assert np.max(est.chi2) <= 1e-12
        assert np.all(est.dof == 3)


def test_callable_covariance_and_batch_shape(geometry, poses):
    calls = []

    def cov(motors):
        calls.append(motors.shape)
        return np.broadcast_to(COV, motors.shape[:-1] + (6, 6))

    z, l = poses.motors[:600].reshape(2, 300, 3), poses.lengths[:600].reshape(2, 300, 3)
    est = fuse(geometry, z, l, cov)
    assert est.tip.shape == (2, 300, 3) and est.covariance.shape == (2, 300, 3, 3)
    assert calls == [(600, 3), (600, 3)]  # at the start and at the converged state
    flat = fuse(geometry, poses.motors[:600], poses.lengths[:600], COV)
    np.testing.assert_allclose(est.tip.reshape(-1, 3), flat.tip, rtol=0, atol=1e-15)
    one = fuse(geometry, poses.motors[7], poses.lengths[7], COV)
    assert one.tip.shape == (3,) and one.chi2.shape == ()
    np.testing.assert_allclose(one.tip, flat.tip[7], rtol=0, atol=1e-15)


def test_mechanism_mode_is_forward(geometry, poses):
    m = measure(geometry, poses.motors, np.full_like(poses.lengths, np.nan), mode="mechanism")
    assert np.max(np.abs(m.tip - poses.tip)) <= 1e-15
    tip, l, ok = frame_tip(poses.pivots, geometry.leg_angles)
    assert np.all(ok) and np.max(np.abs(l - poses.lengths)) <= 1e-15
    f = measure(geometry, poses.motors, poses.lengths, mode="fused", covariance=COV)
    assert np.max(np.abs(f.tip - poses.tip)) <= 1e-12 and np.all(f.gain > 0)


def test_linear_gaussian_statistics(geometry, poses, rng):
    """Readings with Gaussian errors of covariance C: the tip's Mahalanobis distance under the
    returned covariance has mean 3, chi^2 is chi^2(3), and chi^2 = r^T C_r^+ r."""
    n = len(poses.tip)
    noise = rng.multivariate_normal(np.zeros(6), COV, size=n)
    est = fuse(geometry, poses.motors + noise[:, :3], poses.lengths + noise[:, 3:], COV)
    err = est.tip - poses.tip
    d2 = np.einsum("ni,nij,nj->n", err, np.linalg.inv(est.covariance), err)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], 3 * n) / n  # sums of n chi^2(3): 99.9 % interval
    assert lo <= d2.sum() / n <= hi
    assert lo <= est.chi2.sum() / n <= hi
    pinv = np.linalg.pinv(est.residual_covariance[:20], rcond=1e-9, hermitian=True)
    alt = np.einsum("ni,nij,nj->n", est.residual[:20], pinv, est.residual[:20])
    np.testing.assert_allclose(alt, est.chi2[:20], rtol=1e-6)
    ev = np.linalg.eigvalsh(est.residual_covariance[:20])
    assert np.all(np.sum(ev > 1e-9 * ev[:, -1:], axis=-1) == 3)  # rank 6 - 3
    # the sensitivity is d tip / d readings: the linear prediction of the error
    pred = np.einsum("nij,nj->ni", est.sensitivity, noise)
    assert np.max(np.abs(err - pred)) <= 1e-3 * np.max(np.abs(err))


def test_missing_laser(geometry, poses):
    full = fuse(geometry, poses.motors, poses.lengths, COV)
    l = poses.lengths.copy()
    l[:, 1] = np.nan
    est = fuse(geometry, poses.motors, l, COV)
    assert np.all(est.dof == 2) and np.all(~est.used[:, 4]) and np.all(np.isnan(est.residual[:, 4]))
    assert np.max(np.abs(est.tip - poses.tip)) <= 1e-12
    gap = np.linalg.eigvalsh(est.covariance - full.covariance)[:, 0]  # larger covariance (PSD order)
    assert np.all(gap >= -1e-9 * np.trace(full.covariance, axis1=1, axis2=2))
    off = fuse(geometry, poses.motors, poses.lengths, COV, use=[True] * 4 + [False, True])
    np.testing.assert_allclose(off.tip, est.tip, rtol=0, atol=1e-15)
    none = fuse(geometry, poses.motors, np.full_like(l, np.nan), COV)  # encoders only: the mechanism
    assert np.all(none.dof == 0) and np.max(np.abs(none.tip - poses.tip)) <= 1e-12
    assert np.all(np.trace(none.covariance, axis1=1, axis2=2) >= np.trace(est.covariance, axis1=1, axis2=2))


def test_missing_encoder(geometry, poses):
    full = fuse(geometry, poses.motors, poses.lengths, COV)
    z = poses.motors.copy()
    z[:, 0] = np.nan
    est = fuse(geometry, z, poses.lengths, COV, strict=False)
    # the two roots of Eq 5 for z_a: where motors b and c are nearly level both fit (ambiguous)
    level = np.abs(poses.motors[:, 1] - poses.motors[:, 2]) < 2e-3
    assert np.all(est.ok[~level]) and est.ok.mean() > 0.97
    assert np.max(np.abs(est.tip[est.ok] - poses.tip[est.ok])) <= 1e-12
    assert np.all(est.dof[est.ok] == 2)
    assert np.all(est.covariance[est.ok][:, np.arange(3), np.arange(3)]
                  >= full.covariance[est.ok][:, np.arange(3), np.arange(3)] * (1 - 1e-9))
    assert np.all(np.isnan(est.tip[~est.ok]))
    init = fuse(geometry, z, poses.lengths, COV, initial=poses.motors + 1e-3)  # a coarse start decides
    assert np.max(np.abs(init.tip - poses.tip)) <= 1e-12


def test_one_encoder_is_ambiguous_without_a_start(geometry, poses):
    z = poses.motors[:50].copy()
    z[:, [0, 2]] = np.nan
    with pytest.raises(Unobservable, match="more than one state fits") as info:
        fuse(geometry, z, poses.lengths[:50], COV)
    assert info.value.readings == ("z_b", "l_a", "l_b", "l_c")
    est = fuse(geometry, z, poses.lengths[:50], COV, initial=poses.motors[:50] + 2e-3)
    assert np.max(np.abs(est.tip - poses.tip[:50])) <= 1e-12 and np.all(est.dof == 1)


@pytest.mark.parametrize("missing, match", [
    ([0, 1, 2], "no encoder"),
    ([0, 3], "lengths needed to compute them are missing"),
])
def test_unobservable(geometry, poses, missing, match):
    y = np.concatenate([poses.motors[:5], poses.lengths[:5]], axis=-1)
    y[:, missing] = np.nan
    with pytest.raises(Unobservable, match=match):
        fuse(geometry, y[:, :3], y[:, 3:], COV)
    est = fuse(geometry, y[:, :3], y[:, 3:], COV, strict=False)
    assert not np.any(est.ok) and np.all(np.isnan(est.tip))


def test_rank_deficient_at_home_with_one_encoder(geometry):
    """Level pivots: the lengths do not see the other heights to first order (Eq 5's double root)."""
    home = home_pose(geometry)
    z = np.array([np.nan, 0.0, np.nan])
    with pytest.raises(Unobservable, match="rank-deficient"):
        fuse(geometry, z, home.lengths, COV, initial=[1e-3, 0.0, -1e-3])
    assert issubclass(Unobservable, TetracmmError)


def test_complex_step_through_the_estimator(geometry, poses):
    h = 1e-30
    dl = np.zeros(3, complex)
    dl[1] = 1j * h
    est = fuse(geometry, poses.motors[:20].astype(complex), poses.lengths[:20] + dl, COV)
    real = fuse(geometry, poses.motors[:20], poses.lengths[:20], COV)
    np.testing.assert_allclose(est.tip.imag / h, real.sensitivity[:, :, 4], rtol=1e-9, atol=1e-12)
    with pytest.raises(InvalidReadings, match="complex readings need all three encoders"):
        fuse(geometry, np.array([np.nan, 0, 0], complex), poses.lengths[0], COV)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(encoders=np.zeros(2)), InvalidReadings, r"encoders must have shape \(\.\.\., 3\)"),
    (dict(encoders=[np.inf, 0, 0]), InvalidReadings, "NaN marks a missing reading"),
    (dict(lengths=[-0.4, 0.4, 0.4]), InvalidReadings, "leg lengths must be positive"),
    (dict(covariance=np.eye(5)), InvalidReadings, r"covariance must have shape \(\.\.\., 6, 6\)"),
    (dict(covariance=np.triu(np.ones((6, 6)))), InvalidReadings, "must be symmetric"),
    (dict(covariance=-np.eye(6)), InvalidReadings, "not positive definite"),
    (dict(covariance=np.full((6, 6), np.nan)), InvalidReadings, "must be finite"),
    (dict(covariance=lambda z: np.eye(6)), InvalidReadings, "must return finite"),
    (dict(initial=[np.nan, 0, 0]), InvalidReadings, "initial must be finite"),
    (dict(leg_angles=[1.0, 1.0]), InvalidReadings, "leg_angles must be"),
])
def test_bad_input_raises(geometry, kwargs, exc, match):
    home = home_pose(geometry)
    args = dict(encoders=home.motors, lengths=home.lengths, covariance=COV)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        fuse(geometry, args.pop("encoders"), args.pop("lengths"), args.pop("covariance"), **args)


def test_fused_measure_needs_a_covariance(geometry):
    home = home_pose(geometry)
    with pytest.raises(InvalidReadings, match="needs the readings' covariance"):
        measure(geometry, home.motors, home.lengths, mode="fused")
    assert READINGS == ("z_a", "z_b", "z_c", "l_a", "l_b", "l_c")
    assert issubclass(SingularConfiguration, TetracmmError)


def test_named_statistics_are_those_of_all_to_the_bit(geometry, poses, rng):
    """fuse(..., statistics=names) forms only those (the others None), each bit for bit as with
    statistics=True (noisy readings, a missing reading and an unobservable point mixed in); an
    unknown name is bad input, raised before any work."""
    from kinematics.fusion import STATISTICS

    enc = poses.motors[:200] + rng.normal(0, 1e-6, (200, 3))
    lns = poses.lengths[:200] + rng.normal(0, 1e-5, (200, 3))
    enc[3, 1] = np.nan
    enc[7] = np.nan  # no encoder: not ok
    full = fuse(geometry, enc, lns, COV, strict=False)
    for names in (("sensitivity",), ("chi2", "residual"), ("residual_covariance",), STATISTICS, ()):
        part = fuse(geometry, enc, lns, COV, strict=False, statistics=names)
        for k in STATISTICS:
            if k in names:
                np.testing.assert_array_equal(getattr(part, k), getattr(full, k))
            else:
                assert getattr(part, k) is None
        np.testing.assert_array_equal(part.tip, full.tip)
    assert fuse(geometry, enc, lns, COV, strict=False, statistics="chi2").sensitivity is None
    with pytest.raises(InputError, match="statistics"):
        fuse(geometry, enc, lns, COV, statistics=("sensitivity", "gain"))
    with pytest.raises(InputError, match="statistics"):
        fuse(geometry, enc, lns, COV, statistics=2.5)  # neither a truth value nor names
    for truth, expect in ((np.True_, True), (1, True), (0, False), (None, False)):  # truth values, as before
        got = fuse(geometry, enc, lns, COV, strict=False, statistics=truth)
        assert (got.chi2 is not None) == expect
