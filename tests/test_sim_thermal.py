"""Thermal expansion in the twin (sim.thermal): each part's growth alpha L dT in the compiled model.

The expected growths are computed here from the machine file's CTEs and lengths and the field at
each part's middle, independently of kinematics.thermal. The large temperatures of the exactness
tests (about 100 K) are for the arithmetic only: the fields hold absolute positions (up to
0.3 m), whose rounding, half an ulp, is 1e-12 of a growth only above ~30 um; the edit is linear
in dT, so the same relation holds at 1 K (the twin-vs-analytic tests use 1 K).
"""

import copy

import numpy as np
import pytest

import kinematics as kin
from conftest import random_motors
from errors import NominalState, jacobian
from kinematics import TemperatureField
from sim import Perturbation, SimInputError, VirtualMachine, build_trajectory, inject, measure_perturbed, \
    run_trajectory
from sim.engine import Engine, template
from sim.thermal import thermal_plan

REL = 1e-12
UNIFORM = TemperatureField(offset=100.0)
GRADIENT = TemperatureField(offset=100.0, gradient=(60.0, -40.0, 80.0), origin=(0.0, 0.0, -0.3))


def _expected(geometry, field, motors, tips, time=0.0):
    """alpha L dT(middle) of every part, from the machine file (n, 3) each."""
    p, th = geometry.physics, geometry.physics.thermal
    z, x = np.atleast_2d(motors), np.atleast_2d(tips)
    s = geometry.motor_direction
    foot = geometry.pivot_home - p.guide_anchor * s
    radius = np.hypot(foot[:, 0], foot[:, 1])
    t = np.asarray(time, float)[..., None] * np.ones((1, 3))
    base = th.base_cte * radius * field.at(0.5 * (foot + foot * [0, 0, 1]), t)
    pivots = geometry.pivots(z)
    guide_mid = 0.5 * (foot + pivots)
    guide_scale = th.guide_cte * field.at(guide_mid, t)  # per unit length of the guide
    u = pivots - x[:, None, :]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    h, setback = p.hub.radius, p.laser_setback
    refl = geometry.dead_distance - setback
    hub = p.hub.cte * h * field.at(x[:, None, :] + 0.5 * h * u, t)
    leg = p.legs.cte * (refl - h) * field.at(x[:, None, :] + 0.5 * (h + refl)[:, None] * u, t)
    mount = th.laser_mount_cte * setback * field.at(pivots - 0.5 * setback * u, t)
    base = np.broadcast_to(base, (len(z), 3))
    return dict(base=base, guide_scale=guide_scale, guide=guide_scale * (p.guide_anchor + z), hub=hub, leg=leg,
                mount=mount)


def _rel(got, want):
    return float(np.max(np.abs(np.asarray(got) / np.asarray(want) - 1.0)))


@pytest.fixture(scope="module")
def motors(geometry):
    return np.concatenate([kin.inverse(geometry, kin.measuring_points(geometry)[:6]),
                           random_motors(geometry, np.random.default_rng(7), 6)])


def _thermal_edit(geometry, field, motors, frame):
    """The loaded model of ``frame``'s template, the thermal plan of ``field`` at ``motors``, each
    part's expected growth and the nominal tips."""
    tmpl = template(geometry, frame=frame)
    eng = Engine(tmpl)
    eng.load(Perturbation.none())
    m0 = eng.model
    tips = kin.forward(geometry, motors).tip
    plan = thermal_plan(m0, tmpl.ids, geometry, field, motors, tips, np.zeros(len(motors)))
    return m0, plan, _expected(geometry, field, motors, tips), tips


