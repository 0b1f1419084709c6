"""The dynamic twin's drives (issue 11): the servo tuned from the machine file against the
closed-form second-order loop, the feedforward, the runners' Coulomb friction against the
one-degree-of-freedom closed form, and a run that goes unstable. Short rollouts only."""

import dataclasses
import math

import numpy as np
import pytest

import kinematics as kin
from errors import servo_friction_reversal
from sim import (REVERSAL_RAMP, ModelSettings, SimInputError, SimulationWarning, Trajectory, VirtualMachine,
                 move_trajectory, reversal, run_trajectory, static_load)

G = kin.load_geometry()
HOME = kin.home_pose(G).tip


def _hold(dt, seconds):
    """Hold the home command for ``seconds``: the run starts from the quasi-static projection."""
    n = int(round(seconds / dt))
    z = np.repeat(kin.inverse(G, HOME)[None], n, axis=0)
    return Trajectory(name="hold", times=np.arange(n) * dt, tips=np.repeat(HOME[None], n, axis=0), motors=z,
                      sample_index=np.array([n - 1]), speed=0.0, dt=dt)


def _second_order_sag(t, load, kp, kv, m):
    """A PD loop (kp, kv) on mass m, released at its command under a constant load: x(t)."""
    wn = math.sqrt(kp / m)
    zeta = kv / (2.0 * math.sqrt(kp * m))
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    h = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta * zeta) * np.sin(wd * t))
    return -(load / kp) * (1.0 - h)


@pytest.fixture(scope="module")
def sag_runs():
    """Released without feedforward, the loops sag under the machine's weight: a step response."""
    out = {}
    for dt in (G.dynamics.integration.timestep, G.dynamics.integration.timestep / 2):
        s = ModelSettings.from_geometry(G, friction=False, feedforward=False, timestep=dt)
        vm = VirtualMachine(G, settings=s)
        run = run_trajectory(vm, _hold(dt, 0.3), noise=False)
        vm.reset()
        vm.measure(run.motors[0], random=False, approach=1)
        out[dt] = (s, run, static_load(vm))
    return out


def test_the_servo_gains_come_from_the_machine_file():
    s = ModelSettings.from_geometry(G)
    servo = G.dynamics.servo
    p = G.physics
    m = s.armature + p.carriage_mass + p.runner_mass + p.frame_mass / 3
    assert s.servo_mass == pytest.approx(m, rel=1e-15) and s.armature == servo.armature
    assert math.sqrt(s.motor_kp / m) / (2 * math.pi) == pytest.approx(servo.bandwidth, rel=1e-12)
    assert s.motor_kv / (2 * math.sqrt(s.motor_kp * m)) == pytest.approx(servo.damping_ratio, rel=1e-12)
    assert s.runner_frictionloss == G.dynamics.friction.runner_coulomb
    assert s.frame_frictionloss == pytest.approx(3 * G.dynamics.friction.joint_coulomb, rel=1e-15)
    assert s.timestep == G.dynamics.integration.timestep and s.integrator == G.dynamics.integration.integrator
    assert ModelSettings.from_geometry(G, friction=False).runner_frictionloss == 0.0
    # the constraint solver's tolerance reaches both compiled models (the rollouts run the recorder's)
    vm = VirtualMachine(G, settings=s)
    assert s.solver_tolerance == G.dynamics.integration.solver_tolerance == 1e-12
    assert vm.model.opt.tolerance == vm.recorder.model.opt.tolerance == s.solver_tolerance
    assert VirtualMachine(G).model.opt.tolerance == ModelSettings().solver_tolerance == 1e-8  # MuJoCo's default


