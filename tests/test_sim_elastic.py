"""The elastic frame of the twin (issue 10, item 2 and 5a): compliance against the closed form of
the tripod and an independent FE model, the static equilibrium, the sag compensation."""

import dataclasses
import json

import numpy as np
import pytest

import kinematics as kin
from errors.compensation import compensated_measure
from errors.compliance import FrameModel, gravity_sag, relative_difference, tip_compliance
from fe_frame import frame_fe
from sim import SimInputError, VirtualMachine, compliance_survey, equilibria, twin_compliance
from sim.elastic import BEND_JOINTS, HINGE_AXES, elastic_legs
from sim.validation import COMPLIANCE_LIMIT, EQUILIBRIUM_LIMIT, elastic_check

FE_LIMIT = 0.02  # twin vs the FE model, relative (spectral norm), every measuring point (issue 10)


@pytest.fixture(scope="module")
def setup(geometry):
    vm = VirtualMachine(geometry, frame="elastic", bearings=False)  # bearings rigid, as the closed form
    z = kin.inverse(geometry, kin.measuring_points(geometry))
    poses = kin.forward(geometry, z)
    frame = FrameModel.from_geometry(geometry, bearings=False, gravity=tuple(vm.model.opt.gravity))
    return vm, z, poses, frame, twin_compliance(vm, z)


@pytest.fixture(scope="module")
def fe(setup):
    _, _, poses, frame, _ = setup
    return np.stack([frame_fe(frame, poses.tip[j], poses.pivots[j], poses.rotation[j]).compliance
                     for j in range(len(poses.tip))])


def test_rigid_frame_is_the_default_and_ignores_a_tip_force(geometry):
    vm = VirtualMachine(geometry)
    assert not vm.elastic and vm.model.njnt == VirtualMachine(geometry, frame="rigid").model.njnt
    assert all(vm.model.joint(i).name[:5] not in ("bend_", "bear_") for i in range(vm.model.njnt))
    z = kin.inverse(geometry, kin.measuring_points(geometry)[:3])
    a = vm.measure(z, random=False, approach=1)
    b = vm.measure(z, random=False, approach=1, tip_force=(0.0, 0.0, 5.0))
    assert np.array_equal(a.tip_true, b.tip_true)
    with pytest.raises(SimInputError, match="frame"):
        VirtualMachine(geometry, frame="bendy")
    with pytest.raises(SimInputError, match="elastic"):
        twin_compliance(vm, z)


def test_twin_compliance_matches_the_closed_form_at_the_30_points(setup):
    vm, z, poses, frame, c_twin = setup
    assert c_twin.shape == (30, 3, 3)
    diff = relative_difference(c_twin, tip_compliance(frame, poses))
    assert np.all(diff <= COMPLIANCE_LIMIT)
    # measured 9.5e-4 about the loaded state (the deformed geometry's second order, ~100 um sag);
    # weightless 3e-8 (the 1 N central differences): the twin's springs are the closed form's
    assert diff.max() < 2e-3
    weightless = relative_difference(twin_compliance(vm, z[:5], gravity=False), tip_compliance(frame, poses)[:5])
    assert weightless.max() < 1e-6
    # symmetric positive definite, as a compliance must be
    assert np.allclose(c_twin, np.swapaxes(c_twin, -1, -2), rtol=0, atol=2e-3 * np.abs(c_twin).max())
    assert np.all(np.linalg.eigvalsh(0.5 * (c_twin + np.swapaxes(c_twin, -1, -2))) > 0)


def test_twin_compliance_matches_the_fe_model_at_the_30_points(setup, fe):
    *_, c_twin = setup
    diff = relative_difference(c_twin, fe)
    assert np.all(diff <= FE_LIMIT)
    assert diff.max() < 2e-3  # measured 9.5e-4 (the loaded state's deformed geometry)