@pytest.mark.parametrize("field", [UNIFORM, GRADIENT], ids=["uniform", "gradient"])
def test_each_part_is_one_field_grown_by_alpha_l_dt(geometry, motors, field):
    """The compiled model's fields after the thermal edit minus as loaded: the base and the guide's
    home point (carriage body_pos), the encoder scale (|jnt_axis|: slide travel per encoder unit),
    the hub (leg body_pos), the tube (reflector geom_pos) and the laser mount (laser site_pos)."""
    m0, plan, want, tips = _thermal_edit(geometry, field, motors, "rigid")
    ids = plan.ids
    radial = geometry.pivot_home * [1, 1, 0] / np.linalg.norm(geometry.pivot_home[:, :2], axis=-1)[:, None]
    anchor = geometry.physics.guide_anchor
    for k in range(len(motors)):
        m = copy.copy(m0)
        plan.write(m, k)
        dc = m.body_pos[ids["carriage"]] - m0.body_pos[ids["carriage"]]
        assert _rel(np.sum(dc * radial, -1), want["base"][k]) <= REL
        assert _rel(dc[:, 2], want["guide_scale"][k] * anchor) <= REL  # vertical guides: home point rises
        assert _rel(np.linalg.norm(m.jnt_axis[ids["motor"]], axis=-1) - 1.0, want["guide_scale"][k]) <= REL
        dl = m.body_pos[ids["leg"]] - m0.body_pos[ids["leg"]]
        assert _rel(np.linalg.norm(dl, axis=-1), want["hub"][k]) <= REL
        assert _rel(np.sum(dl * geometry.leg_directions, -1), want["hub"][k]) <= REL  # along the leg, outwards
        dr = m.geom_pos[ids["reflector"]] - m0.geom_pos[ids["reflector"]]
        assert _rel(dr[:, 2], want["leg"][k]) <= REL and not np.any(dr[:, :2])
        ds = m.site_pos[ids["laser"]] - m0.site_pos[ids["laser"]]
        assert _rel(-ds[:, 2], want["mount"][k]) <= REL and not np.any(ds[:, :2])
        plan.restore(m)
        for name in ("body_pos", "jnt_axis", "geom_pos", "site_pos"):
            assert np.array_equal(getattr(m, name), getattr(m0, name)), name


@pytest.mark.parametrize("field", [UNIFORM, GRADIENT], ids=["uniform", "gradient"])
def test_the_solved_twin_carries_each_expansion(geometry, motors, field):
    """After the quasi-static solve: the true pivots are the nominal ones plus base and guide growth,
    each reflector sits hub + tube growth farther along its leg from the apex, and every laser
    reads short by the dead distance's growth (hub + tube + mount), the encoders as commanded."""
    for k in (0, 7):  # a measuring point and a random configuration
        vm = VirtualMachine(geometry, temperature=field)
        qs = vm.measure(motors[k], random=False)
        tip = kin.forward(geometry, motors[k]).tip
        want = _expected(geometry, field, motors[k], tip)
        shift = qs.pivots_true - geometry.pivots(motors[k])
        radial = geometry.pivot_home * [1, 1, 0] / np.linalg.norm(geometry.pivot_home[:, :2], axis=-1)[:, None]
        assert _rel(np.sum(shift * radial, -1), want["base"][0]) <= REL
        assert _rel(shift[:, 2], want["guide"][0]) <= REL
        assert np.max(np.abs(qs.encoders - motors[k])) <= 1e-16
        m, d = vm.model, vm.data
        refl = np.array([d.geom_xpos[m.geom(f"reflector_{l}").id] for l in kin.LEGS])
        nominal = geometry.dead_distance - geometry.physics.laser_setback - 0.001  # the geom's centre
        assert _rel(np.linalg.norm(refl - qs.tip_true, axis=-1) - nominal, want["hub"][0] + want["leg"][0]) <= REL
        true_l = np.linalg.norm(qs.pivots_true - qs.tip_true, axis=-1)
        grown = true_l - qs.lasers - geometry.dead_distance
        assert _rel(grown, want["hub"][0] + want["leg"][0] + want["mount"][0]) <= 1e-11
        assert qs.max_residual <= 1e-12


