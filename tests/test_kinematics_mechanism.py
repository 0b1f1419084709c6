import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinematics import (InputError, OutOfWorkspace, forward, home_pose, inverse, motor_jacobian,
                        singular_margin)

from conftest import random_motors


def test_home(geometry):
    pose = home_pose(geometry)
    assert np.allclose(pose.tip, [0.0, 0.0, -0.32452613242053826], atol=1e-15)
    assert np.allclose(pose.lengths, 0.425, atol=1e-15)
    assert np.allclose(pose.rotation, np.eye(3), atol=1e-15)
    # the nominal numbers of DESIGN §3: R = 274.4226 mm
    assert np.allclose(np.hypot(*geometry.pivot_home[:, :2].T), 0.2744226473455995, atol=1e-15)


def test_forward_is_exact(geometry, rng):
    pose = forward(geometry, random_motors(geometry, rng, 2000))
    u = (pose.pivots - pose.tip[:, None, :]) / pose.lengths[..., None]
    for (i, j), theta in zip(((0, 1), (1, 2), (2, 0)), geometry.leg_angles):
        ang = np.arccos(np.clip(np.sum(u[:, i] * u[:, j], -1), -1, 1))
        assert np.max(np.abs(ang - np.radians(68.0))) <= 1e-10
        assert theta == pytest.approx(np.radians(68.0), abs=0)
    dist = np.linalg.norm(pose.pivots - pose.tip[:, None, :], axis=-1)
    assert np.max(np.abs(dist - pose.lengths)) <= 1e-12
    # the rotation is a proper rotation and maps the body legs onto the world legs
    r = pose.rotation
    assert np.max(np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3))) <= 1e-12
    assert np.allclose(np.linalg.det(r), 1.0, atol=1e-12)
    assert np.max(np.abs(np.einsum("nij,lj->nli", r, geometry.leg_directions) - u)) <= 1e-12


def test_round_trips(geometry, rng):
    motors = random_motors(geometry, rng, 3000)
    pose = forward(geometry, motors)
    back = inverse(geometry, pose.tip)
    assert np.max(np.abs(back - motors)) <= 1e-12
    assert np.max(np.abs(forward(geometry, back).tip - pose.tip)) <= 1e-12


@settings(max_examples=60, deadline=None)
@given(st.tuples(*[st.floats(-0.05, 0.05)] * 2), st.floats(-0.05, 0.05))
def test_forward_of_inverse_is_identity(geometry, xy, dz):
    tip = home_pose(geometry).tip + np.array([xy[0], xy[1], dz])
    assert np.max(np.abs(forward(geometry, inverse(geometry, tip)).tip - tip)) <= 1e-12


def test_batch_shapes(geometry, rng):
    motors = random_motors(geometry, rng, 12).reshape(3, 4, 3)
    pose = forward(geometry, motors)
    assert pose.tip.shape == (3, 4, 3) and pose.pivots.shape == (3, 4, 3, 3)
    assert pose.lengths.shape == (3, 4, 3) and pose.rotation.shape == (3, 4, 3, 3)
    assert pose.ok.shape == (3, 4)
    single = forward(geometry, motors[1, 2])
    assert single.tip.shape == (3,)
    assert np.array_equal(single.tip, pose.tip[1, 2])
    assert inverse(geometry, pose.tip).shape == (3, 4, 3)
    assert inverse(geometry, single.tip).shape == (3,)


def test_motor_jacobian_matches_central_differences(geometry, rng):
    motors = random_motors(geometry, rng, 10)
    jac = motor_jacobian(geometry, forward(geometry, motors))
    h = 1e-6
    for i in range(3):
        dz = np.zeros(3)
        dz[i] = h
        num = (forward(geometry, motors + dz).tip - forward(geometry, motors - dz).tip) / (2 * h)
        assert np.allclose(jac[..., i], num, rtol=1e-7, atol=1e-9)


def test_singular_surface_lies_beyond_the_joint_tilt_limit(geometry, rng):
    z = rng.uniform(*geometry.motor_stroke, size=(50_000, 3))
    pose = forward(geometry, z, strict=False, check_limits=False)
    margin = singular_margin(geometry, pose)
    within = pose.tilt.max(-1) <= geometry.joint_tilt_max
    assert np.all(margin[within] > 0.05)
    assert np.any(margin[~within] < 0)  # the fold exists: the tilt limit is what keeps it out


