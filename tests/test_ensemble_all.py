"""The ensemble check with the sources beyond Table 1 (issue 10, item 5d): machines that also hold
their guides, joints and lasers and stand in a temperature field, judged against
``InputModel.from_table(..., sources="all")`` by the same rule; and wrong models failing it."""

import numpy as np
import pytest

from errors import INDEX, InputModel, NominalState, jacobian
from kinematics import inverse, measuring_points
from sim import SimInputError, task_seeds
from sim.validation import ensemble_check, ensemble_errors, ensemble_inputs, machine_errors, machine_temperature

MACHINES = 80
GUIDES_AND_JOINTS = ("straightness", "pitch_yaw", "runout")


@pytest.fixture(scope="module")
def tips(geometry):
    return measuring_points(geometry)[::5]  # 6 points


@pytest.fixture(scope="module")
def all_actual(geometry, tips):
    """80 machines, actual values, every source."""
    return ensemble_errors(geometry, inverse(geometry, tips), values="actual", machines=MACHINES, seed=0, sources="all")


@pytest.fixture(scope="module")
def guides_design(geometry, tips):
    """80 machines, design values, every source but the lasers' linearity."""
    return ensemble_errors(geometry, inverse(geometry, tips), values="design", machines=MACHINES, seed=0,
                           sources="all", components=GUIDES_AND_JOINTS)


def _check(geometry, tips, values, errors, inputs=None, components=None):
    return ensemble_check(geometry, tips, values=values, machines=MACHINES, seed=0, mc_trials=2000, sources="all",
                          components=components, inputs=inputs, errors=errors)


def test_all_sources_pass_and_wrong_linearity_or_no_components_fail(geometry, tips, all_actual):
    """With every source the lasers' linearity holds 98 % of the AM's variance: the check sees it
    wrong (doubled: sigma_AM ~ 2x; halved in the model: ~0.5x) and the components left out of the AM
    altogether (the Table 1 model on these machines: sigma_sim/sigma_AM ~ 8)."""
    right = _check(geometry, tips, "actual", all_actual)
    assert right.passed and right.sources == "all"
    assert right.to_dict()["sources"] == "all"
    model = InputModel.from_table(geometry, "actual", sources="all")
    assert np.array_equal(right.am_sigma, _check(geometry, tips, "actual", all_actual, inputs=model).am_sigma)
    for wrong, below in ((model.scaled("linearity", 2.0), True), (model.scaled("linearity", 0.5), False),
                         (InputModel.from_table(geometry, "actual"), False)):
        check = _check(geometry, tips, "actual", all_actual, inputs=wrong)
        assert not check.passed
        lo, hi = check.model.ratio_range
        assert (hi < 1.0) if below else (lo > 1.0)


def test_guides_and_joints_visible_without_the_linearity(geometry, tips, guides_design):
    """Without the linearity (twin and AM) in the design values the guides' pitch/yaw hold ~60 % of the
    variance, their straightness ~28 %, the run-out ~10 %: the right model passes, the pitch/yaw
    doubled (or left out) in the model only fails."""
    right = _check(geometry, tips, "design", guides_design, components=GUIDES_AND_JOINTS)
    assert right.passed
    model = ensemble_inputs(geometry, "design", "all", GUIDES_AND_JOINTS)
    assert "linearity" in model.sources and not np.any(model.source_epsilon["linearity"])
    for factor in (2.0, 0.0):
        assert not _check(geometry, tips, "design", guides_design, inputs=model.scaled("pitch_yaw", factor),
                          components=GUIDES_AND_JOINTS).passed


def test_each_machine_stands_in_its_temperature_field(geometry, tips):
    """The machines' errors with the temperature field alone (no components) minus those at the
    reference temperature (the same seeds) are the error model's thermal first order at each
    machine's drawn field, to its curvature (relative 1e-3); the fields are reproducible per seed
    and follow the thermal epsilons."""
    z = inverse(geometry, tips)
    seeds = task_seeds(7, 6, 2)
    hot = machine_errors(seeds, geometry, "actual", z, source_set="all", components=())["encoder"]
    ref = machine_errors(seeds, geometry, "actual", z)["encoder"]
    theta = np.array([[f.offset, *f.gradient] for f in (machine_temperature(geometry, "actual", s) for s, _ in seeds)])
    first = np.einsum("nkq,mq->mnk", jacobian(NominalState.from_motors(geometry, z))[..., INDEX.thermal], theta)
    assert np.abs(first).max() > 1e-8
    assert np.abs(hot - ref - first).max() <= 1e-3 * np.abs(first).max()
    assert machine_temperature(geometry, "actual", 5) == machine_temperature(geometry, "actual", 5)
    th = geometry.physics.thermal
    fields = np.array([[f.offset, *f.gradient] for f in (machine_temperature(geometry, "actual", s)
                                                         for s in range(2000))])
    sd = fields.std(axis=0) / np.array([th.offset_epsilon / 3] + [th.gradient_epsilon / 3] * 3)
    assert np.all(np.abs(sd - 1) < 0.06)  # 2000 draws: the sd's relative sd is 1.6 %


def test_bad_source_sets_raise(geometry, tips):
    with pytest.raises(SimInputError, match="sources"):
        ensemble_check(geometry, tips, machines=20, sources="most")
    with pytest.raises(SimInputError, match="components"):
        ensemble_errors(geometry, inverse(geometry, tips), values="actual", machines=20, seed=0,
                        components=("runout",))
    with pytest.raises(SimInputError, match="unknown component source"):
        ensemble_inputs(geometry, "actual", "all", ("wobble",))