def test_the_twin_matches_kinematics_thermal_to_rounding(geometry, motors):
    """The twin's realised inputs are kinematics.thermal's: the true pivots and laser readings."""
    field = TemperatureField(offset=0.4, gradient=(0.3, -0.2, 0.5), drift=2e-4)
    t = np.linspace(0.0, 600.0, len(motors))
    qs = VirtualMachine(geometry, temperature=field).measure(motors, random=False, time=t)
    e = kin.expansion(geometry, field, motors, kin.forward(geometry, motors).tip, time=t)
    assert np.max(np.abs(qs.pivots_true - geometry.pivots(motors) - e.pivot_shift)) <= 1e-16
    true_l = np.linalg.norm(qs.pivots_true - qs.tip_true[:, None, :], axis=-1)
    assert np.max(np.abs(true_l - qs.lasers - geometry.dead_distance - e.dead_distance)) <= 1e-15


def test_a_drift_is_the_offset_reached_at_each_time(geometry, motors):
    rate = 5e-4  # K/s
    t = np.linspace(0.0, 3600.0, len(motors))
    drift = VirtualMachine(geometry, temperature=TemperatureField(drift=rate)).measure(motors, random=False, time=t)
    for k in (0, 5, len(motors) - 1):
        one = VirtualMachine(geometry, temperature=TemperatureField(offset=rate * t[k])).measure(motors[k], random=False)
        assert np.max(np.abs(one.tip_true - drift.tip_true[k])) <= 1e-16
        assert np.max(np.abs(one.lasers - drift.lasers[k])) <= 1e-16
    at0 = VirtualMachine(geometry).measure(motors[:1], random=False)
    assert np.max(np.abs(drift.tip_true[0] - at0.tip_true[0])) == 0.0  # no growth at t = 0


def test_no_field_leaves_the_twin_as_it_was(geometry, motors):
    """A zero field is no field (bit for bit), and a thermal machine leaves nothing behind in a
    shared engine (the next machine loaded there measures as on its own)."""
    p = Perturbation.of(inject("ed", "a", bias=2e-6, random={"bias": 1e-7}),
                        inject("motor_path", "b", tilt=[1e-4, 0.0], random={"tilt": [1e-5, 1e-5]}))
    ref = VirtualMachine(geometry, p, seed=3).measure(motors)
    zero = VirtualMachine(geometry, p, seed=3, temperature=TemperatureField()).measure(motors)
    assert np.array_equal(ref.tip_true, zero.tip_true) and np.array_equal(ref.lasers, zero.lasers)
    warm = measure_perturbed(geometry, p, motors, seed=3, temperature=TemperatureField(offset=2.0))
    assert np.max(np.abs(warm.tip_true - ref.tip_true)) > 1e-7
    after = measure_perturbed(geometry, p, motors, seed=3)
    assert np.array_equal(after.tip_true, ref.tip_true) and np.array_equal(after.lasers, ref.lasers)


def test_thermal_edits_compose_with_random_parts(geometry, motors):
    """With random site writes (ed) and general random edits (motor_path): the thermal growth of
    the dead distance is the same as without them, configuration by configuration."""
    field = TemperatureField(offset=1.5)
    for p in (Perturbation.of(inject("ed", "a", random={"bias": 1e-6})),
              Perturbation.of(inject("motor_path", "c", random={"tilt": [1e-5, 1e-5]}))):
        cold = VirtualMachine(geometry, p, seed=11).measure(motors)
        warm = VirtualMachine(geometry, p, seed=11, temperature=field).measure(motors)
        cold_l = np.linalg.norm(cold.pivots_true - cold.tip_true[:, None, :], axis=-1) - cold.lasers
        warm_l = np.linalg.norm(warm.pivots_true - warm.tip_true[:, None, :], axis=-1) - warm.lasers
        e = kin.expansion(geometry, field, motors, kin.forward(geometry, motors).tip)
        assert np.max(np.abs(warm_l - cold_l - e.dead_distance)) <= 1e-14