def test_a_five_percent_stiffness_error_fails_both_comparisons(setup):
    vm, z, poses, frame, c_twin = setup
    stiff = dataclasses.replace(frame, tube=dataclasses.replace(frame.tube, youngs_modulus=1.05 * frame.tube.youngs_modulus))
    assert np.all(relative_difference(c_twin, tip_compliance(stiff, poses)) > COMPLIANCE_LIMIT)
    idx = (0, 14, 29)
    fe_off = np.stack([frame_fe(frame, poses.tip[j], poses.pivots[j], poses.rotation[j],
                                stiffness_factor=1.05).compliance for j in idx])
    assert np.all(relative_difference(c_twin[list(idx)], fe_off) > 0.04)


def test_gravity_sag_against_the_closed_form(setup):
    vm, z, poses, frame, _ = setup
    sag = equilibria(vm, z).tip - equilibria(vm, z, gravity=False).tip
    closed = gravity_sag(frame, poses)
    rel = np.linalg.norm(sag - closed, axis=-1) / np.linalg.norm(closed, axis=-1)
    assert rel.max() < 2e-3  # measured 8e-4: the deformed geometry's second order
    norm = np.linalg.norm(sag, axis=-1)
    assert np.all(norm > 50e-6) and np.all(norm < 150e-6)  # measured 76 .. 106 um (steel 30/3 legs)
    assert np.all(sag[:, 2] < 0)  # the tip sinks


def _spring_state(vm, q):
    """Write the hinges' springs of state q into the model (k = 3 EI / L, the reference c(L) g . b),
    independently of sim.equilibrium's own evaluation."""
    import mujoco

    m = vm.model
    legs = elastic_legs(vm.geometry, bearings=vm.template.bearings, gravity=tuple(m.opt.gravity))
    lay = vm.template.layout
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    for i, leg in enumerate(kin.LEGS):
        runner = d.xpos[m.body(f"runner_{leg}").id]
        leg_body = m.body(f"leg_{leg}").id
        root = d.xpos[leg_body] + d.xmat[leg_body].reshape(3, 3) @ m.jnt_pos[m.joint(BEND_JOINTS.format(leg=leg, axis="x")).id]
        free = float(lay.l_home[i] + q[lay.slide_q[i]] - legs.hub_radius)
        assert free == pytest.approx(np.linalg.norm(runner - root) + 0.0, rel=1e-3)
        r_leg = d.xmat[leg_body].reshape(3, 3)
        for axis, _, moved in HINGE_AXES:
            j = m.joint(BEND_JOINTS.format(leg=leg, axis=axis))
            m.jnt_stiffness[j.id] = float(legs.stiffness(free))
            m.qpos_spring[j.qposadr[0]] = float(legs.reference_coefficient(free) * (m.opt.gravity @ (r_leg @ moved)))
    return d


@pytest.mark.parametrize("bearings", [False, True])
def test_static_equilibrium_balances_mujocos_own_forces(geometry, bearings):
    """At each solved state MuJoCo's passive (springs), gravity and the tip force lie in the loops'
    constraint force space on the free DOFs (least squares over the 9 multipliers)."""
    import mujoco

    vm = VirtualMachine(geometry, frame="elastic", bearings=bearings)
    m = vm.model
    saved = m.jnt_stiffness.copy(), m.qpos_spring.copy()
    z = kin.inverse(geometry, kin.measuring_points(geometry)[::6])
    force = np.array([0.4, -0.3, 1.0])
    eq = equilibria(vm, z, tip_force=force)
    assert eq.loop_residual.max() <= EQUILIBRIUM_LIMIT and eq.step.max() <= EQUILIBRIUM_LIMIT
    lay = vm.template.layout
    try:
        for k in range(len(z)):
            d = _spring_state(vm, eq.qpos[k])
            mujoco.mj_forward(m, d)
            applied = np.zeros(m.nv)  # the tip force through MuJoCo's Jacobian at the site
            mujoco.mj_applyFT(m, d, force, np.zeros(3), d.site_xpos[m.site("tip").id], m.body("frame").id, applied)
            q_gen = (d.qfrc_passive + applied - d.qfrc_bias)[lay.free]
            jac = d.efc_J[:9 * m.nv].reshape(9, m.nv)[:, lay.free]
            lam, *_ = np.linalg.lstsq(jac.T, -q_gen, rcond=None)
            residual = np.abs(q_gen + jac.T @ lam).max()
            assert residual < 1e-7 * np.abs(q_gen).max(), (k, residual)
            # a state 1 um off the equilibrium (a hinge turned) is out of balance by far more
            d.qpos[lay.elastic.hinge_q[0, 0]] += 1e-6 / 0.4
            mujoco.mj_forward(m, d)
            q_off = (d.qfrc_passive + applied - d.qfrc_bias)[lay.free]
            jac = d.efc_J[:9 * m.nv].reshape(9, m.nv)[:, lay.free]
            lam, *_ = np.linalg.lstsq(jac.T, -q_off, rcond=None)
            assert np.abs(q_off + jac.T @ lam).max() > 1e3 * residual
    finally:
        m.jnt_stiffness[:], m.qpos_spring[:] = saved


