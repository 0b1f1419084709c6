"""Backlash in the reversal study: the twin's carriages in their gaps (joints ``backlash_i``, the
machine file's ``[dynamics.backlash]``) against ``errors.backlash_reversal``, with and without
the drives' weight (point 0; each reversal two ~1 s runs)."""

import numpy as np
import pytest

import kinematics as kin
from errors import backlash_reversal, servo_friction_reversal
from sim import ModelSettings, Perturbation, VirtualMachine, inject, reversal, static_load

G = kin.load_geometry()
GAP = G.dynamics.backlash_gap
P = kin.measuring_points(G)[0]
POSE = kin.forward(G, kin.inverse(G, P))


def _machines(gravity):
    s = ModelSettings.from_geometry(G, gravity=gravity)
    plain = VirtualMachine(G, settings=s)
    gapped = VirtualMachine(G, Perturbation.of(*(inject("em", leg, gap=GAP) for leg in "abc")), settings=s)
    plain.reset()
    plain.measure(POSE.motors, random=False, approach=1)
    return s, plain, gapped, static_load(plain)


def _closed_form(s, tau, axis, gap=GAP):
    e = np.eye(3)[axis]
    friction = servo_friction_reversal(G, POSE, e, s.runner_frictionloss, s.motor_kp,
                                       joint_coulomb=s.frame_frictionloss)
    return friction, backlash_reversal(G, POSE, e, gap, tau, s.runner_frictionloss, joint_coulomb=s.frame_frictionloss)


def test_under_gravity_the_gap_adds_nothing():
    """Each motor lifts its carriage (~16..21 N) far above the frictions' load (~0.1 N): both
    approaches end on the lower stops. Measured: the twin's gap changes the reversal by 0.1 % of
    it (2.2 nm of 2.54 um along x); the closed form's backlash part is exactly 0."""
    s, plain, gapped, tau = _machines(ModelSettings().gravity)
    assert np.all(tau > 1.0)
    friction, gap = _closed_form(s, tau, 0)
    assert np.all(gap == 0.0)
    without, _ = reversal(plain, P, np.eye(3)[0], 2e-4)
    with_gap, _ = reversal(gapped, P, np.eye(3)[0], 2e-4)
    assert np.linalg.norm(with_gap - without) < 1e-2 * np.linalg.norm(friction)
    assert np.linalg.norm(with_gap - friction) < 5e-2 * np.linalg.norm(friction)


@pytest.fixture(scope="module")
def unloaded():
    """Gravity off (a counterbalanced machine): the carriages rest where friction and the stop
    leave them."""
    s, plain, gapped, tau = _machines(0.0)
    runs = {axis: (reversal(plain, P, np.eye(3)[axis], 2e-4)[0], reversal(gapped, P, np.eye(3)[axis], 2e-4)[0])
            for axis in (0, 2)}
    return s, tau, runs


def test_an_unloaded_drive_adds_its_gap_through_the_jacobian(unloaded):
    """Along x each carriage lags behind its motor by half the gap (the frictions hold it back):
    the twin's backlash part (with the gaps minus without) meets the closed form within 0.01 %
    (2.0 um at a 1 um gap); the opposite sign, or a gap 10 % off, misses it by far more than 5 %.
    The total meets friction + backlash within 5 %."""
    s, tau, runs = unloaded
    assert np.abs(tau).max() < 1e-9
    without, with_gap = runs[0]
    friction, gap = _closed_form(s, tau, 0)
    part = with_gap - without
    assert np.linalg.norm(gap) > 0.5 * GAP
    assert np.linalg.norm(part - gap) < 5e-2 * np.linalg.norm(gap), (part, gap)
    assert np.linalg.norm(part + gap) > np.linalg.norm(gap)
    for scale in (0.9, 1.1):
        _, off = _closed_form(s, tau, 0, gap=scale * GAP)
        assert np.linalg.norm(part - off) > 5e-2 * np.linalg.norm(off)
    assert np.linalg.norm(with_gap - friction - gap) < 5e-2 * np.linalg.norm(friction + gap)