@pytest.mark.parametrize("field, time", [
    (TemperatureField(offset=1.0), None),
    (TemperatureField(gradient=(0.0, 0.0, 1.0)), None),
    (TemperatureField(gradient=(1.0, -1.0, 0.0), origin=(0.0, 0.0, -0.32)), None),
    (TemperatureField(drift=1e-3), np.linspace(0.0, 1000.0, 12)),
], ids=["offset", "vertical gradient", "horizontal gradient", "drift"])
def test_twin_and_analytic_agree_to_first_order(geometry, motors, field, time):
    """The twin's estimation error against J . input_errors (the error model's first order): the
    difference is second order (it grows with the square of the field) and below 1e-4 of the error."""
    state = NominalState.from_motors(geometry, motors)
    jac = jacobian(state)[..., :15]
    rel = []
    for scale in (1.0, 2.0):
        f = TemperatureField(offset=scale * field.offset, gradient=tuple(scale * np.asarray(field.gradient)),
                             drift=scale * field.drift, origin=field.origin)
        qs = VirtualMachine(geometry, temperature=f).measure(motors, random=False, time=time)
        err = qs.estimate(geometry).tip - qs.tip_true
        dq = kin.expansion(geometry, f, motors, state.tip, time=0.0 if time is None else time).input_errors()
        pred = np.einsum("nkq,nq->nk", jac, dq)
        size = np.linalg.norm(pred, axis=-1)
        rel.append(np.linalg.norm(err - pred, axis=-1) / np.maximum(size, 0.1 * size.max()))
        assert np.max(rel[-1]) <= 1e-4
    ratio = np.max(rel[1]) / np.max(rel[0])
    assert 1.8 <= ratio <= 2.2, ratio  # twice the field, twice the relative difference: second order


def test_bad_thermal_input_raises(geometry):
    with pytest.raises(SimInputError, match="TemperatureField"):
        VirtualMachine(geometry, temperature=1.0)
    vm = VirtualMachine(geometry, temperature=TemperatureField(drift=1e-3))
    for t in ([0.0, 1.0], np.nan, "soon"):
        with pytest.raises(SimInputError, match="time must be"):
            vm.measure(np.zeros((3, 3)), time=t)
    with pytest.raises(kin.ConfigError, match="temperature.gradient"):
        TemperatureField(gradient=(1.0, 2.0))
    vm = VirtualMachine(geometry, temperature=TemperatureField(offset=1.0))
    traj = build_trajectory("line", geometry, dt=vm.model.opt.timestep)
    with pytest.raises(SimInputError, match="quasi-static measurements only"):
        run_trajectory(vm, traj)