def test_validate_sources_all(tmp_path, capsys):
    """tetracmm validate --sources all: the ensembles with every source are the checks (named so), the
    settings and the report say so; the other checks are those of the default."""
    import json

    from scripts.cli import main

    out = tmp_path / "val"
    code = main(["validate", "--out", str(out), "--machines", "30", "--points", "3", "--configurations", "20",
                 "--mc", "1000", "--en-machines", "0", "--sources", "all", "--elastic-machines", "12", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["passed"] is True and data["settings"]["sources"] == "all"
    for t in ("actual", "design"):
        assert data["checks"][f"ensemble, {t} values, all sources"] is True
        assert data["ensemble_summary"][t]["sources"] == "all"
        for mode in ("encoder", "mechanism"):  # the elastic-thermal twin's, the mechanism mode added
            assert data["checks"][f"ensemble, {t} values, all sources, elastic-thermal twin, {mode} mode"] is True
    assert data["settings"]["elastic_machines"] == 12 and data["settings"]["elastic_modes"] == ["encoder", "mechanism"]
    assert {e["summary"]["frame"] for e in data["elastic_ensembles"]} == {"elastic"}
    assert "ensemble, actual values" not in data["checks"]
    report = (out / "report.md").read_text()
    assert "ensemble, actual values, all sources" in report and "ensembles with all sources" in report
    assert "elastic-thermal twin, mechanism mode (12 machines" in report


def test_the_ensembles_inputs_leave_the_elastic_terms_out(geometry):
    """The ensemble's machines have the rigid frame (no deflection to compensate): the elastic terms
    are at epsilon 0 in its AM, every other source of sources="all" as from_table gives it."""
    full = InputModel.from_table(geometry, "design", sources="all")
    ens = ensemble_inputs(geometry, "design", "all")
    assert np.all(full.epsilon[INDEX.elastic] > 0) and not np.any(ens.epsilon[INDEX.elastic])
    others = np.delete(np.arange(len(full.epsilon)), INDEX.elastic)
    np.testing.assert_array_equal(ens.epsilon[others], full.epsilon[others])


# ---- the elastic-thermal twin (frame="elastic") ---------------------------------------------------
ELASTIC_MACHINES = 100


@pytest.fixture(scope="module")
def elastic_design(geometry, tips):
    """100 elastic-thermal machines (tubes drawn, gravity on, compensated estimates), design values,
    every source."""
    return ensemble_errors(geometry, inverse(geometry, tips), values="design", machines=ELASTIC_MACHINES, seed=0,
                           modes=("encoder", "mechanism"), sources="all", frame="elastic")


def _softer(geometry, factor):
    """The machine file with the tubes' modulus divided by ``factor``: a compliance model that much too soft."""
    import dataclasses

    legs = geometry.physics.legs
    return geometry.with_changes(physics=dataclasses.replace(
        geometry.physics, legs=dataclasses.replace(legs, youngs_modulus=legs.youngs_modulus / factor)))


def test_the_elastic_thermal_ensemble_passes_and_a_wrong_compliance_model_fails(geometry, tips, elastic_design):
    """On the elastic-thermal twin (design values, every source, the tubes drawn per machine) the AM with
    the elastic terms passes in the encoder and the mechanism mode; the mechanism mode's AM with a
    compliance model 3x too soft (its elastic columns ~3x) fails (measured at 200 machines and 30
    points: sigma_sim/sigma_AM down to 0.58; the elastic terms left out: up to 1.26, fails too)."""
    for mode in ("encoder", "mechanism"):
        right = ensemble_check(geometry, tips, values="design", machines=ELASTIC_MACHINES, seed=0, mc_trials=2000,
                               mode=mode, sources="all", frame="elastic", errors=elastic_design)
        assert right.passed and right.frame == "elastic" and right.to_dict()["frame"] == "elastic"
    model = ensemble_inputs(geometry, "design", "all", frame="elastic")
    assert np.any(model.source_epsilon["youngs_modulus"]) and np.any(model.source_epsilon["wall"])
    assert not np.any(ensemble_inputs(geometry, "design", "all").source_epsilon["youngs_modulus"])  # rigid: out
    wrong = ensemble_check(_softer(geometry, 3.0), tips, values="design", machines=ELASTIC_MACHINES, seed=0,
                           mc_trials=2000, mode="mechanism", sources="all", frame="elastic", errors=elastic_design)
    assert not wrong.passed and wrong.model.ratio_range[0] < 0.8


def test_elastic_thermal_machines_draw_their_tubes(geometry, tips):
    """Each machine's tubes are drawn from its own stream (reproducible, the table's sigma), and the
    elastic-thermal ensemble needs every source."""
    from sim.validation import machine_tubes

    seeds = task_seeds(5, 400, 1)
    draws = np.array([[d["dE_rel"], d["dwall"]] for d in (machine_tubes(geometry, "design", s) for s, _ in seeds)])
    assert machine_tubes(geometry, "design", seeds[0][0]) == dict(zip(("dE_rel", "dwall"), draws[0]))
    t = geometry.error_table("design")
    legs = geometry.physics.legs
    sigma = np.array([t.standard_uncertainty(legs.youngs_modulus_epsilon), t.standard_uncertainty(legs.wall_epsilon)])
    assert np.all(np.abs(draws.std(axis=0) / sigma - 1.0) < 0.15)
    with pytest.raises(SimInputError, match="sources"):
        ensemble_errors(geometry, inverse(geometry, tips), values="design", machines=10, seed=0, frame="elastic")
    with pytest.raises(SimInputError, match="frame"):
        ensemble_inputs(geometry, "design", "all", frame="bendy")