def test_the_servo_step_response_against_the_closed_form(sag_runs):
    """Measured: the static load at home is exactly (carriage + runner + frame / 3) g per motor
    (the symmetric pose); the twin's slide follows the closed-form second-order response to
    0.15 % of the step (1e-4 s) and 0.08 % (5e-5 s; Euler's first order); halving the step
    changes the response by 0.08 % of it. A loop 10 % stiffer than tuned misses by > 1 %."""
    dt = G.dynamics.integration.timestep
    s, run, load = sag_runs[dt]
    p = G.physics
    weight = (p.carriage_mass + p.runner_mass + p.frame_mass / 3) * -s.gravity
    assert np.allclose(load, weight, rtol=1e-9)
    t = run.times + dt  # a record is the state after its step
    step = load[0] / s.motor_kp
    for j in range(3):
        x = run.encoders[:, j] - run.motors[0, j]
        cf = _second_order_sag(t, load[j], s.motor_kp, s.motor_kv, s.servo_mass)
        assert np.abs(x - cf).max() < 1e-2 * step
        assert x[-1] == pytest.approx(-step, rel=1e-6)  # settled on load / kp
        assert np.abs(x - _second_order_sag(t, load[j], 1.1 * s.motor_kp, s.motor_kv, s.servo_mass)).max() > 1e-2 * step
    _, half, _ = sag_runs[dt / 2]
    fine = half.encoders[1::2, 0] - half.motors[0, 0]  # the half step's records at the same times
    assert np.abs(fine - (run.encoders[:, 0] - run.motors[0, 0])).max() < 1e-2 * step


def test_the_feedforward_holds_the_machine_still():
    """With the static load fed forward the released machine does not move (measured 6e-11 m)."""
    dt = G.dynamics.integration.timestep
    vm = VirtualMachine(G, settings=ModelSettings.from_geometry(G))
    run = run_trajectory(vm, _hold(dt, 0.1), noise=False)
    assert np.abs(run.encoders - run.motors).max() < 1e-9


@pytest.fixture(scope="module")
def reversal_runs():
    """Approach measuring point 5 along x, y and z from both sides, slowly, friction on."""
    s = ModelSettings.from_geometry(G)
    vm = VirtualMachine(G, settings=s)
    p = kin.measuring_points(G)[5]
    return s, p, {axis: reversal(vm, p, np.eye(3)[axis], 2e-4) for axis in range(3)}


def _undecided_bound(s, pose):
    """The largest reversal the friction can give where the plan decides no sign (no leg slides,
    the frame does not turn): every runner's and every joint axis's friction either way, over
    the servo stiffness (the twin's tiny differential motions pick the signs)."""
    from errors import angular_jacobian, length_jacobian

    jt = kin.motor_jacobian(G, pose)
    jw = pose.rotation.T @ angular_jacobian(G, pose)
    jl = length_jacobian(G, pose)
    return 2 / s.motor_kp * (s.frame_frictionloss * sum(np.linalg.norm(jt @ jw[k]) for k in range(3))
                             + s.runner_frictionloss * sum(np.linalg.norm(jt @ jl[k]) for k in range(3)))


def test_the_friction_reversal_against_the_closed_form(reversal_runs):
    """The runners' and the spherical joints' Coulomb friction over the servo stiffness it acts
    through (virtual work, errors.servo_friction_reversal), when the motion stops: measured 0.12 %
    (x, 1.50 um) and 0.03 % (y, 1.32 um) apart with sim.REVERSAL_RAMP's 0.4 s ramps and the
    model-based feedforward; without the joints' term 19 % and 20 % off. Along z no leg slides
    and the frame does not turn in the plan: the closed form gives none; the twin 0.19 nm (0.09 um
    with the solver stopped at MuJoCo's default tolerance), within the bound of every friction
    either way. After 0.2 s at rest
    MuJoCo's soft friction has crept: the reversal only shrinks."""
    s, p, twin = reversal_runs
    pose = kin.forward(G, kin.inverse(G, p))
    for axis in (0, 1):
        stop, rest = twin[axis]
        cf = servo_friction_reversal(G, pose, np.eye(3)[axis], s.runner_frictionloss, s.motor_kp,
                                     joint_coulomb=s.frame_frictionloss)
        runners = servo_friction_reversal(G, pose, np.eye(3)[axis], s.runner_frictionloss, s.motor_kp)
        assert np.linalg.norm(cf) > 5e-7
        assert np.linalg.norm(stop - cf) < 0.05 * np.linalg.norm(cf), (axis, stop, cf)
        assert np.linalg.norm(stop - runners) > 0.1 * np.linalg.norm(cf)  # the joints' part matters
        # the sign: the opposite sign is far off
        assert np.linalg.norm(stop + cf) > np.linalg.norm(cf)
        assert np.linalg.norm(rest) <= np.linalg.norm(stop) and rest @ stop > 0
    cz = servo_friction_reversal(G, pose, np.eye(3)[2], s.runner_frictionloss, s.motor_kp,
                                 joint_coulomb=s.frame_frictionloss)
    assert np.abs(cz).max() == 0.0
    assert np.linalg.norm(twin[2][0]) < _undecided_bound(s, pose)


