"""The real guides, joints and lasers (issue 10 item 4): seeded profiles, the machine file's
sections, the twin's per-configuration hook, the error model's columns and the budget's shares."""

import copy
import math
import tomllib

import numpy as np
import pytest

from errors import (COMPONENT_PARAMETER_NAMES, EXTRA_SOURCES, INDEX, N_PARAMETERS, PARAMETER_NAMES, SOURCE_SETS,
                    InputError, InputModel, NominalState, analytic_model, error_budget, component_folding_map, jacobian)
from kinematics import InputError as KinematicsInputError
from kinematics import (ConfigError, Profile, default_machine_path, geometry_from_dict, geometry_to_toml,
                        guide_frames, inverse, laser_readings, measuring_points, mean_square_wavenumber)
from sim import ALL_SOURCES, COMPONENT_SOURCES, SOURCES, ComponentErrors, Perturbation, SimInputError, VirtualMachine
from sim.validation import COLUMN_TOLERANCE, column_check, realised_inputs


@pytest.fixture(scope="module")
def machine_dict():
    with open(default_machine_path(), "rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def points(geometry):
    return measuring_points(geometry)


def _with(data, path, value=None, delete=False):
    d = copy.deepcopy(data)
    *head, last = path.split(".")
    node = d
    for k in head:
        node = node[k]
    if delete:
        del node[last]
    else:
        node[last] = value
    return d


# ---- profiles -------------------------------------------------------------------------------
def test_profile_draw_is_reproducible_per_seed():
    a = Profile.draw(np.random.default_rng(5), [1e-6, 2e-6], (0.06, 0.42), 8)
    b = Profile.draw(np.random.default_rng(5), [1e-6, 2e-6], (0.06, 0.42), 8)
    c = Profile.draw(np.random.default_rng(6), [1e-6, 2e-6], (0.06, 0.42), 8)
    x = np.linspace(-0.15, 0.15, 7)
    assert np.array_equal(a(x), b(x)) and a.to_dict() == b.to_dict()
    assert not np.allclose(a(x), c(x))


def test_profile_statistics_are_the_stated_amplitude_and_wavelength():
    """Over many draws: E f^2 = sigma^2 and E |f'|^2 = sigma^2 E|k|^2 (the module's two statistics),
    within 5 standard errors of the sample."""
    rng = np.random.default_rng(11)
    sigma, band, n = np.array([1.0, 3.0]), (0.06, 0.42), 4000
    draws = [Profile.draw(rng, sigma, band, 8) for _ in range(n)]
    f = np.array([p(np.array([0.037]))[0] for p in draws])  # (n, 2)
    g = np.array([p.gradient(np.array([0.037]))[0, :, 0] for p in draws])
    for values, expect in ((f**2, sigma**2), (g**2, sigma**2 * mean_square_wavenumber(band))):
        mean, se = values.mean(axis=0), values.std(axis=0) / math.sqrt(n)
        assert np.all(np.abs(mean - expect) < 5 * se), (mean, expect, se)
        assert np.all(se < 0.05 * expect)  # the test has the power to see a 25 % error


def test_profile_gradient_is_the_derivative():
    p = Profile.draw(np.random.default_rng(3), [1.0, 2.0, 0.5], (0.2, 1.0), 6, dim_in=3)
    x, h = np.array([0.1, -0.2, 0.3]), 1e-6
    fd = np.stack([(p(x + h * e) - p(x - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
    np.testing.assert_allclose(p.gradient(x), fd, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("kw, match", [
    (dict(wavelengths=(0.0, 0.4)), "wavelengths"),
    (dict(wavelengths=(-0.1, 0.4)), "wavelengths"),
    (dict(wavelengths=(0.5, 0.1)), "wavelengths"),
    (dict(wavelengths=(0.1, math.nan)), "wavelengths"),
    (dict(terms=0), "terms"),
    (dict(sigma=-1.0), "sigma"),
])
def test_bad_profile_input_raises(kw, match):
    args = dict(sigma=1.0, wavelengths=(0.1, 0.4), terms=4) | kw
    with pytest.raises(KinematicsInputError, match=match):
        Profile.draw(np.random.default_rng(0), args["sigma"], args["wavelengths"], args["terms"])
    with pytest.raises(KinematicsInputError):
        mean_square_wavenumber((0.0, 1.0))


# ---- machine file -----------------------------------------------------------------------------
@pytest.mark.parametrize("path, value, key", [
    ("guides.straightness_wavelength_m", [0.0, 0.42], "guides.straightness_wavelength_m"),
    ("guides.straightness_wavelength_m", [0.42, 0.06], "guides.straightness_wavelength_m"),
    ("guides.angular_wavelength_m", [-0.06, 0.42], "guides.angular_wavelength_m"),
    ("guides.straightness_m", -5e-6, "guides.straightness_m"),
    ("guides.pitch_arcsec", "16.5", "guides.pitch_arcsec"),
    ("guides.abbe_offset_m", [0.075, 0.0], "guides.abbe_offset_m"),
    ("guides.terms", 0, "guides.terms"),
    ("guides.colour", "red", "guides.colour"),  # unknown key
    ("joints.runout_wavelength_deg", [0.0, 60.0], "joints.runout_wavelength_deg"),
    ("joints.runout_m", math.inf, "joints.runout_m"),
    ("lasers.linearity.measuring_range_m", 0.0, "lasers.linearity.measuring_range_m"),
    ("lasers.linearity.wavelength_m", [0.05], "lasers.linearity.wavelength_m"),
    ("lasers.linearity.model", 1302, "lasers.linearity.model"),
])
def test_bad_component_sections_raise_config_error_naming_the_key(machine_dict, path, value, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as info:
        geometry_from_dict(_with(machine_dict, path, value))
    assert info.value.key == key


@pytest.mark.parametrize("path", ["guides.pitch_arcsec", "joints.runout_m", "lasers.linearity.linearity_m"])
def test_a_missing_component_key_is_named(machine_dict, path):
    with pytest.raises(ConfigError) as info:
        geometry_from_dict(_with(machine_dict, path, delete=True))
    assert info.value.key == path


def test_components_round_trip_through_the_machine_file(geometry):
    g = geometry_from_dict(tomllib.loads(geometry_to_toml(geometry)))
    assert g.components == geometry.components and not g.components.empty
    c = geometry.components  # the machine file's values, in SI
    assert c.guides.straightness == 5.0e-6 and c.joints.runout == 2.0e-6 and c.linearity.linearity == 400.0e-6
    assert c.guides.pitch == pytest.approx(16.5 * math.pi / 648000)
    assert c.joints.wavelength == pytest.approx((math.radians(10.0), math.radians(60.0)))


# ---- the twin's draw and hook ------------------------------------------------------------------
def test_component_draws_are_reproducible_per_seed(geometry):
    z = inverse(geometry, measuring_points(geometry)[:5])
    a, b, c = (ComponentErrors.draw(geometry, s) for s in (7, 7, 8))
    assert a.to_dict() == b.to_dict() and a.to_dict() != c.to_dict()
    w = np.array([[0.1, -0.05, 0.2]])
    for x, y in ((a, b), (a, c)):
        same = x is a and y is b
        for u, v in ((x.guide(z)[0], y.guide(z)[0]), (x.runout(w), y.runout(w)),
                     (x.linearity(z + 0.3), y.linearity(z + 0.3))):
            assert np.array_equal(u, v) == same
    # one source's profiles do not depend on which others are drawn
    alone = ComponentErrors.draw(geometry, 7, ("runout",))
    assert alone.sources == ("runout",) and np.array_equal(alone.runout(w), a.runout(w))
    # through Perturbation.draw: Table 1's injections unchanged when the components are added
    p0 = Perturbation.draw(geometry, "actual", seed=3)
    p1 = Perturbation.draw(geometry, "actual", seed=3, sources=ALL_SOURCES)
    p2 = Perturbation.draw(geometry, "actual", seed=3, sources=ALL_SOURCES)
    assert p0.components is None and p1.components.sources == COMPONENT_SOURCES
    assert [i.to_dict() for i in p0.injections] == [i.to_dict() for i in p1.injections]
    assert p1.to_dict() == p2.to_dict()
    assert set(ALL_SOURCES) == set(SOURCES) | set(COMPONENT_SOURCES)


def test_bad_component_draws_raise(geometry):
    with pytest.raises(SimInputError, match="unknown component source"):
        ComponentErrors.draw(geometry, 0, ("wobble",))
    with pytest.raises(SimInputError, match="scale"):
        ComponentErrors.draw(geometry, 0, scale={"runout": -1.0})
    with pytest.raises(SimInputError, match="unknown error source"):
        Perturbation.draw(geometry, "actual", seed=0, sources=("es", "wobble"))
    bare = geometry.with_changes(components=type(geometry.components)())
    with pytest.raises(SimInputError, match=r"\[guides\]"):
        ComponentErrors.draw(bare, 0, ("straightness",))
    with pytest.raises(SimInputError, match="ComponentErrors"):
        Perturbation.none().with_components("guides")
    two = Perturbation.none().with_components(ComponentErrors.draw(geometry, 0))
    with pytest.raises(Exception, match="both carry components"):
        two + two


@pytest.fixture(scope="module")
def nominal_run(geometry, points):
    z = inverse(geometry, points[:8])
    return z, VirtualMachine(geometry).measure(z, random=False, approach=1)


def _run(geometry, z, comp):
    return VirtualMachine(geometry, Perturbation.none().with_components(comp)).measure(z, random=False, approach=1)


def test_the_twin_moves_the_pivots_by_the_guides(geometry, nominal_run):
    """Straightness and pitch/yaw: the pivots move by exactly the carriage's offset at each
    configuration's motor coordinates; pitch and yaw move it along the motor path by the Abbe
    arm times the angle (-a_r pitch + a_t yaw), across it only to second order."""
    z, q0 = nominal_run
    comp = ComponentErrors.draw(geometry, 21, ("straightness", "pitch_yaw"))
    q = _run(geometry, z, comp)
    piv, _ = comp.guide(q.encoders)
    np.testing.assert_allclose(q.pivots_true - q0.pivots_true, piv, rtol=0, atol=1e-13)
    assert np.max(np.abs(piv)) > 1e-6  # micrometres: a real effect
    angles = comp.guide_values(q.encoders)["pitch_yaw"]  # (n, 3, 2)
    only = ComponentErrors.draw(geometry, 21, ("pitch_yaw",))
    d = only.guide(q.encoders)[0]
    a_r, a_t, _ = geometry.components.guides.abbe_offset
    ez = guide_frames(geometry)[:, :, 2]
    along = np.einsum("nic,ic->ni", d, ez)
    abbe = -a_r * angles[..., 0] + a_t * angles[..., 1]
    theta = np.linalg.norm(angles, axis=-1)
    assert np.all(np.abs(along - abbe) <= 0.5 * theta**2 * math.hypot(a_r, a_t) + 1e-18)
    assert np.max(np.abs(abbe)) > 1e-6


def test_the_twin_realises_run_out_and_linearity(geometry, nominal_run):
    """Run-out: each pivot moved by its joint's run-out at the rotation the solve found (the
    fixed point), not at home; linearity: each reading off by the profile at that reading."""
    z, q0 = nominal_run
    comp = ComponentErrors.draw(geometry, 22, ("runout", "linearity"))
    q = _run(geometry, z, comp)
    real = realised_inputs(geometry, q, Perturbation.none().with_components(comp))
    shift = q.pivots_true - q0.pivots_true
    np.testing.assert_allclose(shift, -real[:, INDEX.runout], rtol=0, atol=1e-10)
    at_home = comp.runout(np.zeros(3))
    assert np.max(np.abs(shift - at_home)) > 100 * 1e-10  # the rotation matters: the fixed point is needed
    true_reading = laser_readings(geometry, np.linalg.norm(q.pivots_true - q.tip_true[:, None], axis=-1))
    np.testing.assert_allclose(q.lasers - true_reading, comp.linearity(true_reading), rtol=0, atol=1e-13)
    assert np.max(np.abs(q.lasers - true_reading)) > 10e-6


# ---- the error model ---------------------------------------------------------------------------
def test_abbe_columns_of_the_folding_map(geometry):
    """gp_i, gy_i move pivot i along its motor path by -a_r, a_t per radian: the encoder's Abbe error."""
    f = component_folding_map(geometry)
    cols = {int(k): n for n, k in enumerate(INDEX.components)}
    a_r, a_t, _ = geometry.components.guides.abbe_offset
    ez = guide_frames(geometry)[:, :, 2]
    for i in range(3):
        np.testing.assert_allclose(f[3 * i:3 * i + 3, cols[int(INDEX.angles[i, 0])]], -a_r * ez[i], atol=1e-15)
        np.testing.assert_allclose(f[3 * i:3 * i + 3, cols[int(INDEX.angles[i, 1])]], a_t * ez[i], atol=1e-15)
        assert f[9 + i, cols[int(INDEX.linearity[i])]] == 1.0


def test_every_component_column_agrees_with_the_twin(geometry, points):
    """Each component parameter injected alone on the twin as its seeded profile (finite
    difference of the physics) against its analytic Jacobian column, both modes."""
    check = column_check(geometry, points[:8])
    for mode in ("encoder", "paper"):
        for name in COMPONENT_PARAMETER_NAMES:
            assert check.passed_by_parameter[mode][name], (mode, name, check.worst[mode][name])
        moving = [n for n in COMPONENT_PARAMETER_NAMES if not check.zero_column[mode][n]]
        assert max(check.worst[mode][n] for n in moving) <= COLUMN_TOLERANCE
    assert not any(check.zero_column["encoder"][n] for n in COMPONENT_PARAMETER_NAMES)


def test_a_wrong_component_column_fails_the_check(geometry, points):
    def wrong(state, mode="encoder"):
        j = jacobian(state, mode=mode).copy()
        j[..., INDEX.angles[1, 0]] *= -1.0  # gp_b: the Abbe arm on the wrong side
        j[..., INDEX.runout[0]] = j[..., INDEX.runout[0][[1, 0, 2]]]  # rox_a and roy_a swapped
        return j

    check = column_check(geometry, points[:8], modes=("encoder",), jacobian_fn=wrong)
    failed = [p for p, ok in check.passed_by_parameter["encoder"].items() if not ok]
    assert failed == ["gp_b", "rox_a", "roy_a"] and not check.passed


def test_sources_all_adds_the_components_and_table_keeps_the_paper(geometry, points):
    assert SOURCE_SETS == ("table", "all") and "components" in EXTRA_SOURCES
    state = NominalState.from_tips(geometry, points[:6])
    for values in ("design", "actual"):
        table = InputModel.from_table(geometry, values)
        full = InputModel.from_table(geometry, values, sources="all")
        assert np.all(table.epsilon[INDEX.components] == 0) and table.extra_sources == ()
        assert set(COMPONENT_SOURCES) <= set(full.extra_sources)  # with the other groups' (thermal)
        assert np.array_equal(full.epsilon[INDEX.paper], table.epsilon[INDEX.paper])
        assert np.all(full.epsilon[INDEX.components] > 0)
        # the AM of all = the table's + the later groups' own J A J^T (independent sources)
        j = jacobian(state)
        later = np.r_[INDEX.thermal, INDEX.components, INDEX.elastic]
        jc = j[..., later]
        own = np.einsum("nik,k,njk->nij", jc, full.sigma[later] ** 2, jc)
        np.testing.assert_allclose(analytic_model(state, full).covariance,
                                   analytic_model(state, table).covariance + own, rtol=1e-12, atol=1e-24)
    with pytest.raises(InputError, match="sources"):
        InputModel.from_table(geometry, "actual", sources="some")
    bare = geometry.with_changes(components=type(geometry.components)())
    bare_all = InputModel.from_table(bare, "actual", sources="all").epsilon  # no components' sources
    assert not np.any(bare_all[INDEX.components])
    others = np.r_[INDEX.thermal, INDEX.elastic]  # the other groups' sources
    np.testing.assert_array_equal(np.delete(bare_all, others),
                                  np.delete(InputModel.from_table(bare, "actual").epsilon, others))


def test_budget_shares_with_all_sources(geometry):
    """The new sources' shares in the budget: every one present, the shares add to 1, the AM still
    agrees with the MC; with the default sources the components have no share."""
    b = error_budget(geometry, values="actual", points=10, trials=4000, sources="all", seed=1)
    share = b.significance.shares("source")
    assert set(COMPONENT_SOURCES) <= set(share) and sum(share.values()) == pytest.approx(1.0, rel=1e-12)
    assert all(share[s] > 0 for s in COMPONENT_SOURCES)
    # the volumetric share of each source: its own AM variance over the total, from the Jacobian
    j = b.am.jacobian
    ok = b.am.first_order_ok
    total = np.trace(b.am.covariance[ok], axis1=-2, axis2=-1).sum()
    for s in COMPONENT_SOURCES:
        var = (b.inputs.source_epsilon[s] / 3) ** 2  # normal: sigma = epsilon / 3
        own = np.einsum("nik,k->", j[ok] ** 2, var)
        assert share[s] == pytest.approx(own / total, rel=1e-9)
    assert ok.sum() >= 8 and np.all(np.abs(b.mc.sigma[ok] - b.am.sigma[ok]) < 5 * b.mc.sigma_se[ok])
    t = error_budget(geometry, values="actual", points=10, trials=200, seed=1)
    assert not set(COMPONENT_SOURCES) & set(t.significance.shares("source"))
    assert len(PARAMETER_NAMES) == N_PARAMETERS


# ---- the paper's calibration on this twin -------------------------------------------------------
def test_paper_procedure_path_residual_is_the_guides_straightness(geometry):
    """§5.4's "error in p_i" on a twin whose only error is its guides' straightness, measured by a
    master CMM of 5 nm (so its noise is negligible): the residual sd of the CMM's pivots about the
    fitted paths is the straightness profile's own residual about a line at the procedure's
    heights, per leg and axis; the nominal twin's is the CMM noise alone."""
    from sim import MasterCMM
    from sim.calibration import PAPER_FIGURES, SimMachine, paper_procedure

    def machine(pert):
        m = SimMachine(geometry, pert, seed=5)
        m.master = MasterCMM(accuracy=5e-9, seed=6)
        m.sigma_cmm = m.master.sigma
        return m

    comp = ComponentErrors.draw(geometry, 31, ("straightness",))
    twin = machine(Perturbation.none().with_components(comp))
    res = paper_procedure(twin)
    lo, hi = geometry.motor_stroke
    zs = np.linspace(0.6 * lo + 0.4 * 0.10, 0.6 * hi - 0.4 * 0.10, 6)  # paper_procedure's heights (defaults)
    _, ball = comp.guide(np.repeat(zs[:, None], 3, axis=1))
    design = np.column_stack([np.ones_like(zs), zs])
    expect = np.zeros((3, 2))
    for i in range(3):
        xy = ball[:, i, :2]
        resid = xy - design @ np.linalg.lstsq(design, xy, rcond=None)[0]
        expect[i] = np.sqrt(np.sum(resid**2, axis=0) / (len(zs) - 2))
    assert np.min(expect) > 1e-7  # far above the CMM's noise
    # to the CMM's noise: an sd of 4 residuals moves by about its sigma (~1 nm)
    np.testing.assert_allclose(res.path_residual_sd, expect, rtol=1e-3, atol=2 * twin.sigma_cmm)
    nominal = paper_procedure(machine(Perturbation.none()))
    assert np.max(nominal.path_residual_sd) < 1e-8
    c = res.comparison()
    np.testing.assert_allclose(c["path_residual_sd_m"], res.path_residual_sd)
    np.testing.assert_allclose(c["paper"]["path_residual_sd_m"], PAPER_FIGURES["path_residual_sd_m"])
    np.testing.assert_allclose(c["ratio"]["dead_distance_sd"],
                               res.dead_distance_sigma / np.array(PAPER_FIGURES["dead_distance_sd_m"]))


def test_calibrate_json_has_the_paper_comparison(capsys):
    import json

    from scripts.cli import main

    assert main(["calibrate", "--sources", "all", "--seed", "2", "--poses", "30", "--held-out", "40", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    c = d["paper_comparison"]
    assert d["sources"] == "all" and d["perturbation"]["components"]["sources"] == list(COMPONENT_SOURCES)
    assert np.shape(c["path_residual_sd_m"]) == (3, 2) and np.shape(c["dead_distance_sd_m"]) == (3,)
    assert np.all(np.array(c["path_residual_sd_m"]) > 0) and np.all(np.array(c["dead_distance_sd_m"]) > 0)
    np.testing.assert_allclose(np.array(c["ratio"]["path_residual_sd"]) * np.array(c["paper"]["path_residual_sd_m"]),
                               c["path_residual_sd_m"])


def test_a_dynamic_run_refuses_components(geometry):
    from kinematics import home_pose
    from sim import build_trajectory, run_trajectory

    home = home_pose(geometry).tip
    tr = build_trajectory("line", geometry, 0.1, 0.001, start=home, end=home + [0.001, 0, 0])
    vm = VirtualMachine(geometry, Perturbation.none().with_components(ComponentErrors.draw(geometry, 0)))
    with pytest.raises(SimInputError, match="dynamic run"):
        run_trajectory(vm, tr)


def test_the_components_sigma_is_the_twins_under_a_uniform_table(geometry):
    """The twin draws the components' profiles with sigma = epsilon / 3 whatever Table 1's
    distribution: the error model gives them the same sigma when the column is marked uniform."""
    import dataclasses

    from kinematics import standard_uncertainty

    uniform = geometry.with_changes(error_tables={k: dataclasses.replace(t, distribution="uniform")
                                                  for k, t in geometry.error_tables.items()})
    for values in ("design", "actual"):
        normal = InputModel.from_table(geometry, values, sources="all")
        flat = InputModel.from_table(uniform, values, sources="all")
        assert flat.distribution == "uniform"
        np.testing.assert_allclose(flat.sigma[INDEX.components], normal.sigma[INDEX.components], rtol=1e-15)
        eps = geometry.components.linearity.linearity
        assert flat.sigma[INDEX.linearity[0]] == pytest.approx(standard_uncertainty(eps), rel=1e-15)


def test_on_the_elastic_frame_each_joint_runs_out_at_its_runners_rotation(geometry, nominal_run):
    """Under gravity each leg bends (~0.3 mrad): its joint turns with its runner, not with the frame.
    The pivots move by each joint's run-out at its own runner's rotation (the leg body's world
    orientation from home), to the fixed point's tolerance; the frame's rotation alone would be off
    by about a nanometre (measured 1.4-1.5 nm at three of the points, bends 0.13-0.16 mrad)."""
    from kinematics import LEGS
    from sim.components import rotation_vector
    from sim.quaternions import quat_multiply

    z = nominal_run[0][:3]
    comp = ComponentErrors.draw(geometry, 22, ("runout",))
    conj = np.array([1.0, -1.0, -1.0, -1.0])
    for k in range(len(z)):
        base = VirtualMachine(geometry, frame="elastic")
        vm = VirtualMachine(geometry, Perturbation.none().with_components(comp), frame="elastic")
        q0 = base.measure(z[k], random=False, approach=1)
        q = vm.measure(z[k], random=False, approach=1)
        m, d = vm.model, vm.data
        home = m.qpos0[vm.template.layout.frame_q + 3:vm.template.layout.frame_q + 7]
        legs = [m.body(f"leg_{leg}").id for leg in LEGS]
        runner = np.stack([rotation_vector(quat_multiply(d.xquat[b], quat_multiply(home, m.body_quat[b]) * conj))
                           for b in legs])
        frame = rotation_vector(quat_multiply(d.qpos[vm.template.layout.frame_q + 3:][:4], home * conj))
        shift = q.pivots_true - q0.pivots_true
        np.testing.assert_allclose(shift, comp.joint_runout(runner), rtol=0, atol=1e-13)
        assert np.max(np.abs(shift - comp.runout(frame))) > 5e-10
        assert np.max(np.abs(runner - frame)) > 5e-5  # the legs' bend