def test_limits_raise_with_their_name(geometry):
    with pytest.raises(OutOfWorkspace, match="motor_stroke") as info:
        forward(geometry, [0.2, 0.0, 0.0])
    assert info.value.limit == "motor_stroke"
    with pytest.raises(OutOfWorkspace, match="unreachable"):
        inverse(geometry, [0.4, 0.0, 0.0])
    with pytest.raises(OutOfWorkspace, match="motor_stroke"):
        inverse(geometry, [0.0, 0.0, -0.12])  # every motor 204.5 mm up
    with pytest.raises(OutOfWorkspace, match="joint_tilt"):
        forward(geometry, [0.15, -0.15, 0.0])
    with pytest.raises(ValueError, match="shape"):
        forward(geometry, [0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        inverse(geometry, [0.0, np.nan, -0.3])


def test_non_strict_marks_unreachable(geometry):
    z, ok = inverse(geometry, [[0.4, 0.0, 0.0], [0.0, 0.0, -0.33]], strict=False)
    assert ok.tolist() == [False, True]
    assert np.all(np.isnan(z[0]))


def test_one_point_inverse_is_the_batched_one_to_the_bit(geometry, rng):
    """inverse() of a single tip runs plain-Python arithmetic (kinematics.mechanism._inverse_1);
    it must give the batched path's bits, from home, from near and far starts, and unreachable."""
    from kinematics import mechanism

    z = random_motors(geometry, rng, 60)
    tips = forward(geometry, z).tip
    starts = [np.zeros(3), None, None]
    cases = [(x, s if s is not None else z[k] + rng.normal(0, 10.0 ** -rng.integers(2, 9), 3))
             for k, x in enumerate(tips) for s in starts]
    cases.append((np.array([0.0, 0.0, 5.0]), np.zeros(3)))  # far outside: no configuration
    for x, s in cases:
        ref_z, ref_err = mechanism._inverse_batch(geometry, x[None], np.array(s, float)[None].copy())
        ref_ok = bool(ref_err[0] <= 1e-12)
        z1, ok1 = inverse(geometry, x, initial=s, strict=False)
        assert bool(ok1) == ref_ok and np.array_equal(z1, ref_z[0] if ref_ok else np.full(3, np.nan), equal_nan=True)
        one_z, one_err = mechanism._inverse_1(geometry, x.tolist(), list(map(float, s)))  # the fast path itself
        assert np.array_equal(np.array(one_z), ref_z[0], equal_nan=True) and one_err == ref_err[0]
    with pytest.raises(OutOfWorkspace):
        inverse(geometry, np.array([0.0, 0.0, 5.0]))


def test_forward_of_a_few_points_is_the_batched_one_to_the_bit(geometry, rng):
    """forward() of one point runs plain-Python arithmetic; every field must be the batched
    code's, inside and far outside the workspace (and batches stay batched)."""
    from kinematics import mechanism

    def batched(z):
        pivots = geometry.pivots(z)
        lengths, ok = mechanism._solve_lengths(pivots, mechanism._pair_cos(geometry))
        tip, u, rotation, ok = mechanism._assemble(geometry, z, pivots, lengths, ok)
        return dict(tip=tip, pivots=pivots, lengths=lengths, rotation=rotation, ok=ok,
                    tilt=mechanism._tilt(u, mechanism.home_leg_directions(geometry)))

    z = np.concatenate([random_motors(geometry, rng, 40), rng.uniform(-3, 3, size=(40, 3))])
    rng.shuffle(z)
    for k in range(0, len(z), 4):
        for part in (z[k:k + 4], z[k:k + 1], z[k]):
            fast, ref = forward(geometry, part, strict=False), batched(part)
            for f, v in ref.items():
                assert np.array_equal(getattr(fast, f), v, equal_nan=True), f


def test_forward_groups_and_inverse_each_are_the_one_call_paths_to_the_bit(geometry, rng):
    """forward_groups: each group of rows bit for bit one forward() call of those rows (rows alone:
    the one-point path; pairs: a two-row batch, whose law-of-cosines Newton runs until both have
    converged and whose solve sums in the batch's order, different from a single row's now and
    then; a far row without a solution). inverse_each: each row bit for bit a one-point inverse()
    from its start, also when started from the pose it returned."""
    from kinematics.mechanism import forward_groups, inverse_each

    n = 400
    za = random_motors(geometry, rng, n)
    zb = za + rng.normal(0, 1e-3, (n, 3)) * rng.choice([1.0, 1e-4, 0.0], size=(n, 1))  # near, very near, equal
    pairs = np.stack([za, zb], axis=1).reshape(-1, 3)
    pairs[-1] = [0.2, 0.0, 0.0]  # no solution
    got = forward_groups(geometry, pairs, np.repeat(np.arange(n), 2))
    alone = forward_groups(geometry, za)
    for k in range(n):
        ref = forward(geometry, pairs[2 * k:2 * k + 2], strict=False, check_limits=False)
        one = forward(geometry, za[k], strict=False, check_limits=False)
        for f, a, b in zip(("tip", "pivots", "lengths", "rotation", "ok"), got, alone):
            assert np.array_equal(a[2 * k:2 * k + 2], getattr(ref, f), equal_nan=True), (k, f)
            assert np.array_equal(b[k], getattr(one, f), equal_nan=True), (k, f)
    tips = forward(geometry, za[:60]).tip
    starts = za[:60] + rng.normal(0, 1e-3, (60, 3))
    z, err, pose = inverse_each(geometry, tips, starts)
    z2, err2, _ = inverse_each(geometry, tips + 1e-5, z, pose)  # the next step, from the pose returned
    for k in range(60):
        assert np.array_equal(z[k], inverse(geometry, tips[k], initial=starts[k], check_limits=False))
        assert np.array_equal(z2[k], inverse(geometry, tips[k] + 1e-5, initial=z[k], check_limits=False))
    assert np.all(err <= 1e-12) and np.all(err2 <= 1e-12)
    far = np.array([[3.0, 0.0, -0.3]])  # no configuration: as the one-point call says
    fz, far_err, _ = inverse_each(geometry, far, np.zeros((1, 3)))
    one_z, one_ok = inverse(geometry, far[0], strict=False)
    assert not one_ok and not far_err[0] <= 1e-12
    with pytest.raises(InputError, match="one start per tip"):
        inverse_each(geometry, tips, starts[:-1])
    with pytest.raises(InputError, match="start poses"):
        inverse_each(geometry, tips[:5], z[:5], pose)


def test_a_start_shared_by_every_row_is_the_full_forward_to_the_bit(geometry, rng, monkeypatch):
    """inverse() computes the forward of a start that every row shares (home, or one ``initial``) on
    a few rows and broadcasts it; the motors and the error are those of the forward on every row
    (the reference, _SHARED_START out of reach), for a trajectory-like block from one start, random
    tips from home and a batch just above the threshold; distinct starts take the reference."""
    import kinematics.mechanism as mech

    tips = forward(geometry, random_motors(geometry, rng, 600)).tip
    line = tips[0] + np.linspace(0.0, 1.0, 400)[:, None] * (tips[1] - tips[0])
    cases = [(tips, None), (line, line[0] * 0 + inverse(geometry, tips[0])), (tips[:17], None),
             (tips[:40], inverse(geometry, tips[:40]) + 1e-4)]  # the last: distinct starts
    calls = []
    real = mech._damped_newton
    monkeypatch.setattr(mech, "_damped_newton", lambda g, xf, z, start, rows: (
        calls.append(np.ndim(start[0]) and start[0].strides[0] == 0), real(g, xf, z, start, rows))[1])
    for x, init in cases:
        monkeypatch.setattr(mech, "_SHARED_START", 16)
        fast = inverse(geometry, x, initial=init, strict=False)
        monkeypatch.setattr(mech, "_SHARED_START", 10 ** 9)
        ref = inverse(geometry, x, initial=init, strict=False)
        np.testing.assert_array_equal(fast[0], ref[0])
        np.testing.assert_array_equal(fast[1], ref[1])
    assert calls == [True, False, True, False, True, False, False, False]  # broadcast only where shared
