"""The validation (issue 5): the simulator checks the analytic model, and the checks can fail."""

import dataclasses
import json

import numpy as np
import pytest

from errors import BORE_PARAMETER_NAMES, INDEX, N_PARAMETERS, jacobian
from kinematics import measuring_points
from scripts.cli import main
from sim.validation import CHECKED_PARAMETERS, column_check, ensemble_check, normalised_chi2, points30_experiment, ratio_interval


@pytest.fixture(scope="module")
def points(geometry):
    return measuring_points(geometry)


def test_every_column_agrees_with_the_physics(geometry, points):
    check = column_check(geometry, points)
    assert check.passed
    for mode in ("encoder", "paper"):
        # every parameter but the elastic terms (the rigid twin has no deflection: their check is
        # sim.validation.elastic_column_check)
        assert set(check.worst[mode]) == set(check.notes) == set(CHECKED_PARAMETERS)
        assert len(check.notes) == N_PARAMETERS - len(INDEX.elastic)
    # the analytic zero columns: etheta in encoder mode, the computed heights in paper mode
    assert check.zero_column["encoder"]["etheta"] and check.worst["encoder"]["etheta"] <= 1e-12
    assert check.zero_column["paper"]["z_a"] and check.zero_column["paper"]["z_c"]
    assert max(v for k, v in check.worst["encoder"].items() if k != "etheta") <= 1e-3
    # the cosine error is not a common length error in the physics: the report says so
    assert check.assumption_gap["encoder"]["ecos"] > 0.05 > check.assumption_gap["encoder"]["eab"]


def test_bore_offsets_against_the_physics_column_by_column(geometry, points):
    """The eb first-order term (issue 9): a bore offset of 1 um per component injected on the twin.
    Paper mode: a first-order column (Eq 6's angle), within 2 % of the physics. Encoder mode: zero to
    first order; what is left is the second-order term |d tip/d l_i| |o|^2 / 2 l_i (1.3e-12 m here),
    to rounding."""
    check = column_check(geometry, points[:10])
    for name in BORE_PARAMETER_NAMES:
        assert not check.zero_column["paper"][name] and check.worst["paper"][name] <= 0.02
        assert check.zero_column["encoder"][name] and check.passed_by_parameter["encoder"][name]
        assert 0.999 <= check.second_order["encoder"][name] <= 1.001  # |e| is the second-order term
        assert 1e-12 < check.second_order_bound["encoder"][name] < 2e-12


def test_a_wrong_bore_column_fails_the_check(geometry, points):
    def wrong(state, mode="encoder"):
        j = jacobian(state, mode=mode).copy()
        j[..., INDEX.bore[0, 1]] *= -1.0  # eb2_a with the wrong sign
        return j

    check = column_check(geometry, points[:10], modes=("paper",), jacobian_fn=wrong)
    failed = [p for p, ok in check.passed_by_parameter["paper"].items() if not ok]
    assert failed == ["eb2_a"] and not check.passed


def test_a_wrong_jacobian_column_fails_the_check(geometry, points):
    def wrong(state, mode="encoder"):
        j = jacobian(state, mode=mode).copy()
        j[..., 10] *= 1.05  # l_b 5 % too large
        return j

    check = column_check(geometry, points[:6], modes=("encoder",), jacobian_fn=wrong)
    assert not check.passed
    failed = [p for p, ok in check.passed_by_parameter["encoder"].items() if not ok]
    assert failed == ["l_b", "ecos", "eab"]  # the two common length errors act through l_b too
    assert check.worst["encoder"]["l_b"] == pytest.approx(0.05 / 1.05, rel=0.01)


def test_ratio_interval_covers_at_its_level():
    rng = np.random.default_rng(7)
    m, trials = 40, 4000
    s = rng.normal(size=(trials, m)).std(axis=1, ddof=1)  # true ratio 1
    ci = ratio_interval(s, m, 0.9)
    covered = np.mean((ci[:, 0] <= 1) & (ci[:, 1] >= 1))
    assert abs(covered - 0.9) < 3 * np.sqrt(0.9 * 0.1 / trials)


