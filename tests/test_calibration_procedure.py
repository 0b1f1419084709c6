"""The paper's procedure (§5.3-5.6), the full calibration and their pay-off on seeded virtual machines.

The machines are the kinematic stand-in (sim.calibration.KinematicMachine) with the actual
column of Table 1 and the 5 um master CMM.
"""

import json

import numpy as np
import pytest

from errors.calibration import GEOMETRY_PARAMETER_NAMES as PARAMETER_NAMES, geometry_vector
from kinematics import load_geometry
from scripts.cli import main
from sim import CalibrationInputError
from sim.calibration import (KinematicMachine, evaluate, full_calibration, held_out_poses, paper_procedure,
                             payoff_study)

NOMINAL = load_geometry()


def _machine(seed, **kw):
    return KinematicMachine.draw(NOMINAL, "actual", np.random.default_rng(seed), **kw)


def test_paper_procedure_exact_without_noise():
    """With every noise source off the paper's steps recover the truth (sphere fits and lines exact)."""
    m = _machine(1, noise_scale=0.0)
    m.sigma_cmm = 0.0
    res = paper_procedure(m)
    err = np.abs(res.vector - m.truth_vector())
    assert np.max(err) < 1e-9, dict(zip(PARAMETER_NAMES, err))
    assert np.allclose(res.ball_o, m.ball_o, atol=0)


def test_paper_procedure_noisy_within_uncertainty():
    zs = []
    for seed in range(30):
        m = _machine(100 + seed)
        res = paper_procedure(m, rng=np.random.default_rng(seed))
        zs.append((res.vector - m.truth_vector()) / res.sigma)
        assert res.pivots_fit.shape == (3, 2, 3) and np.all(res.dead_distance_sigma > 0)
    z = np.array(zs)
    # 30 x 21 normalised errors: variance 1 if the stated uncertainties are right. Independent
    # samples would give a standard error of 0.056; the parameters of one machine share
    # measurements (the offset m_i - p_i, the pivots in d_i), so allow 0.3 (measured: 1.07 over 60).
    assert abs(np.var(z) - 1) < 0.3, np.var(z, axis=0)
    # and per group, so that one group's over-stated sigma cannot hide behind the others
    # (30 x 9, 6, 3, 3 values: standard errors about 0.09 to 0.15)
    for name, cols in (("pivot home", slice(0, 9)), ("path slopes", slice(9, 15)),
                       ("dead distances", slice(15, 18)), ("leg angles", slice(18, 21))):
        assert 0.5 < np.var(z[:, cols]) < 1.6, (name, np.var(z[:, cols], axis=0))


def test_paper_procedure_bad_input():
    with pytest.raises(CalibrationInputError, match=">= 8 sphere"):
        paper_procedure(_machine(2), sphere_positions=5)
    with pytest.raises(CalibrationInputError, match="must index"):
        paper_procedure(_machine(2), sphere_heights=(0, 9))
    with pytest.raises(CalibrationInputError, match="poses"):
        full_calibration(_machine(2), poses=3)


def test_payoff_over_50_machines():
    """The issue's figures on 50 seeded machines (actual errors, 5 um master CMM)."""
    # the stand-in's legs pass through their pivots: the 21-parameter model is exact for it
    s = payoff_study(NOMINAL, seeds=range(50), poses=60, repeats=10, held_out=100, bore_offsets=False).to_dict()
    # systematic error: full calibration at least 10x below the nominal geometry (pooled and median)
    assert s["reduction_of_pooled_rms"] >= 10, s
    assert s["reduction_full_vs_nominal_median"] >= 10, s
    # with noise: within 20 % of what the random errors alone predict
    assert s["noisy_over_floor_max"] < 1.2, s
    # the covariance predicts the remaining systematic error (pooled RMS within 15 %)
    assert abs(s["rms_after_full_m_rms"] / s["predicted_full_m_rms"] - 1) < 0.15, s
    # identified - true normalised by the covariance: chi^2_21 per machine, mean 21 +- 0.65
    assert abs(s["chi2_mean"] - 21) < 4 * np.sqrt(42 / 50), s
    # 1050 normalised errors with unit variance: sd of the sample variance about 0.044
    assert abs(s["normalised_variance"] - 1) < 4 * np.sqrt(2 / 1050), s


