"""The dynamics settings of the machine file and the closed-form models of issue 11 (no MuJoCo):
the rigid hub on the tripod's springs against the FE frame, and the dynamic-error model."""

import copy
import math
import tomllib

import numpy as np
import pytest

import kinematics as kin
from errors.compliance import FrameModel, respond
from errors.dynamic_error import dynamic_error_model, estimate_error, friction_reversal, rigid_motion
from errors.frame_modes import tripod_mass, tripod_modes
from kinematics import ConfigError, default_machine_path, geometry_from_dict, load_geometry

DATA = tomllib.loads(default_machine_path().read_text())
G = load_geometry()
FRAME = FrameModel.from_geometry(G, bearings=False, gravity=(0.0, 0.0, -9.81))


def _with(path, value):
    data = copy.deepcopy(DATA)
    node = data
    *parents, key = path.split(".")
    for p in parents:
        node = node[p]
    node[key] = value
    return data


def test_the_dynamics_settings_and_the_servo_gains():
    d = G.dynamics
    assert d.servo.bandwidth == 20.0 and d.servo.damping_ratio == 0.7 and d.integration.integrator == "Euler"
    kp, kv = d.servo.gains(2.0)
    w = 2 * math.pi * 20.0
    assert kp == pytest.approx(2.0 * w * w, rel=1e-15) and kv == pytest.approx(2 * 0.7 * 2.0 * w, rel=1e-15)
    # a loop of these gains on that mass has the stated bandwidth and damping ratio
    assert math.sqrt(kp / 2.0) / (2 * math.pi) == pytest.approx(20.0, rel=1e-14)
    assert kv / (2 * math.sqrt(kp * 2.0)) == pytest.approx(0.7, rel=1e-14)
    assert geometry_from_dict(tomllib.loads(G.to_toml())).dynamics == d
    no = copy.deepcopy(DATA)
    del no["dynamics"]
    assert geometry_from_dict(no).dynamics is None
    assert d.friction.off().runner_coulomb == 0.0 and d.friction.off().race_mass == d.friction.race_mass


@pytest.mark.parametrize("path, value", [
    ("dynamics.servo.bandwidth_Hz", 0.0),
    ("dynamics.servo.damping_ratio", -0.1),
    ("dynamics.servo.armature_kg", -1.0),
    ("dynamics.servo.feedforward", "yes"),
    ("dynamics.runner.coulomb_N", -0.05),
    ("dynamics.runner.viscous_N_s_m", float("nan")),
    ("dynamics.spherical_joint.race_mass_kg", 0.0),
    ("dynamics.backlash.gap_m", -1e-6),
    ("dynamics.integration.integrator", "leapfrog"),
    ("dynamics.integration.timestep_s", 0.0),
    ("dynamics.integration.loop_impedance", 1.0),
    ("dynamics.integration.solver_tolerance", -1e-12),
    ("dynamics.integration.solver_tolerance", 1.0),
    ("dynamics.runner.colour", "red"),
])
def test_bad_dynamics_settings_raise_config_error_naming_the_key(path, value):
    with pytest.raises(ConfigError, match=path.replace(".", r"\.")):
        geometry_from_dict(_with(path, value))


# ---- the rigid hub on the tripod --------------------------------------------------------------
def _poses(indices):
    pts = kin.measuring_points(G)[list(indices)]
    return kin.forward(G, kin.inverse(G, pts))


def test_the_rigid_hub_on_the_tripod_against_the_fe_frame():
    """Independent models: the closed form's stiffness with the legs' mass in its static shapes
    (Rayleigh-Ritz) against a 3-D beam FE model with consistent beam masses (PyNite). Measured
    within 0.1 % for the lowest three at every point tried; 0.5 % allowed. A 10 % stiffer or
    softer frame moves them by ~5 %: it fails."""
    from fe_frame import fe_frequencies

    poses = _poses([0, 14, 27])
    ritz = tripod_modes(FRAME, poses).frequencies[:, :3]
    for k in range(3):
        fe = fe_frequencies(FRAME, poses.tip[k], poses.pivots[k], poses.rotation[k], n=3, n_free=4, n_over=2)
        assert np.all(np.abs(ritz[k] / fe - 1) < 5e-3), (k, ritz[k], fe)
        for factor in (0.9, 1.1):
            wrong = tripod_modes(FRAME, poses, stiffness_factor=factor).frequencies[k, :3]
            assert np.all(np.abs(wrong / fe - 1) > 4e-2)


