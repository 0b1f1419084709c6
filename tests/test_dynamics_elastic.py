"""The elastic frame in the dynamic twin (issue 11): the hinges' springs following the runners
(sim.FrameSprings), the run at rest where the quasi-static equilibrium is, the energy of free
motion, the coupled modes against closed forms, the timestep convergence of the speed study's
figures and the inertial-deflection model against the twin at low acceleration. Short runs."""

import dataclasses

import numpy as np
import pytest

import kinematics as kin
from errors import FrameModel, dynamic_error_model
from sim import (FrameSprings, ModelSettings, SimulationWarning, Trajectory, VirtualMachine, coupled_closed_form,
                 dynamic_error, linear_modes, run_trajectory, scan_trajectory)
from sim.dynamics import _springs

G = kin.load_geometry()
HOME = kin.home_pose(G).tip
DT = G.dynamics.integration.timestep


def _hold(dt, seconds, tip=HOME):
    n = int(round(seconds / dt))
    z = np.repeat(kin.inverse(G, tip)[None], n, axis=0)
    return Trajectory(name="hold", times=np.arange(n) * dt, tips=np.repeat(tip[None], n, axis=0), motors=z,
                      sample_index=np.array([n - 1]), speed=0.0, dt=dt)


def test_the_springs_follow_the_free_length_and_the_run_starts_at_rest():
    """Each hinge's stiffness is 3 EI / L at the state's free length (also after the legs slide),
    its damping beta k with beta = 2 zeta / w1; held at home the elastic twin stays at the
    quasi-static equilibrium (measured 5.4e-10 m over 0.1 s: the soft loops)."""
    s = ModelSettings.from_geometry(G)
    vm = VirtualMachine(G, settings=s, frame="elastic")
    run = run_trajectory(vm, _hold(DT, 0.1), noise=False)
    qs = vm.measure(kin.inverse(G, HOME), random=False, approach=1)
    assert np.abs(run.tip_true - qs.tip_true).max() < 2e-9
    springs = FrameSprings(vm)
    m, d = vm.model, vm.data
    d.qpos[springs.slide_q] += [0.01, -0.02, 0.0]
    springs.update(m, d)
    L = springs.l_home + d.qpos[springs.slide_q] - springs.h
    ei = G.physics.legs.bending_stiffness
    assert np.allclose(m.jnt_stiffness[springs.hinge_j], (3 * ei / L)[:, None], rtol=1e-12)
    assert np.allclose(m.dof_damping[springs.hinge_v], springs.beta * (3 * ei / L)[:, None], rtol=1e-12)
    from errors import tripod_modes

    w1 = 2 * np.pi * tripod_modes(FrameModel.from_geometry(G), kin.home_pose(G)).frequencies[0]
    assert springs.beta == pytest.approx(2 * G.physics.structural_damping_ratio / w1, rel=1e-12)


def _free_motion_energy(dt, seconds, loop_timeconst):
    """Energy (J) at every step of the elastic machine's free motion (kv = 0, no friction, no
    structural damping), released 0.2 / 0.1 mm off its command: kinetic (the velocity between the
    steps) + gravity + the springs (hinges at their current stiffness, bearings) + 1/2 kp (x - x_c)^2,
    all at the step's start state. Returns (energy, peak kinetic energy)."""
    import mujoco

    s = ModelSettings.from_geometry(G, friction=False, feedforward=False, timestep=dt, motor_kv=0.0,
                                    eq_solref=(loop_timeconst, 1.0), structural_damping=0.0)
    vm = VirtualMachine(G, settings=s, frame="elastic")
    m, d = vm.model, vm.data
    z0 = kin.inverse(G, HOME)
    vm.measure(z0 + [2e-4, -1e-4, 0.0], random=False, approach=1)
    d.qvel[:] = 0.0
    d.ctrl[:] = ctrl = vm.slide_positions(z0)
    springs = _springs(vm)
    qa = [m.joint(f"motor_{leg}").qposadr[0] for leg in kin.LEGS]
    js = np.flatnonzero(m.jnt_stiffness > 0)
    sq = m.jnt_qposadr[js]
    n = int(round(seconds / dt))
    energy, peak = np.empty(n), 0.0
    mv = np.empty(m.nv)
    for k in range(n):
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        springs.update(m, d)
        mujoco.mj_step(m, d)  # the kinematics and mass matrix in d are now those of q0
        v = 0.5 * (v0 + d.qvel)
        mujoco.mj_mulM(m, d, mv, v)
        mujoco.mj_energyPos(m, d)  # gravity at q0; its springs at the new qpos: replaced by q0's
        spring = 0.5 * np.sum(m.jnt_stiffness[js] * ((q0[sq] - m.qpos_spring[sq]) ** 2
                                                     - (d.qpos[sq] - m.qpos_spring[sq]) ** 2))
        kinetic = 0.5 * float(v @ mv)
        energy[k] = d.energy[0] + spring + kinetic + 0.5 * s.motor_kp * np.sum((q0[qa] - ctrl) ** 2)
        peak = max(peak, kinetic)
    return energy, peak