def test_a_drive_without_any_force_ends_ahead_of_its_motor(unloaded):
    """Along z no leg slides and the frame does not turn: no friction, no weight; the stop's
    deceleration leaves each carriage on its leading stop, the reversal the whole gap upward
    (measured 0.99981 um of 1 um)."""
    s, tau, runs = unloaded
    without, with_gap = runs[2]
    friction, gap = _closed_form(s, tau, 2)
    assert np.abs(friction).max() == 0.0
    assert gap == pytest.approx([0.0, 0.0, GAP], abs=1e-15)
    assert np.linalg.norm(with_gap - without - gap) < 5e-2 * GAP


def test_the_backlash_closed_form():
    """Opposite approaches give opposite reversals; a motor that does not move (point 13 along y:
    motor a, its rate the solve's rounding) adds nothing; a weight far above the frictions' load
    gives none; an unloaded drive pushed by less than twice the stop's inertial load has no
    closed form (NaN); a negative gap is refused."""
    from errors import InputError, friction_load

    s = ModelSettings.from_geometry(G)
    c, j = s.runner_frictionloss, s.frame_frictionloss
    pose = kin.forward(G, kin.inverse(G, kin.measuring_points(G)[13]))
    r = backlash_reversal(G, pose, [0.0, 1.0, 0.0], GAP, np.zeros(3), c, joint_coulomb=j)
    assert np.allclose(backlash_reversal(G, pose, [0.0, -1.0, 0.0], GAP, np.zeros(3), c, joint_coulomb=j), -r,
                       atol=1e-20)
    dz = np.linalg.solve(kin.motor_jacobian(G, pose), [0.0, 1.0, 0.0])
    assert abs(dz[0]) < 1e-12 and np.abs(r[[0, 2]]).max() < 1e-18 and abs(r[1]) > 0.5 * GAP
    # each moving carriage half its gap behind its motor, both ways: -J gap sign(dz) where the friction opposes it
    assert np.allclose(r, kin.motor_jacobian(G, pose) @ (-GAP * np.sign(np.round(dz, 9))), atol=1e-18)
    assert np.all(backlash_reversal(G, pose, [0.0, 1.0, 0.0], GAP, np.full(3, 15.0), c, joint_coulomb=j) == 0.0)
    q = np.abs(friction_load(G, pose, [0.0, 1.0, 0.0], c, joint_coulomb=j))
    assert np.all(np.isnan(backlash_reversal(G, pose, [0.0, 1.0, 0.0], GAP, np.zeros(3), c, joint_coulomb=j,
                                             inertial_load=q)))
    assert np.allclose(backlash_reversal(G, pose, [0.0, 1.0, 0.0], GAP, np.zeros(3), c, joint_coulomb=j,
                                         inertial_load=0.4 * q), r, atol=1e-20)
    with pytest.raises(InputError, match="gap"):
        backlash_reversal(G, pose, [0.0, 1.0, 0.0], -1e-6, np.zeros(3), c)


def test_the_mechanisms_inertia_refuses_the_elastic_frame():
    """The loops fix a rigid frame's DOFs, not the elastic frame's bending: a named error, not
    numpy's (and so the model-feedforward reversal on an elastic machine)."""
    from sim import SimInputError, mechanism_inertia

    s = ModelSettings.from_geometry(G)
    with pytest.raises(SimInputError, match="elastic"):
        mechanism_inertia(VirtualMachine(G, settings=s, frame="elastic"), POSE.motors)
    inertia, damping = mechanism_inertia(VirtualMachine(G, settings=s), POSE.motors)
    assert inertia.shape == damping.shape == (3, 3)
    assert np.allclose(inertia, inertia.T) and np.all(np.linalg.eigvalsh(inertia) > 0)