def test_a_frame_moving_as_one_rigid_body_is_not_the_frame():
    """The legs moving rigidly with the hub (the whole frame one rigid body): the third mode ~15 %
    low with these steel legs, the first two ~3.5 %; most of a leg's mass does not move with the hub."""
    pose = kin.home_pose(G)
    ritz = tripod_modes(FRAME, pose).frequencies
    rigid = tripod_modes(FRAME, pose, legs="rigid").frequencies
    assert 0.02 < 1 - rigid[0] / ritz[0] < 0.05 and 0.10 < 1 - rigid[2] / ritz[2] < 0.20
    m = tripod_mass(FRAME, pose, legs="rigid")
    assert m[0, 0] == pytest.approx(FRAME.hub_mass + 3 * FRAME.tube.mass_per_length * np.ptp(FRAME.tube_extent))
    # stiffness x shapes = mass x shapes x w^2, mass-normalised
    r = tripod_modes(FRAME, pose)
    w2 = (2 * math.pi * r.frequencies) ** 2
    assert np.allclose(r.stiffness @ r.shapes, r.mass @ r.shapes * w2, rtol=1e-9, atol=1e-6 * w2.max())
    assert np.allclose(r.shapes.T @ r.mass @ r.shapes, np.eye(6), atol=1e-9)


# ---- the dynamic-error model ------------------------------------------------------------------
def test_rigid_motion_of_a_circle_at_constant_speed():
    """On a horizontal circle of radius R at speed v the apex accelerates by v^2 / R towards the centre."""
    from sim import build_trajectory

    tr = build_trajectory("circle", G, 0.05, 0.001, radius=0.02)
    mo = rigid_motion(G, tr.motors, tr.dt)
    mid = len(tr.times) // 2 + np.arange(-200, 200)  # cruising on the arc
    centre = kin.home_pose(G).tip
    toward = centre - mo.poses.tip[mid]
    toward /= np.linalg.norm(toward, axis=-1, keepdims=True)
    a = mo.acceleration[mid]
    assert np.allclose(np.einsum("ij,ij->i", a, toward), 0.05 ** 2 / 0.02, rtol=1e-3)
    assert np.all(np.abs(a[:, 2]) < 1e-3 * 0.05 ** 2 / 0.02)


def test_how_a_deflection_reaches_each_modes_estimate():
    """Encoder mode: not at all to first order (the lasers measure the deflected frame);
    mechanism mode: the whole deflection; paper mode: first order, through the leg angles."""
    pose = _poses([3])
    delta = np.array([[1e-6, -2e-6, 0.5e-6]])
    sag = respond(FRAME, pose, gravity=True).tip
    assert np.abs(estimate_error(G, pose, delta, "encoder", base=sag)).max() < 1e-15
    assert np.allclose(estimate_error(G, pose, delta, "mechanism", base=sag), -delta, atol=1e-15)
    e1 = estimate_error(G, pose, delta, "paper", base=sag)
    e2 = estimate_error(G, pose, 2 * delta, "paper", base=sag)
    assert np.linalg.norm(e1) > 1e-7  # first order
    assert np.allclose(e2, 2 * e1, rtol=1e-4)  # and linear


def test_the_model_along_a_line_scales_with_the_acceleration():
    """The inertial deflection is linear in the loads: the same path at twice the speed with the
    same ramp (twice the acceleration) deflects twice as much; friction adds a speed-independent part."""
    from sim import build_trajectory

    out = []
    for v in (0.01, 0.02):
        tr = build_trajectory("line", G, v, 0.001, ramp=0.2)
        out.append(dynamic_error_model(G, FRAME, tr.motors, tr.dt, modes=("mechanism",)))
    a0, a1 = (np.abs(m.motion.acceleration).max() for m in out)
    assert a1 / a0 == pytest.approx(2.0, rel=1e-3)
    d0, d1 = (np.abs(m.inertial).max() for m in out)
    assert d1 / d0 == pytest.approx(2.0, rel=1e-2)
    tr = build_trajectory("line", G, 0.01, 0.001, ramp=0.2)
    f = dynamic_error_model(G, FRAME, tr.motors, tr.dt, modes=("mechanism",), coulomb=0.05)
    moving = np.linalg.norm(f.motion.length_rates, axis=-1) > 1e-4
    assert np.all(np.linalg.norm(f.friction[moving], axis=-1) > 1e-7)


def test_the_friction_reversal_closed_form():
    """Twice the tripod's deflection under the legs' stuck Coulomb forces; its sign flips with the
    approach and it scales with the friction."""
    pose = _poses([5])
    r = friction_reversal(G, FRAME, pose, [1.0, 0.0, 0.0], 0.05)
    assert np.allclose(friction_reversal(G, FRAME, pose, [-1.0, 0.0, 0.0], 0.05), -r, atol=1e-18)
    assert np.allclose(friction_reversal(G, FRAME, pose, [1.0, 0.0, 0.0], 0.1), 2 * r, rtol=1e-12)
    assert 1e-7 < np.linalg.norm(r) < 1e-5