def test_bearings_add_their_compliance(geometry):
    z = kin.inverse(geometry, kin.measuring_points(geometry)[:4])
    rigid = compliance_survey(geometry, z, force=(0.0, 0.0, 1.0), bearings=False)
    soft = compliance_survey(geometry, z, force=(0.0, 0.0, 1.0), bearings=True)
    assert np.all(relative_difference(soft.compliance, soft.compliance_analytic) <= COMPLIANCE_LIMIT)
    assert np.all(np.linalg.norm(soft.compliance, 2, axis=(-2, -1)) > np.linalg.norm(rigid.compliance, 2, axis=(-2, -1)))
    # the probe's deflection under 1 N against C F of the closed form (measured 1.2e-3 relative: the
    # loaded state's deformed geometry, as the compliance's)
    err = np.linalg.norm(rigid.probe_deflection - rigid.probe_deflection_analytic, axis=-1)
    assert np.all(err <= 3e-3 * np.linalg.norm(rigid.probe_deflection_analytic, axis=-1))
    import json

    d = json.loads(json.dumps(soft.to_dict()))
    assert d["bearings"] is True and np.array_equal(d["compliance"], soft.compliance)
    assert np.array_equal(d["loaded"]["qpos"], soft.loaded.qpos) and d["loaded"]["seconds"] > 0


def test_elastic_check_passes_and_the_compensation_works(geometry):
    e = elastic_check(geometry, configurations=12, seed=3)
    assert e.compliance_passed and e.equilibrium_passed and e.compensation_passed and e.passed
    for mode in ("paper", "mechanism", "fused"):
        # the angle modes see the sag at first order: tens of um before, < 1 % of it after
        assert np.nanmax(e.uncompensated[mode]) > 20e-6
        assert np.nanmax(e.compensation_ratio(mode)) <= 0.01
    assert np.nanmax(e.uncompensated["encoder"]) < 1e-8  # second order only
    d = e.to_dict()
    assert d["passed"] and d["compensation"]["probing_force_N"] == geometry.probe.probing_force


def test_the_paper_mode_compensation_is_within_one_percent_of_the_deflection_where_its_gain_is_high(geometry):
    """The compensation's fixed point (the angles at the estimate they move) contracts by ~ the mode's
    gain times the angle change per pass: at the paper mode's highest gains below its limit two passes
    leave more than 1 % of the tip's deflection, the converged compensation (the default) well under."""
    vm = VirtualMachine(geometry, frame="elastic")
    z = kin.random_configurations(geometry, np.random.default_rng(0), 3000)
    rigid = kin.forward(geometry, z, strict=False, check_limits=False)
    gain = kin.measure(geometry, rigid.motors, rigid.lengths, mode="paper", strict=False).gain
    pick = np.argsort(np.where(gain < kin.PAPER_GAIN_LIMIT, gain, 0.0))[-6:]
    assert gain[pick].min() > 80
    z = z[pick]
    loaded, free = equilibria(vm, z), equilibria(vm, z, gravity=False)
    deflection = np.linalg.norm(loaded.tip - free.tip, axis=-1)
    lengths = kin.lengths_from_lasers(geometry, loaded.lasers)
    frame = FrameModel.from_geometry(geometry, gravity=tuple(vm.model.opt.gravity))

    def ratio(**kw):
        est = compensated_measure(geometry, loaded.encoders, lengths, mode="paper", frame=frame, strict=False, **kw)
        return np.linalg.norm(est.tip - loaded.tip, axis=-1) / deflection

    assert np.max(ratio()) <= 0.01
    assert np.max(ratio(iterations=2)) > 0.01  # not converged: the check would fail