def test_small_ensembles_agree_and_the_papers_mapping_of_eb_fails(geometry, points):
    from errors import InputModel

    design = ensemble_check(geometry, points[:5], values="design", machines=40, seed=3, mc_trials=2000)
    assert design.contains_one and design.passed
    width = design.ci_simultaneous[..., 1] - design.ci_simultaneous[..., 0]
    assert np.all(width > 0.4)  # 40 machines: a wide interval, honestly reported
    paper = InputModel.from_table(geometry, "actual", mapping="paper")
    # the paper's mapping makes the AM ~10 % too large: 200 machines saw it in 4 of 12 seeds,
    # 400 machines in 11 of 12 (measured with the spawned seeds)
    actual = ensemble_check(geometry, points[:5], values="actual", machines=400, seed=3, mc_trials=2000,
                            variants={"paper": paper})
    # the project's model maps eb as the physics realises it (the leg axis off the pivot): it passes as stated
    assert actual.model.mapping == "physics"
    assert actual.contains_one and actual.passed and actual.explained_by is None
    # the paper's mapping (eb onto the pivots x_i, y_i), judged on the same machines, fails, and the
    # diagnosis names eb: a finding, which leaves the check's verdict alone
    finding = actual.variants["paper"]
    assert not finding.contains_one and finding.diagnosis == "eb" and finding.am_change > 0.05
    assert finding.ratio_range[1] < 1.0 < actual.model.ratio_range[1]
    # as the model under test it fails the check: a diagnosis never turns a failed interval test into a pass
    as_model = dataclasses.replace(actual, model=finding, variants={})
    assert not as_model.contains_one and as_model.explained_by == "eb" and not as_model.passed


def test_a_wrong_analytic_model_fails_the_ensemble_check(geometry, points):
    from errors import InputModel

    wrong = InputModel.from_table(geometry, "design").scaled("es", 1.5)  # sigma 50 % too large
    check = ensemble_check(geometry, points[:5], values="design", machines=150, seed=3, mc_trials=2000,
                           inputs=wrong)
    assert not check.contains_one and check.explained_by is None and not check.passed


def test_points30_check_is_a_calibrated_chi2(geometry, points):
    """The 30-point check's statistic d^T C^-1 d is chi^2(3n) over machines (one machine per seed):
    the joint covariance (systematic errors shared by the points, random ones and the master CMM's
    noise per point) is the right one."""
    from scipy import stats

    runs = [points30_experiment(geometry, points[:10], seed=s, mc_trials=200) for s in range(60)]
    chi2 = np.array([p.chi2 for p in runs])
    dof = 30
    assert abs(chi2.mean() - dof) <= 4 * np.sqrt(2 * dof / len(chi2))
    assert stats.kstest(chi2, stats.chi2(dof).cdf).pvalue > 1e-3
    # treating the points as independent (only the 3 x 3 blocks of C) is not chi^2(3n): the shared
    # systematic errors make that statistic spread far more widely
    indep = []
    for p in runs:
        blocks = np.zeros_like(p.covariance)
        for k in range(len(p.tips)):
            blocks[3 * k:3 * k + 3, 3 * k:3 * k + 3] = p.covariance[3 * k:3 * k + 3, 3 * k:3 * k + 3]
        indep.append(normalised_chi2(p.micro_cmm - p.master_cmm, blocks)[0])
    assert stats.kstest(indep, stats.chi2(dof).cdf).pvalue < 1e-3


def test_points30_check_fails_with_a_wrong_covariance(geometry, points):
    p = points30_experiment(geometry, points, seed=0, mc_trials=200)
    assert p.passed and p.chi2_dof == 90
    diff = p.micro_cmm - p.master_cmm
    for scale in (0.5, 2.0):  # covariance halved (chi2 too large) or doubled (too small): both fail
        chi2, _, (lo, hi) = normalised_chi2(diff, scale * p.covariance)
        assert not lo <= chi2 <= hi