def test_the_reversal_gap_is_the_loops_lag_at_the_stop(reversal_runs):
    """What the twin has beyond the friction's closed form at the stop is dynamic, not a static
    term the closed form lacks: with the servo's scalar mass as the feedforward's inertia the
    loop lags behind the deceleration's final jerk, frozen in by the friction, ~ speed / ramp^2:
    with the ramps halved it grows ~4 times (measured along y: 1.5 % of the closed form at 0.4 s
    ramps, 5.8 % at 0.2 s, 22.8 % at 0.1 s). The model-based feedforward (the mechanism's
    inertia, sim.mechanism_inertia) takes it out: 0.03 %, 0.07 %, 0.25 %."""
    s, p, twin = reversal_runs
    pose = kin.forward(G, kin.inverse(G, p))
    e = np.eye(3)[1]
    cf = servo_friction_reversal(G, pose, e, s.runner_frictionloss, s.motor_kp, joint_coulomb=s.frame_frictionloss)
    vm = VirtualMachine(G, settings=s)
    scalar = [reversal(vm, p, e, 2e-4, ramp=r, model_feedforward=False)[0] for r in (REVERSAL_RAMP, REVERSAL_RAMP / 2)]
    ratio = np.linalg.norm(scalar[1] - cf) / np.linalg.norm(scalar[0] - cf)
    assert 3.0 < ratio < 5.0, ratio
    model, _ = reversal(vm, p, e, 2e-4, ramp=REVERSAL_RAMP / 2)
    assert np.linalg.norm(model - cf) < 0.05 * np.linalg.norm(scalar[1] - cf)
    assert np.linalg.norm(twin[1][0] - cf) < 2e-3 * np.linalg.norm(cf)


def test_runner_friction_alone_gives_no_vertical_reversal():
    """With the joints' friction off, a vertical approach (no leg slides) leaves no reversal."""
    s = dataclasses.replace(ModelSettings.from_geometry(G), frame_frictionloss=0.0, frame_damping=0.0)
    vm = VirtualMachine(G, settings=s)
    stop, _ = reversal(vm, kin.measuring_points(G)[5], np.eye(3)[2], 2e-4)
    assert np.abs(stop).max() < 1e-9


def test_the_reversal_converges_in_the_timestep(reversal_runs):
    """Halving the step changes the reversal at the stop by < 1 % (the value after the dwell, the
    soft friction's creep, is not converged: it is not a reported figure's basis)."""
    s, p, twin = reversal_runs
    vm = VirtualMachine(G, settings=ModelSettings.from_geometry(G, timestep=G.dynamics.integration.timestep / 2))
    stop, _ = reversal(vm, p, np.eye(3)[0], 2e-4)
    assert np.linalg.norm(stop - twin[0][0]) < 1e-2 * np.linalg.norm(twin[0][0])


def test_without_friction_there_is_no_reversal():
    vm = VirtualMachine(G, settings=ModelSettings.from_geometry(G, friction=False))
    stop, rest = reversal(vm, kin.measuring_points(G)[5], np.eye(3)[0], 2e-4)
    assert np.abs(stop).max() < 2e-8 and np.abs(rest).max() < 2e-8


def test_a_timestep_far_too_large_ends_in_an_error(tmp_path, monkeypatch):
    """0.02 s against the 20 Hz loop (w dt = 2.5 > 2, explicit Euler's limit): MuJoCo's warning
    stops the run; 5 ms still runs."""
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    vm = VirtualMachine(G, settings=ModelSettings.from_geometry(G, timestep=0.02))
    with pytest.raises(SimulationWarning, match="mjWARN_BADQACC"):
        run_trajectory(vm, move_trajectory(G, HOME, HOME + [0.01, 0, 0], 0.01, 0.02, ramp=0.2))