def test_a_compensation_with_a_wrong_modulus_fails_the_one_percent(geometry):
    vm = VirtualMachine(geometry, frame="elastic")
    g = tuple(vm.model.opt.gravity)
    z = kin.inverse(geometry, kin.measuring_points(geometry)[::3])
    loaded, free = equilibria(vm, z), equilibria(vm, z, gravity=False)
    sag = np.linalg.norm(loaded.tip - free.tip, axis=-1)
    lengths = kin.lengths_from_lasers(geometry, loaded.lasers)
    right = FrameModel.from_geometry(geometry, gravity=g)
    wrong = dataclasses.replace(right, tube=dataclasses.replace(right.tube, youngs_modulus=1.05 * right.tube.youngs_modulus))
    for mode in ("mechanism",):
        est = [compensated_measure(geometry, loaded.encoders, lengths, mode=mode, frame=f, strict=False).tip
               for f in (right, wrong)]
        res = [np.linalg.norm(t - loaded.tip, axis=-1) for t in est]
        unc = np.linalg.norm(kin.measure(geometry, loaded.encoders, lengths, mode=mode, strict=False).tip - loaded.tip,
                             axis=-1)
        ok = np.isfinite(unc) & np.isfinite(res[0]) & np.isfinite(res[1])
        ratio = [r[ok] / np.maximum(sag[ok], unc[ok]) for r in res]
        assert ratio[0].max() <= 0.01
        assert ratio[1].max() > 0.01, mode  # 5 % of the deflection is left


def test_bad_input_to_the_statics(geometry, setup):
    from sim import leg_shapes, machine_spec
    from sim.machine import frame_variant

    vm, z, *_ = setup
    with pytest.raises(SimInputError, match="force"):
        compliance_survey(geometry, z[:1], force=(0.0, 1.0), vm=vm)
    with pytest.raises(SimInputError, match="tip_force"):
        equilibria(vm, z[:1], tip_force=(0.0, np.nan, 0.0))
    with pytest.raises(SimInputError, match="motors"):
        equilibria(vm, [[0.0, 0.0]])
    eq = equilibria(vm, z[:1])
    with pytest.raises(SimInputError, match="magnification"):
        leg_shapes(vm, eq, eq, 0.0)
    with pytest.raises(SimInputError, match="hinges"):  # a rigid spec cannot become elastic
        frame_variant(machine_spec(geometry), "elastic", False)


def test_leg_shapes_start_at_the_magnified_sag_and_bend_as_cantilevers(setup):
    from sim import leg_shapes

    vm, z, *_ = setup
    loaded, free = equilibria(vm, z[:3]), equilibria(vm, z[:3], gravity=False)
    m = 500.0
    shapes, straight = leg_shapes(vm, loaded, free, m), leg_shapes(vm, free, free, m)
    sag = loaded.tip - free.tip
    assert shapes.shape == (3, 3, 17, 3)
    assert np.allclose(shapes[:, :, 0], (free.tip + m * sag)[:, None], rtol=0, atol=1e-12)
    assert np.allclose(straight[:, :, 0], free.tip[:, None], rtol=0, atol=1e-12)
    # the weightless legs are straight lines from the apex to the pivots
    ends = straight[:, :, -1]
    assert np.allclose(ends, free.pivots, rtol=0, atol=1e-9)
    # the loaded shapes leave the straight line (bending) by far more than rounding
    line = shapes[:, :, :1] + np.linspace(0, 1, 17)[None, None, :, None] * (shapes[:, :, -1:] - shapes[:, :, :1])
    assert np.abs(shapes - line).max() > 1e-4