@pytest.mark.parametrize("field", [UNIFORM, GRADIENT], ids=["uniform", "gradient"])
def test_the_elastic_frame_holds_each_expansion(geometry, motors, field):
    """The elastic frame's compiled model takes the same thermal edits (each part alpha L dT to 1e-12
    relative, restored exactly), and its weightless equilibrium (hinges straight) carries each
    expansion as the rigid frame does: pivots, reflectors, laser readings."""
    m0, plan, want, tips = _thermal_edit(geometry, field, motors, "elastic")
    ids = plan.ids
    for k in range(len(motors)):
        m = copy.copy(m0)
        plan.write(m, k)
        dl = m.body_pos[ids["leg"]] - m0.body_pos[ids["leg"]]  # the leg body carries its hinge: the root moves
        assert _rel(np.sum(dl * geometry.leg_directions, -1), want["hub"][k]) <= REL
        dr = m.geom_pos[ids["reflector"]] - m0.geom_pos[ids["reflector"]]
        assert _rel(dr[:, 2], want["leg"][k]) <= REL
        ds = m.site_pos[ids["laser"]] - m0.site_pos[ids["laser"]]
        assert _rel(-ds[:, 2], want["mount"][k]) <= REL
        assert _rel(np.linalg.norm(m.jnt_axis[ids["motor"]], axis=-1) - 1.0, want["guide_scale"][k]) <= REL
        plan.restore(m)
        for name in ("body_pos", "jnt_axis", "geom_pos", "site_pos"):
            assert np.array_equal(getattr(m, name), getattr(m0, name)), name
    from sim.statics import equilibria

    vm = VirtualMachine(geometry, frame="elastic", temperature=field)
    for k in (0, 7):
        q = equilibria(vm, motors[k], gravity=False)
        want = _expected(geometry, field, motors[k], tips[k])
        shift = q.pivots[0] - geometry.pivots(motors[k])
        assert _rel(shift[:, 2], want["guide"][0]) <= REL
        refl = np.array([vm.data.geom_xpos[vm.model.geom(f"reflector_{l}").id] for l in kin.LEGS])
        nominal = geometry.dead_distance - geometry.physics.laser_setback - 0.001
        assert _rel(np.linalg.norm(refl - q.tip[0], axis=-1) - nominal, want["hub"][0] + want["leg"][0]) <= REL
        grown = np.linalg.norm(q.pivots[0] - q.tip[0], axis=-1) - q.lasers[0] - geometry.dead_distance
        assert _rel(grown, want["hub"][0] + want["leg"][0] + want["mount"][0]) <= 1e-11
        assert q.loop_residual.max() <= 1e-12 and q.step.max() <= 1e-12
        assert np.max(np.abs(vm.data.qpos[vm.template.layout.elastic.hinge_q])) <= 1e-12  # straight


def test_the_elastic_twin_without_load_is_the_rigid_twin_with_field_and_components(geometry, motors):
    """A temperature field, Table 1's systematic parts and the real guides, joints and lasers on
    both frames: with gravity and force off the elastic frame's equilibrium (hinges straight) is the
    rigid frame's loop closure, tip and readings to 1e-12 m; with gravity on its equilibrium
    closes to 1e-12 m too and sags by the frame's ~0.1 mm. Fails if either edit were missing on
    one frame (the field and the components move the tip by micrometres, checked)."""
    from sim import ComponentErrors
    from sim.statics import equilibria

    field = TemperatureField(offset=0.4, gradient=(0.3, -0.2, 0.5), drift=1e-4)
    pert = Perturbation.draw(geometry, "design", seed=3).with_components(ComponentErrors.draw(geometry, 3))
    times = np.linspace(0.0, 300.0, len(motors))
    rigid = VirtualMachine(geometry, pert, temperature=field).measure(motors, random=False, approach=1, time=times)
    plain = VirtualMachine(geometry, Perturbation.draw(geometry, "design", seed=3)).measure(
        motors, random=False, approach=1)
    assert np.max(np.abs(rigid.tip_true - plain.tip_true)) > 1e-6 and np.max(np.abs(rigid.lasers - plain.lasers)) > 1e-6
    vm = VirtualMachine(geometry, pert, frame="elastic", temperature=field)
    prep = vm.template.prepare(motors)
    from sim.statics import _gravity

    with _gravity(vm.model, False):
        raw, _, _ = vm.engine.measure(prep, random=False, approach=1, time=times)
    assert np.max(np.abs(raw["sensordata"][:, vm.template.layout.tip_sensor:][:, :3] - rigid.tip_true)) <= 1e-12
    assert np.max(np.abs(raw["sensordata"][:, vm.template.layout.las] - rigid.lasers)) <= 1e-12
    assert np.max(np.abs(raw["pivots"] - rigid.pivots_true)) <= 1e-12
    assert raw["residual"].max() <= 1e-12 and raw["step"].max() <= 1e-12
    loaded = equilibria(vm, motors)  # gravity on: the equilibrium with the field and the components
    assert loaded.loop_residual.max() <= 1e-12 and loaded.step.max() <= 1e-12
    assert 5e-5 < np.max(np.linalg.norm(loaded.tip - rigid.tip_true, axis=-1)) < 3e-4