def test_the_energy_of_the_elastic_machines_free_motion():
    """Damping and friction off: the energy's excursion about its trend falls with the step
    (measured over 1 s: 8.0e-5 of the peak kinetic energy at 0.1 ms, 4.5e-5 at 0.05 ms), and its
    secular drift is the soft loops' (-4.7e-4 per second at the machine file's 0.5 ms time
    constant, -2.1e-4 at half of it; the same at half the step): below 1 % in 10 s."""
    tc = G.dynamics.integration.loop_timeconst
    excursion, drift = {}, {}
    for dt, t in ((DT, tc), (DT / 2, tc), (DT, tc / 2)):
        e, peak = _free_motion_energy(dt, 1.0, t)
        tt = np.arange(len(e)) * dt
        trend = np.polyval(np.polyfit(tt, e, 1), tt)
        excursion[dt, t] = np.abs(e - trend).max() / peak
        w = int(round(0.1 / dt))
        drift[dt, t] = (e[-w:].mean() - e[:w].mean()) / peak
    assert excursion[DT, tc] < 2e-4 and excursion[DT / 2, tc] < 0.75 * excursion[DT, tc]
    assert abs(drift[DT, tc]) < 1e-3  # per second: < 1 % over 10 s
    assert abs(drift[DT, tc / 2]) < 0.6 * abs(drift[DT, tc])
    assert abs(drift[DT / 2, tc] / drift[DT, tc] - 1) < 0.1  # the loops', not the integrator's


def _closed_form(s, vm, z, legs, **kw):
    return coupled_closed_form(vm, s, kin.forward(G, z), legs, **kw)


@pytest.fixture(scope="module")
def elastic_machine():
    s = ModelSettings.from_geometry(G, friction=False)
    return s, VirtualMachine(G, settings=s, frame="elastic")


@pytest.mark.parametrize("point", [None, 0, 27])
def test_the_elastic_twins_modes_against_the_coupled_closed_forms(elastic_machine, point):
    """The servo-held mechanism on the elastic frame (errors.coupled_modes). With the twin's own
    legs (rigid bars on their root hinges) the lowest six agree within 0.16 % (measured at home
    and points 0, 14, 27, with and without the bearings; 0.5 % allowed); the frame 10 % stiffer
    (EI) misses modes 4-6 by 3.4 .. 7.3 %, the loops 10 % stiffer the lowest three by
    2.4 .. 6.9 %: both fail. The independent model, the legs as Ritz beams (their static
    cantilever lines; the hub on them matches a 3-D beam FE within 0.1 %, test_dynamics_model),
    holds the lowest three within 0.5 % (5 % allowed) and modes 4-6 within 3.8 %."""
    s, vm = elastic_machine
    tip = HOME if point is None else kin.measuring_points(G)[point]
    z = kin.inverse(G, tip)
    twin = linear_modes(vm, z).frequencies_hz[:6]
    hinge = _closed_form(s, vm, z, "hinge").frequencies[:6]
    assert np.all(np.abs(hinge / twin - 1) < 5e-3), (twin, hinge)
    for wrong in (_closed_form(s, vm, z, "hinge", stiffness_factor=1.1),
                  _closed_form(s, vm, z, "hinge", kp=1.1 * s.motor_kp)):
        assert np.abs(wrong.frequencies[:6] / twin - 1).max() > 2e-2
    ritz = _closed_form(s, vm, z, "ritz").frequencies[:6]
    assert np.all(np.abs(ritz[:3] / twin[:3] - 1) < 5e-2) and np.all(np.abs(ritz / twin - 1) < 5e-2), (twin, ritz)