def test_calibrated_toml_loads_and_reduces_error(tmp_path):
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", "--machine", "kinematic", "--seed", "3", "--poses", "40", "--out", str(out)]) == 0
    g = load_geometry(out)
    m = _machine(3)  # the same seeded machine as the command's
    quiet = m.run(held_out_poses(NOMINAL, 100, np.random.default_rng(7)), noise=False)
    assert evaluate(g, quiet).rms * 10 < evaluate(NOMINAL, quiet).rms
    assert np.array_equal(geometry_vector(load_geometry(out)), geometry_vector(g))


def test_cli_json_keys(capsys):
    assert main(["calibrate", "--machine", "kinematic", "--seed", "4", "--poses", "30", "--held-out", "50", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("identified", "truth", "sigma", "condition_number", "rms_before_m", "rms_after_paper_m",
                "rms_after_full_m", "max_after_full_m", "rms_after_full_noisy_m", "rms_noise_floor_m"):
        assert key in d, key
    assert set(d["identified"]) == set(PARAMETER_NAMES)
    assert d["rms_after_full_m"] < d["rms_before_m"]


def test_cli_bad_input(capsys):
    assert main(["calibrate", "--poses", "2"]) == 2
    assert "--poses must be >= 4" in capsys.readouterr().err
    assert main(["calibrate", "--out", "/nonexistent/dir/x.toml"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_mujoco_virtual_machine(tmp_path, capsys):
    """The MuJoCo virtual machine (sim.machine) behind the same interface: both calibrations run,
    the full one pays off, the noisy remainder is the noise, and the TOML it writes loads."""
    out = tmp_path / "mujoco.toml"
    assert main(["calibrate", "--machine", "mujoco", "--seed", "1", "--held-out", "100", "--out", str(out),
                 "--mode", "fused", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    # every mode with the calibrated geometry and bore offsets on the noisy held-out readings (issue 13): the
    # encoder mode is the laser noise (as evaluate's), the frame modes lean on the encoders and the calibrated
    # frame and are far better; the fused one no worse than the mechanism's
    by_mode = d["rms_after_full_by_mode_m"]
    assert d["mode"] == "fused" and set(by_mode) == {"encoder", "paper", "mechanism", "fused"}
    assert by_mode["encoder"] == pytest.approx(d["rms_after_full_noisy_m"], rel=1e-3)
    assert 10 * by_mode["mechanism"] < by_mode["encoder"] and by_mode["fused"] <= 1.02 * by_mode["mechanism"]
    assert d["machine"] == "MuJoCo virtual machine" and d["model_error_m"] < 2e-6
    assert d["rms_after_full_m"] * 5 < d["rms_before_m"]
    assert abs(d["rms_after_full_noisy_m"] / d["rms_noise_floor_m"] - 1) < 0.2
    assert load_geometry(out).name.endswith("(calibrated: full, 60 poses)")
    # --mode fused identifies with the fused residuals and the master CMM, beside the encoder-mode
    # identification and the self-calibration of the same measurements
    assert d["identification"] == "fused" and d["identified_with"].startswith("fused residuals (all six")
    cals = d["calibrations"]
    assert set(cals) == {"encoder", "fused", "self"} and cals["fused"]["identified_with"] == d["identified_with"]
    assert cals["fused"]["rms_after_full_by_mode_m"] == by_mode
    for key in ("encoder", "fused"):
        assert cals[key]["rank"] == cals[key]["parameters"] == 27 and cals[key]["fixed"] == []
    # the encoders (0.2 um) are 50 times better than the lasers: treating them as exact loses nothing, the two
    # identifications' held-out errors agree to 2 % (fused mode; the encoder mode is the lasers' noise)
    enc, fus = cals["encoder"]["rms_after_full_by_mode_m"], cals["fused"]["rms_after_full_by_mode_m"]
    assert fus["fused"] == pytest.approx(enc["fused"], rel=0.02) and fus["encoder"] == pytest.approx(enc["encoder"], rel=0.02)
    # the readings alone do not see the machine's placement: reported as unidentifiable, held, and the
    # self-calibrated machine measures worse even after the best rigid motion onto the truth
    self_cal = cals["self"]
    assert self_cal["rank"] < 27 and len(self_cal["fixed"]) == 27 - self_cal["rank"]
    assert len(self_cal["unidentifiable_combinations"]) == 27 - self_cal["rank"]
    assert self_cal["rms_after_full_fused_rigid_m"] > 2 * cals["fused"]["rms_after_full_fused_rigid_m"]
    assert json.loads(out.with_suffix(".state.json").read_text())["identified_with"] == d["identified_with"]


def test_calibrated_readings_reject_bad_input():
    """errors.calibration.CalibratedReadings: named errors for a calibration without bore offsets and for
    bad shapes or noise."""
    from errors import InputError
    from errors.calibration import BORE_NAMES, CalibratedReadings, calibrated_readings

    n = len(PARAMETER_NAMES) + len(BORE_NAMES)

    class NoBore:
        bore, covariance_all = None, None

    with pytest.raises(InputError, match="bore_offsets=True"):
        calibrated_readings(NoBore(), noise=np.full(6, 1e-6))
    ok = dict(geometry=NOMINAL, bore=np.zeros((3, 2)), covariance_all=np.eye(n) * 1e-12, noise=np.full(6, 1e-6))
    assert CalibratedReadings(**ok).covariance(np.zeros((2, 3))).shape == (2, 6, 6)
    for key, bad in (("bore", np.zeros(6)), ("covariance_all", np.eye(n - 1)), ("noise", np.full(6, -1.0)),
                     ("noise", np.full(6, np.nan))):
        with pytest.raises(InputError):
            CalibratedReadings(**{**ok, key: bad})


def test_the_full_calibration_takes_its_identification():
    """sim.calibration: the identification chooses the equations (the self-calibration holds what the
    readings cannot see), compare=False skips the side-by-side identifications, a bad name is refused."""
    from errors.calibration import FUSED_RESIDUALS
    from sim.calibration import calibrate_machine

    cal, _ = full_calibration(_machine(5), poses=16, pool=80, identification="self")
    assert cal.residuals == FUSED_RESIDUALS[False] and cal.identifiability.rank < len(cal.identifiability.names)
    assert cal.states.shape == (16, 3)
    rep = calibrate_machine(_machine(6), poses=16, repeats=1, held_out=20, identification="fused", compare=False)
    assert rep.full.residuals == FUSED_RESIDUALS[True] and rep.calibrations is None
    assert rep.to_dict()["identified_with"] == FUSED_RESIDUALS[True]
    with pytest.raises(CalibrationInputError, match="identification"):
        full_calibration(_machine(5), identification="best")



def _parameter_error_per_dof(machine, cal, approach):
    """(estimate - truth)' C^-1 (estimate - truth) / 21: the truth the 21 parameters that fit this
    machine's noise-free readings at 120 poses, each approached as the calibration's were."""
    from errors.calibration import CalibrationData, calibrate
    from sim.calibration import pose_pool

    z = pose_pool(NOMINAL, 120, np.random.default_rng(12345))
    r = machine.run(z, noise=False, approach=approach)
    truth = calibrate(NOMINAL, CalibrationData(r.encoders, r.lasers, r.tip, 1e-6, 1e-6), bore_offsets=True).vector
    d = cal.vector - truth
    return float(d @ np.linalg.solve(cal.covariance, d)) / 21


def test_a_unidirectional_calibration_absorbs_the_backlash_lag():
    """The full calibration on the MuJoCo twin of four design machines, drawn as the E_n check draws
    them (its seed 7). Each pose approached from its last move, the motors' backlash lag (~0.2 nm,
    the size of the averaged laser noise) changes sign from pose to pose, which the model does not
    hold: the parameters' errors exceed their covariance (the sum over the machines of
    d' C^-1 d, chi-square with 84 degrees of freedom if C were right, lies above its 99.9 % band).
    Every pose approached upward, the lag is one constant per motor that the pivots absorb, and the
    sum lies inside the band. The kinematic stand-in has no backlash and refuses a bad approach."""
    from errors import chi2_ppf
    from sim import Perturbation
    from sim.calibration import SimMachine
    from sim.executor import task_seeds
    from sim.seeding import independent_seeds

    total = {None: 0.0, 1: 0.0}
    for draw_seed, rest in task_seeds(7, 4, 1553):
        _, cal_seed, _ = independent_seeds(rest, 3, 1553)
        pert = Perturbation.draw(NOMINAL, "design", seed=draw_seed)
        for approach in total:
            machine = SimMachine(NOMINAL, pert, seed=cal_seed)
            cal, _ = full_calibration(machine, poses=60, repeats=10, rng=np.random.default_rng(cal_seed),
                                      approach=approach)
            total[approach] += 21 * _parameter_error_per_dof(machine, cal, approach)
    lo, hi = chi2_ppf(0.0005, 84), chi2_ppf(0.9995, 84)
    assert lo <= total[1] <= hi, total
    assert total[None] > hi, total
    with pytest.raises(CalibrationInputError, match="approach"):
        _machine(1).run(np.zeros((1, 3)), approach=0)