def test_reduced_validate_runs_and_passes(tmp_path, capsys):
    import rerun as rr
    from rerun.chunk import RrdReader

    rr.set_strict_mode(True)
    out = tmp_path / "val"
    code = main(["validate", "--out", str(out), "--machines", "30", "--points", "6",
                 "--configurations", "40", "--mc", "2000", "--en-machines", "6", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["passed"] is True
    # the reduced E_n coverage: the three tasks, uncalibrated, in the JSON's format and among the checks
    assert data["checks"]["E_n coverage, actual values"] is True
    assert [(c["task"], c["state"], c["machines"]) for c in data["en_coverage"]] == [
        ("sphere", "nominal", 6), ("distance", "nominal", 6), ("plane", "nominal", 6)]
    for c in data["en_coverage"]:
        assert c["interval99"][0] <= c["fraction_within"] <= c["interval99"][1] and len(c["en"]) == 6
    assert data["en_coverage_summary"]["settings"]["trials_nominal"] == {"sphere": 2000, "distance": 2000,
                                                                         "plane": 2000}
    assert data["checks"]["30-point experiment, actual values"] is True
    assert data["checks"]["thermal terms vs the twin's expansion"] is True  # sim.validation.thermal
    assert data["thermal"]["passed"] and max(data["thermal"]["worst_relative_difference"].values()) <= 1e-4
    assert data["points30_check"]["dof"] == 18 and data["points30_check"]["passed"] is True
    # the paper's mapping of eb is a finding beside the checks, never one of them
    finding = data["findings"]["ensemble, actual values, the paper's mapping of eb"]
    assert finding["mapping"] == "paper" and not any("paper" in name for name in data["checks"])
    for key in ("passed", "nominal_max_error_m", "columns", "ensemble", "points30"):
        assert key in data
    assert data["nominal_max_error_m"] <= 1e-9
    assert set(data["columns"]) >= {"x_a", "l_c", "ecos", "eab", "etheta"}
    assert len(data["ensemble"]) == 6 and np.shape(data["ensemble"][0]["ci99"]) == (3, 2)
    assert len(data["points30"]) == 6
    for p in data["points30"]:
        assert set(p) >= {"error_vs_master_m", "am_3sigma_m", "mc_3sigma_m"}
    for name in ("report.md", "validation.json", "validation.rrd", "fig10_workspace.png",
                 "fig12_errors.png", "fig13_am_vs_mc.png"):
        assert (out / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    assert "PASSED" in report and "fig12_errors.png" in report and "E_n coverage, actual values passed" in report
    # the elastic frame's three checks (twin vs closed form, equilibrium, compensation) are checks
    for name in ("elastic frame: twin vs closed-form compliance", "elastic frame: static equilibrium",
                 "elastic frame: sag and probing-force compensation"):
        assert data["checks"][name] is True, name
    el = data["elastic"]
    assert el["points"] == 6 and el["configurations"] == 40
    assert el["compliance"]["twin_vs_closed_form_max"] <= 0.01
    assert el["equilibrium"]["loop_residual_max_m"] <= 1e-12 and el["equilibrium"]["step_max"] <= 1e-12
    assert all(m["compensated_over_deflection_max"] <= 0.01 and m["configurations_over_limit"] == 0
               for m in el["compensation"]["modes"].values())
    assert "## 5. The elastic frame" in report and "elastic frame: twin vs closed-form compliance" in report
    # the elastic terms' columns against twins with other tubes: a check too (sim.validation.elastic)
    assert data["checks"]["elastic frame: the elastic terms' columns"] is True
    assert el["elastic_columns"]["passed"] and el["elastic_columns"]["points_used"]["mechanism"] == 6
    assert "elastic frame: the elastic terms' columns" in report and "dE_rel" not in data["columns"]
    assert "## 6. The thermal terms against the twin's expansion" in report
    summary = RrdReader(str(out / "validation.rrd")).store().summary()
    for entity in ("/world/probe/ellipsoid", "/points30_x1000/am_3sigma", "/validation/points30/error_vs_master_m",
                   "/metrics/constraint_residual_m", "/world/machine/frame", "/elastic_x1000/legs", "/elastic_x1000/sag",
                   "/elastic/sag_z_m"):
        assert entity in summary, entity
    # the per-point scalars are float64 and exactly what the JSON says
    reader = RrdReader(str(out / "validation.rrd"))
    chunks = list(reader.store().stream().filter(content="/validation/points30/error_vs_master_m",
                                                 components="Scalars:scalars"))
    values = [v for c in chunks for row in c.to_record_batch().column("Scalars:scalars").to_pylist() for v in row]
    assert values == [p["error_vs_master_m"] for p in data["points30"]]


def test_validate_rejects_bad_arguments(capsys):
    assert main(["validate", "--machines", "3"]) == 2
    assert "--machines" in capsys.readouterr().err


def test_column_check_holds_on_a_calibrated_like_machine(geometry, points):
    """Sloped motor paths and unequal leg angles (what a calibration writes): still exact, and
    the paper mode's computed heights still absorb a pivot error along the path."""
    s = geometry.motor_direction.copy()
    s[:, :2] = [[1e-3, -2e-3], [-1.5e-3, 0.5e-3], [2e-3, 1e-3]]
    other = geometry.with_changes(motor_direction=s, leg_angles=geometry.leg_angles + [2e-4, -1e-4, 0.0])
    check = column_check(other, points[:8])
    assert check.passed, check.worst
    assert check.worst["paper"]["z_a"] <= 1e-12 and check.worst["paper"]["z_c"] <= 1e-12


def test_frame_modes_columns_and_nominal_agreement(geometry, points):
    """The mechanism and fused modes on the twin (issue 13): exact on the nominal machine (<= 1e-12 m
    quasi-static, every mode), and every column of their Jacobians within 2 % of the physics, the legs'
    rotations (etheta as the twin realises it) included; the mechanism mode reads no laser (zero columns,
    |e| <= 1e-12 m), the encoder mode no angle (zero rotation columns)."""
    from errors import ROTATION_PARAMETER_NAMES
    from kinematics import MODES
    from sim.validation import nominal_agreement

    nominal = nominal_agreement(geometry, configurations=40)
    assert nominal.passed and set(nominal.quasi_static_max) == set(MODES)
    assert max(nominal.quasi_static_max.values()) <= 1e-12
    check = column_check(geometry, points[:8], modes=("encoder", "mechanism", "fused"))
    assert check.passed
    for mode in ("mechanism", "fused"):
        for name in ROTATION_PARAMETER_NAMES + ("etheta",):
            assert not check.zero_column[mode][name] and check.worst[mode][name] <= 0.02, (mode, name)
        assert check.worst[mode]["x_a"] <= 0.02 and not check.zero_column[mode]["eb1_b"]
    for name in ("l_a", "l_b", "l_c", "ecos", "eab"):
        assert check.zero_column["mechanism"][name] and check.worst["mechanism"][name] <= 1e-12
        assert not check.zero_column["fused"][name]
    for name in ROTATION_PARAMETER_NAMES:
        assert check.zero_column["encoder"][name] and check.worst["encoder"][name] <= 1e-12


def test_frame_modes_ensembles_need_etheta_per_leg(geometry, points):
    """The ensembles in the frame modes: with etheta mapped as the twin realises it (each leg turned
    about the apex on its own) the AM agrees with the twin's scatter; one common etheta of the three
    pair angles (the paper's Eq 11, main's mapping before) makes the mechanism mode's AM up to half
    the twin's sigma (ratios to 2.2 measured at 200 machines): the interval test fails."""
    from errors import InputModel
    from kinematics import inverse
    from sim.validation import ensemble_errors

    phys = InputModel.from_table(geometry, "actual")
    src = dict(phys.source_epsilon)
    one = np.zeros(N_PARAMETERS)
    one[INDEX.etheta] = np.max(src["etheta"])  # the same epsilon, on the common angle
    src["etheta"] = one
    common = InputModel(epsilon=np.sqrt(sum(v ** 2 for v in src.values())), source_epsilon=src, label="actual")
    tips = points[:10]
    err = ensemble_errors(geometry, inverse(geometry, tips), values="actual", machines=200, seed=0,
                          modes=("mechanism", "fused"))
    for mode in ("mechanism", "fused"):
        check = ensemble_check(geometry, tips, values="actual", machines=200, seed=0, mode=mode, mc_trials=2000,
                               variants={"common etheta": common}, errors=err)
        assert check.contains_one and check.passed, (mode, check.model.ratio_range)
    mech = ensemble_check(geometry, tips, values="actual", machines=200, seed=0, mode="mechanism", mc_trials=2000,
                          variants={"common etheta": common}, errors=err).variants["common etheta"]
    assert not mech.contains_one and mech.ratio_range[1] > 1.5


def test_points30_check_is_a_calibrated_chi2_in_the_frame_modes(geometry, points):
    """The 30-point check in the mechanism and fused modes: over 40 machines chi^2 is chi^2(3n)."""
    from scipy import stats

    for mode in ("mechanism", "fused"):
        runs = [points30_experiment(geometry, points[:10], seed=s, mc_trials=200, mode=mode) for s in range(40)]
        chi2 = np.array([p.chi2 for p in runs])
        assert {p.chi2_dof for p in runs} == {30}
        assert abs(chi2.mean() - 30) <= 4 * np.sqrt(60 / len(chi2)), mode
        assert stats.kstest(chi2, stats.chi2(30).cdf).pvalue > 1e-3, mode


def test_validate_compares_the_modes(tmp_path, capsys):
    """tetracmm validate --mode: the ensembles and 30-point experiments of each mode are checks, and the
    report compares the modes with the Cramer-Rao bound beside them (the fused AM is the bound)."""
    out = tmp_path / "val"
    code = main(["validate", "--out", str(out), "--machines", "30", "--points", "6", "--configurations", "20",
                 "--mc", "500", "--mode", "fused", "mechanism", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["passed"] and data["settings"]["modes"] == ["fused", "mechanism"]
    for name in ("ensemble, actual values, fused mode", "ensemble, design values, mechanism mode",
                 "30-point experiment, actual values, fused mode", "30-point experiment, actual values, mechanism mode"):
        assert data["checks"][name] is True, name
    assert data["points30_mode"] == "fused" and set(data["points30_by_mode"]) == {"fused", "mechanism"}
    rows = {(r["values"], r["mode"]): r for r in data["mode_comparison"]}
    assert set(rows) == {(t, m) for t in ("actual", "design") for m in ("fused", "mechanism")}
    for t in ("actual", "design"):
        fused, mech = rows[t, "fused"], rows[t, "mechanism"]
        assert fused["am_volumetric_3sigma_m"] == pytest.approx(fused["crb_volumetric_3sigma_m"], rel=1e-9)
        assert mech["am_volumetric_3sigma_m"] > 1.5 * mech["crb_volumetric_3sigma_m"]
    report = (out / "report.md").read_text()
    assert "The measuring modes compared" in report and "| actual | fused | 6 |" in report


def test_nominal_residual_bound_by_chunks_is_the_whole_to_the_bit(geometry, monkeypatch):
    """The nominal check's dynamic bound, formed in chunks of rows (sim.validation.nominal._CHUNK),
    equals the one-pass bound bit for bit in every mode (readings of random configurations, a few
    points made singular so that the mask matters)."""
    from errors import InputModel, reading_model
    from kinematics import MODES, forward, lengths_from_lasers, measure, random_configurations
    import sim.validation.nominal as nominal

    rm = reading_model(InputModel.from_table(geometry, "actual"))
    motors = random_configurations(geometry, np.random.default_rng(5), 70)
    pose = forward(geometry, motors)
    residual = np.random.default_rng(6).uniform(0, 1e-8, len(motors))
    for mode in MODES:
        est = measure(geometry, pose.motors, pose.lengths, mode=mode, strict=False,
                      covariance=rm.weights(geometry) if mode == "fused" else None)
        use = est.ok & (est.gain < 100.0)
        use[::7] = False
        monkeypatch.setattr(nominal, "_CHUNK", 10_000)
        whole = nominal._residual_bound(geometry, est, use, residual[use], mode, rm)
        assert np.all(np.isfinite(whole)) and np.all(whole > 0)
        for chunk in (16, 23, 29):  # the last chunk takes the remainder (of several sizes)
            monkeypatch.setattr(nominal, "_CHUNK", chunk)
            chunked = nominal._residual_bound(geometry, est, use, residual[use], mode, rm)
            assert chunked.shape == (use.sum(),)
            np.testing.assert_array_equal(chunked, whole)


def test_column_injection_alone_is_the_one_of_all(geometry):
    """column_task builds only its own parameter's injection: a component's alone (``only``) is the
    same perturbation (profiles, scale, note) as among all of them."""
    from sim.validation.columns import COMPONENT_NAMES, _injections

    every = _injections(geometry, 1e-6)
    assert set(every) == set(CHECKED_PARAMETERS)
    for name in (COMPONENT_NAMES[0], COMPONENT_NAMES[7], COMPONENT_NAMES[-1], "x_a", "eab"):
        alone = _injections(geometry, 1e-6, only=(name,))
        assert set(COMPONENT_NAMES) & set(alone) <= {name}
        (p1, n1), (p2, n2) = every[name], alone[name]
        assert n1 == n2
        if name in COMPONENT_NAMES:
            c1, c2 = p1.components, p2.components
            assert c1.scale == c2.scale and c1.seed == c2.seed and set(c1.profiles) == set(c2.profiles)
            m = np.linspace(-0.05, 0.05, 7)[:, None] * np.ones(3)
            for a, b in zip(c1.guide(m), c2.guide(m)):
                np.testing.assert_array_equal(a, b)


def test_column_task_measures_on_the_shared_engine_as_its_own_machine(geometry):
    """column_task measures on the process's shared engine (sim.measure_perturbed): every array the
    same as a VirtualMachine of the injection's own (the reference), for a pivot, a laser, the
    common length errors, a leg rotation, a temperature field and a component; the etheta
    rotations found on the shared engine are the ones found on own machines."""
    from sim import Perturbation, VirtualMachine, inject, measure_perturbed
    from sim.validation.columns import (COLUMN_DELTA, COMPONENT_NAMES, _etheta_perturbation, _injections,
                                        _pair_angles, _thermal_field)
    from kinematics import LEGS, inverse

    z = inverse(geometry, measuring_points(geometry)[::3])
    names = ["z_b", "l_c", "ecos", "eab", "etheta", "theta_dT", COMPONENT_NAMES[4]]
    for name in names:
        if name == "theta_dT":
            name = next(n for n in CHECKED_PARAMETERS if _thermal_field(n) is not None)
        pert, _ = _injections(geometry, COLUMN_DELTA, only=(name,))[name]
        if pert is None:
            pert = _etheta_perturbation(geometry, z, COLUMN_DELTA / geometry.home_leg_length)
            # the reference: the same least-norm rotations from own machines
            base = VirtualMachine(geometry).measure(z[:1], random=False)
            b0 = _pair_angles(base.pivots_true, base.tip_true)[0]
            cols = []
            for leg in LEGS:
                for e in np.eye(2) * 1e-5:
                    qs = VirtualMachine(geometry, Perturbation.of(inject("etheta", leg, rotation=e))).measure(
                        z[:1], random=False)
                    cols.append((_pair_angles(qs.pivots_true, qs.tip_true)[0] - b0) / 1e-5)
            rot = np.linalg.lstsq(np.stack(cols, -1), np.full(3, COLUMN_DELTA / geometry.home_leg_length),
                                  rcond=None)[0].reshape(3, 2)
            for inj, r in zip(pert.injections, rot):
                assert np.array_equal(inj.systematic["rotation"], r)
        field = _thermal_field(name)
        ref = VirtualMachine(geometry, pert, temperature=field).measure(z, random=False, approach=1)
        got = measure_perturbed(geometry, pert, z, random=False, approach=1, temperature=field)
        for f in ("encoders", "lasers", "tip_true", "pivots_true", "residual", "iterations"):
            assert np.array_equal(getattr(got, f), getattr(ref, f)), (name, f)
        assert all(np.array_equal(got.balls[k], ref.balls[k]) for k in ref.balls), name


def test_chi2_ppf_is_scipy_stats_to_the_bit():
    from scipy import stats

    from errors import chi2_ppf

    for dof in (1, 3, 90, 499, 999):
        q = np.array([0.0025, 0.005, 0.5, 0.995, 0.9975])
        assert np.array_equal(chi2_ppf(q, dof), stats.chi2.ppf(q, dof))
