"""Quasi-static truth: the unperturbed virtual machine reproduces the kinematics to 1e-9 m."""

import numpy as np
import pytest

import kinematics as kin
from conftest import random_motors
from sim import MasterCMM, Perturbation, ProjectionFailed, VirtualMachine, inject


@pytest.fixture(scope="module")
def nominal():
    return VirtualMachine(kin.load_geometry())


def test_unperturbed_machine_matches_kinematics_over_the_workspace(geometry, nominal):
    motors = random_motors(geometry, np.random.default_rng(7), 250)
    # spread: the batch covers the stroke, not only the middle of it
    assert np.ptp(motors, axis=0).min() > 0.2
    q = nominal.measure(motors)
    ref = kin.forward(geometry, motors)
    assert q.max_residual <= 1e-12
    assert np.max(np.linalg.norm(q.tip_true - ref.tip, axis=-1)) <= 1e-9
    assert np.max(q.estimation_error(geometry)) <= 1e-9
    assert np.max(np.abs(q.encoders - motors)) <= 1e-12
    assert np.max(np.abs(kin.lengths_from_lasers(geometry, q.lasers) - ref.lengths)) <= 1e-9
    assert np.max(np.abs(q.pivots_true - ref.pivots)) <= 1e-9


def test_projection_converges_from_a_wrong_start(geometry):
    vm = VirtualMachine(geometry, Perturbation.draw(geometry, "actual", seed=5))
    motors = random_motors(geometry, np.random.default_rng(8), 20)
    q = vm.measure(motors)
    assert q.max_residual <= 1e-12
    assert q.iterations.min() >= 1  # the nominal start was off: Newton did the work
    # the truth of a perturbed machine is not the nominal kinematics
    assert np.max(np.linalg.norm(q.tip_true - kin.forward(geometry, motors).tip, axis=-1)) > 1e-6


def test_projection_failure_raises(geometry):
    vm = VirtualMachine(geometry)  # its own machine: the state is spoilt on purpose
    vm._initial_guess(np.zeros(3))
    vm.data.qpos[vm._frame_q] += 0.01
    with pytest.raises(ProjectionFailed, match="constraint residual"):
        vm.project(tol=1e-12, max_iter=0)


def test_single_configuration_and_bad_input(geometry, nominal):
    q = nominal.measure(np.zeros(3))
    assert q.tip_true.shape == (3,)
    assert np.allclose(q.tip_true, kin.home_pose(geometry).tip, atol=1e-15)
    with pytest.raises(ValueError, match="shape"):
        nominal.measure(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="approach"):
        nominal.measure(np.zeros(3), approach=0)


def test_random_parts_are_seeded_and_switchable(geometry):
    p = Perturbation.of(inject("ed", "a", random={"bias": 1e-6}), inject("es", "b", random={"offset": [1e-6] * 3}))
    z = random_motors(geometry, np.random.default_rng(9), 10)
    a = VirtualMachine(geometry, p, seed=11).measure(z)
    b = VirtualMachine(geometry, p, seed=11).measure(z)
    c = VirtualMachine(geometry, p, seed=12).measure(z)
    off = VirtualMachine(geometry, p, seed=11).measure(z, random=False)
    assert np.array_equal(a.lasers, b.lasers) and np.array_equal(a.tip_true, b.tip_true)
    assert not np.array_equal(a.lasers, c.lasers)
    noise = a.lasers[:, 0] - off.lasers[:, 0]
    assert 1e-7 < np.std(noise) < 3e-6
    assert np.max(off.estimation_error(geometry)) <= 1e-9  # no systematic part injected
    # the random draw of es moves the pivot of leg b only for that measurement
    assert np.max(np.abs(a.pivots_true[:, 1] - off.pivots_true[:, 1])) > 1e-8
    assert np.max(np.abs(a.pivots_true[:, 0] - off.pivots_true[:, 0])) == 0.0


def test_backlash_follows_the_approach_direction(geometry):
    gap = 4e-6
    vm = VirtualMachine(geometry, Perturbation.of(inject("em", "a", gap=gap)))
    z = np.array([0.02, 0.0, 0.0])
    up = vm.measure(z, approach=1)
    down = vm.measure(z, approach=-1)
    # upward approach: the carriage lags below the motor by gap/2; downward: above
    assert up.pivots_true[0, 2] == pytest.approx(z[0] - gap / 2, abs=1e-12)
    assert down.pivots_true[0, 2] == pytest.approx(z[0] + gap / 2, abs=1e-12)
    assert np.array_equal(up.encoders, down.encoders)
    seq = vm.measure([[0.0, 0, 0], [0.01, 0, 0], [0.005, 0, 0]])  # up, then down
    lag = seq.pivots_true[:, 0, 2] - seq.motors[:, 0]
    assert lag[1] == pytest.approx(-gap / 2, abs=1e-12) and lag[2] == pytest.approx(gap / 2, abs=1e-12)


def test_master_cmm_is_seeded_with_its_accuracy(geometry):
    truth = np.zeros((20000, 3))
    a = MasterCMM.for_geometry(geometry, seed=1).measure(truth)
    b = MasterCMM(5e-6, seed=1).measure(truth)
    assert np.array_equal(a, b)
    vol = 3 * np.sqrt(np.mean(np.sum(a ** 2, axis=-1)))
    assert vol == pytest.approx(5e-6, rel=0.03)
    with pytest.raises(ValueError, match="accuracy"):
        MasterCMM(-1.0)


def test_master_cmm_measures_the_scene_balls():
    import mujoco

    from sim import SCENE_XML

    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    balls = MasterCMM(5e-6, seed=2).measure_balls(m, d)
    assert {"ref_O", "ref_1", "ref_2", "ref_3", "ball_m_a"} <= set(balls)
    for name, p in balls.items():
        assert np.linalg.norm(p - d.geom(name).xpos) < 2e-5
    from sim import UnknownElement

    with pytest.raises(UnknownElement, match="nope"):
        MasterCMM().measure_balls(m, d, ["nope"])


def test_a_machine_file_other_than_the_nominal_one_is_what_the_simulator_builds(tmp_path):
    """--config: the virtual machine is generated from the geometry it is given."""
    g = kin.load_geometry()
    other = g.with_changes(leg_angles=np.radians([66.0, 66.5, 66.0]), dead_distance=g.dead_distance + [1e-3, 0, 0],
                           pivot_home=g.pivot_home + [[1e-3, 0, 0], [0, 2e-3, 0], [0, 0, 1e-3]])
    path = tmp_path / "other.toml"
    path.write_text(other.to_toml())
    other = kin.load_geometry(path)
    z = kin.random_configurations(other, np.random.default_rng(0), 40)
    qs = VirtualMachine(other).measure(z, random=False)
    assert np.max(np.abs(qs.tip_true - kin.forward(other, z).tip)) <= 1e-12
    assert np.max(qs.estimation_error(other)) <= 1e-12
    # and the nominal model is not: the two machines differ by millimetres
    assert np.max(np.abs(qs.tip_true - kin.forward(g, z).tip)) > 1e-4