def test_bad_dynamic_settings():
    data = kin.geometry_to_toml(G)
    import tomllib

    raw = tomllib.loads(data)
    del raw["dynamics"]
    with pytest.raises(SimInputError, match="no \\[dynamics\\]"):
        ModelSettings.from_geometry(kin.geometry_from_dict(raw))
    bad = dataclasses.replace(ModelSettings.from_geometry(G), runner_frictionloss=-0.1)
    with pytest.raises(SimInputError, match="runner_frictionloss"):
        VirtualMachine(G, settings=bad)
    with pytest.raises(SimInputError, match="end != start"):
        move_trajectory(G, HOME, HOME, 0.01, 0.001)
    with pytest.raises(SimInputError, match="speed"):
        move_trajectory(G, HOME, HOME + [0.001, 0, 0], -0.01, 0.001)


def _free_motion_energy(dt, seconds, loop_timeconst):
    """Energy (J) of the machine's free motion at every step: the loops' springs only (kv = 0, no
    friction), released 0.2 mm / 0.1 mm off its command: kinetic + gravity + 1/2 kp (x - x_c)^2,
    all at the step's start state x_k (MuJoCo's mass matrix and kinematics of the step), with the
    velocity between the steps, (v_k + v_k+1) / 2 (semi-implicit Euler is leapfrog with the
    velocities at the half steps: this is its energy to second order). Returns (energy, the
    motion's peak kinetic energy)."""
    import mujoco

    s = ModelSettings.from_geometry(G, friction=False, feedforward=False, timestep=dt, motor_kv=0.0,
                                    eq_solref=(loop_timeconst, 1.0))
    vm = VirtualMachine(G, settings=s)
    m, d = vm.model, vm.data
    z0 = kin.inverse(G, HOME)
    vm.measure(z0 + [2e-4, -1e-4, 0.0], random=False, approach=1)
    d.qvel[:] = 0.0
    d.ctrl[:] = ctrl = vm.slide_positions(z0)
    qa = [m.joint(f"motor_{leg}").qposadr[0] for leg in kin.LEGS]
    n = int(round(seconds / dt))
    energy, peak = np.empty(n), 0.0
    mv = np.empty(m.nv)
    for k in range(n):
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        mujoco.mj_step(m, d)  # the kinematics and mass matrix in d are now those of q0
        v = 0.5 * (v0 + d.qvel)
        mujoco.mj_mulM(m, d, mv, v)
        mujoco.mj_energyPos(m, d)
        kinetic = 0.5 * float(v @ mv)
        energy[k] = d.energy[0] + kinetic + 0.5 * s.motor_kp * np.sum((q0[qa] - ctrl) ** 2)
        peak = max(peak, kinetic)
    return energy, peak


def test_the_energy_of_free_motion():
    """With damping and friction off the energy is conserved: its excursion over 0.5 s is
    second order in the step (measured 1.6e-4 of the motion's peak kinetic energy at 2e-4 s,
    4.4e-5 at 1e-4 s); the soft loops' damping drains it slowly, less with a shorter time
    constant (measured over 4 s: -2.9e-5 at 0.5 ms, -3.7e-6 at 0.25 ms; over 10 s -7.9e-5 and
    -1.0e-5, the same at 2e-4, 1e-4 and 5e-5 s: the loops', not the integrator's)."""
    dt = G.dynamics.integration.timestep
    swing = {}
    for step in (2 * dt, dt):
        e, peak = _free_motion_energy(step, 0.5, G.dynamics.integration.loop_timeconst)
        swing[step] = np.abs(e - e[0]).max() / peak
    assert swing[dt] < 1e-3 and 3.0 < swing[2 * dt] / swing[dt] < 5.0
    drift = {}
    for tc in (G.dynamics.integration.loop_timeconst, G.dynamics.integration.loop_timeconst / 2):
        e, peak = _free_motion_energy(dt, 4.0, tc)
        w = int(round(0.5 / dt))
        drift[tc] = (e[-w:].mean() - e[:w].mean()) / peak  # the secular change over the run
    tc = G.dynamics.integration.loop_timeconst
    assert abs(drift[tc]) < 1e-2 and abs(drift[tc / 2]) < 0.5 * abs(drift[tc])