def test_a_twin_with_a_five_percent_softer_tube_fails_against_the_nominal_closed_form(geometry, setup):
    """The twin built from a machine file whose tubes are 5 % softer: its own closed form agrees,
    the nominal one is ~5 % off (the comparison sees the twin's stiffness, not only the model's)."""
    *_, frame, _ = setup
    ph = geometry.physics
    soft = dataclasses.replace(geometry, physics=dataclasses.replace(
        ph, legs=dataclasses.replace(ph.legs, youngs_modulus=ph.legs.youngs_modulus / 1.05)))
    vm = VirtualMachine(soft, frame="elastic", bearings=False)
    z = kin.inverse(geometry, kin.measuring_points(geometry)[::10])
    poses = kin.forward(geometry, z)
    c = twin_compliance(vm, z)
    own = FrameModel.from_geometry(soft, bearings=False, gravity=tuple(vm.model.opt.gravity))
    assert np.all(relative_difference(c, tip_compliance(own, poses)) <= COMPLIANCE_LIMIT)
    assert np.all(relative_difference(c, tip_compliance(frame, poses)) > COMPLIANCE_LIMIT)


def test_a_bad_tip_force_is_refused_on_either_frame():
    """tip_force: finite, (3,) or (n, 3) N; anything else a SimInputError naming it (not numpy's error)."""
    from sim import SimInputError, VirtualMachine

    vm = VirtualMachine()  # the rigid frame carries a force without deforming, but checks it alike
    for bad in ([0.0, 1.0], "abc", [0.0, 0.0, float("nan")], np.zeros((2, 3))):
        with pytest.raises(SimInputError, match="tip_force"):
            vm.measure(np.zeros(3), random=False, tip_force=bad)
    assert vm.measure(np.zeros(3), random=False, tip_force=[0.0, 0.0, 1.0]).tip_true.shape == (3,)


@pytest.fixture(scope="module")
def elastic_columns(geometry):
    from sim.validation import elastic_column_check

    return elastic_column_check(geometry, points=kin.measuring_points(geometry)[::2])


def test_the_elastic_terms_columns_match_twins_with_other_tubes(geometry, elastic_columns):
    """Twins with E 1 % low and the wall 10 um thinner, compensated with the nominal model: the
    change of each compensated mode's error is the column times the parameter within 3 %; the
    encoder mode's (a zero column) within its second-order bound."""
    from errors import COMPENSATED_MODES
    from sim.validation import ELASTIC_COLUMN_DELTA, ELASTIC_COLUMN_LIMIT

    c = elastic_columns
    assert c.passed and c.limit == ELASTIC_COLUMN_LIMIT == 0.03 and c.delta == ELASTIC_COLUMN_DELTA
    for mode in COMPENSATED_MODES:
        for name in ("dE_rel", "dwall"):
            assert c.worst[mode][name] <= 0.03 and c.change_max[mode][name] > 1e-9, (mode, name)
    assert c.column_max["encoder"] == {"dE_rel": 0.0, "dwall": 0.0}
    assert max(c.change_max["encoder"].values()) < 1e-10  # second order: hundredths of a nanometre
    assert c.points_used["mechanism"] == 15 and 0 < c.points_used["paper"] <= 15
    d = json.loads(json.dumps(c.to_dict()))
    assert d["passed"] and d["delta"]["dwall"] == 10e-6


def test_a_wrong_elastic_column_fails_the_twin_check(geometry):
    from errors import INDEX, jacobian
    from sim.validation import elastic_column_check

    def scaled(factor, mode_only=None):
        def fn(state, *, mode, **kw):
            j = jacobian(state, mode=mode, **kw).copy()
            if mode_only is None or mode == mode_only:
                j[..., INDEX.elastic] *= factor
                if mode == "encoder":  # give the zero column something: 10 % of the mechanism mode's
                    j[..., INDEX.elastic] = 0.1 * jacobian(state, mode="mechanism")[..., INDEX.elastic]
            return j
        return fn

    pts = kin.measuring_points(geometry)[::5]
    wrong = elastic_column_check(geometry, points=pts, jacobian_fn=scaled(1.1))  # every column 10 % too large
    assert not wrong.passed
    failed = {(m, p) for m, v in wrong.passed_by_parameter.items() for p, ok in v.items() if not ok}
    assert failed == {(m, p) for m in ("encoder", "paper", "mechanism", "fused") for p in ("dE_rel", "dwall")}