def test_the_speed_studys_figures_converge_in_the_step():
    """A 100 mm/s line (RK4, the study's integrator): halving the step changes the dynamic error's
    max and rms by < 1 % in encoder and mechanism modes (measured: <= 0.32 %)."""
    figures = {}
    for dt in (DT, DT / 2):
        s = ModelSettings.from_geometry(G, timestep=dt, integrator="RK4")
        vm = VirtualMachine(G, settings=s, frame="elastic")
        tr = scan_trajectory(G, "line", 0.1, dt, duration=0.02, accel=1.0)
        run = run_trajectory(vm, tr, noise=False)
        idx = np.arange(0, run.steps, int(round(1e-3 / dt)))
        figures[dt] = {mode: dynamic_error(vm, run, mode=mode, index=idx).summary()
                       for mode in ("encoder", "mechanism")}
    for mode in ("encoder", "mechanism"):
        for key in ("max_dynamic_error_m", "rms_dynamic_error_m"):
            a, b = figures[DT][mode][key], figures[DT / 2][mode][key]
            assert abs(b / a - 1) < 1e-2, (mode, key, a, b)


def test_the_inertial_deflection_model_against_the_twin_at_low_acceleration():
    """A line at 10 mm/s, sin^2 ramps of 0.31 s (0.05 m/s^2, their content ~1.6 Hz, far below the
    frame's 20 .. 34 Hz), friction off: the twin's dynamic deflection (its tip against the
    quasi-static tip at the same motor positions) against errors.dynamic_error_model's
    quasi-static inertial deflection driven by the twin's own motor motion. Measured: the peak
    within 0.1 %, everywhere within 5.3 % of the peak (the loops' ringing); a frame 10 % stiffer
    misses the peak by ~9 %: it fails."""
    s = ModelSettings.from_geometry(G, friction=False)
    vm = VirtualMachine(G, settings=s, frame="elastic")
    tr = scan_trajectory(G, "line", 0.01, DT, duration=0.05, accel=0.05)
    run = run_trajectory(vm, tr, noise=False)
    idx = np.arange(0, run.steps, 20)
    twin = dynamic_error(vm, run, mode="mechanism", index=idx)
    frame = FrameModel.from_geometry(G)
    model = dynamic_error_model(G, frame, run.encoders, DT, modes=("mechanism",)).deflection[idx]
    peak = np.linalg.norm(model, axis=1).max()
    assert abs(np.linalg.norm(twin.deflection, axis=1).max() / peak - 1) < 1e-2
    assert np.linalg.norm(twin.deflection - model, axis=1).max() < 0.1 * peak
    # mechanism mode: the dynamic error is the deflection, whole (less the soft loops' offset at rest)
    assert np.allclose(twin.dynamic + twin.deflection, -twin.rest_offset, atol=1e-15)
    assert np.linalg.norm(twin.rest_offset) < 5e-8  # measured 1.1e-8 m (z), against a 1.6 um peak
    tubes = dataclasses.replace(frame.tube, youngs_modulus=1.1 * frame.tube.youngs_modulus)
    stiff = dynamic_error_model(G, dataclasses.replace(frame, tube=tubes), run.encoders, DT,
                                modes=("mechanism",)).deflection[idx]
    assert abs(np.linalg.norm(twin.deflection, axis=1).max() / np.linalg.norm(stiff, axis=1).max() - 1) > 5e-2


def test_an_elastic_run_that_goes_unstable_ends_in_a_clear_error():
    """A timestep far too large for the frame's kHz hub modes: MuJoCo's warning stops the run."""
    s = ModelSettings.from_geometry(G, timestep=2e-3)
    vm = VirtualMachine(G, settings=s, frame="elastic")
    with pytest.raises(SimulationWarning):
        run_trajectory(vm, _hold(2e-3, 2.0), noise=False)
