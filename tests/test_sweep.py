"""The design study: a 2x2 sweep read back from its file, inadmissible designs reported, bad input refused."""

import json
import math
import socket

import numpy as np
import pytest

import kinematics as kin
from errors import InputModel, NominalState, analytic_model
from scripts.cli import main
from sim.design import SWEEP_RESOLUTION, best_design, cube_grid, parse_range, read_sweep


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_2x2_sweep_is_read_back_with_its_coordinates_and_values(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--param", "theta_deg=66:68:2", "--param", "leg_length_m=0.425:0.45:2",
                 "--machines", "10", "--workers", "1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    ds = read_sweep(out / "sweep.nc")
    assert list(ds["admissible"].dims) == ["theta_deg", "leg_length_m"]
    assert ds["theta_deg"].values.tolist() == [66.0, 68.0]
    assert ds["leg_length_m"].values.tolist() == [0.425, 0.45]
    assert ds["theta_deg"].attrs["units"] == "deg" and ds["am_vol3sigma_mean_m"].attrs["units"] == "m"
    assert np.all(ds["admissible"].values == 1) and summary["admissible"] == 4
    # the design (68 deg, 0.425 m) is the nominal machine: its numbers, computed directly
    g = kin.load_geometry()
    ws = kin.compute_workspace(g, resolution=SWEEP_RESOLUTION, check_pitch=0.005)
    nominal = ds.sel(theta_deg=68.0, leg_length_m=0.425)
    assert float(nominal["workspace_volume_m3"]) == ws.volume
    assert float(nominal["largest_cube_edge_m"]) == ws.largest_cube_edge
    grid = cube_grid(ws.cube_100mm_center)
    am = analytic_model(NominalState.from_tips(g, grid), InputModel.from_table(g, "design"))
    assert float(nominal["am_vol3sigma_mean_m"]) == pytest.approx(np.mean(am.volumetric_3sigma), rel=1e-12)
    assert float(nominal["am_vol3sigma_max_m"]) == pytest.approx(np.max(am.volumetric_3sigma), rel=1e-12)
    assert np.all(np.isfinite(ds["ensemble_ratio_max"].values)) and set(np.unique(ds["ensemble_passed"])) <= {0, 1}
    # the longer leg is a larger machine: its workspace differs, and the file says which is best
    assert float(ds.sel(theta_deg=68.0, leg_length_m=0.45)["workspace_volume_m3"]) != ws.volume
    best = best_design(ds)
    assert summary["best"]["values"] == best["values"]
    v = np.where(ds["admissible"].values == 1, ds["am_vol3sigma_mean_m"].values, np.nan)
    assert best["value"] <= np.nanmin(v) * (1 + 1e-9)
    tied = np.abs(v - np.nanmin(v)) <= 1e-9 * np.nanmin(v)  # ties go to the larger workspace
    assert best["metrics"]["workspace_volume_m3"] == np.max(ds["workspace_volume_m3"].values[tied])
    assert {"heatmap_theta_deg_leg_length_m.png", "pareto.png"} <= {p.name for p in out.iterdir()}


def test_inadmissible_designs_are_reported_in_the_file(tmp_path, capsys):
    out = tmp_path / "sweep"
    # 0.6 m legs: the home configuration is beyond l_max (no workspace); 95 deg: the 100 mm cube does not fit
    assert main(["sweep", "--param", "theta_deg=68:95:2", "--param", "leg_length_m=0.425:0.6:2",
                 "--workers", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    ds = read_sweep(out / "sweep.nc")
    adm = ds["admissible"].values
    assert adm.tolist() == [[1.0, 0.0], [0.0, 0.0]]
    far = ds.sel(theta_deg=95.0, leg_length_m=0.425)
    assert "100 mm cube does not fit" in str(far["reason"].values)
    assert float(far["cube_100mm_fits"]) == 0 and float(far["workspace_volume_m3"]) > 0
    assert math.isnan(float(far["am_vol3sigma_mean_m"]))
    long = ds.sel(theta_deg=68.0, leg_length_m=0.6)
    assert "no workspace" in str(long["reason"].values) and "leg length" in str(long["reason"].values)
    assert "inadmissible" in text and "best design" in text


@pytest.mark.parametrize("param, message", [
    ("nope=1:2:2", "unknown sweep parameter 'nope'; known: theta_deg"),
    ("theta_deg=70:60:3", "reversed range"),
    ("theta_deg=60:60:3", "empty range"),
    ("theta_deg=60:70:0", "N must be >= 1"),
    ("theta_deg=60:70", "NAME=START:STOP:N"),
])
def test_bad_sweep_input_is_a_one_line_error_before_any_work(tmp_path, capsys, param, message):
    out = tmp_path / "never"
    assert main(["sweep", "--param", param, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_conflicting_parameters_and_an_unreachable_scheduler_are_refused(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["sweep", "--param", "base_radius_m=0.25:0.3:2", "--param", "leg_length_m=0.4:0.45:2",
                 "--out", str(out)]) == 2
    assert "cannot be swept together" in capsys.readouterr().err
    assert main(["sweep", "--param", "theta_deg=66:68:2", "--machines", "5", "--out", str(out)]) == 2
    assert "--machines" in capsys.readouterr().err
    assert main(["sweep", "--param", "theta_deg=66:68:2", "--out", str(out),
                 "--scheduler", f"tcp://127.0.0.1:{_free_port()}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Dask scheduler" in err
    assert not out.exists()


def test_base_radius_and_epsilons_change_the_machine_file_as_documented():
    import tomllib

    from sim.design import design_geometry

    data = tomllib.loads(kin.default_machine_path().read_text())
    g = design_geometry(data, {"theta_deg": 60.0, "base_radius_m": 0.25, "es_m": 2e-6}, "actual")
    assert np.allclose(np.linalg.norm(g.pivot_home[:, :2], axis=1), 0.25, atol=1e-12)
    assert np.allclose(g.leg_angles, np.radians(60.0))
    assert g.error_table("actual").es == 2e-6 and g.error_table("design").es == 1e-6
    assert parse_range("stroke_m=0.1:0.15:6")[1].tolist() == pytest.approx([0.1, 0.11, 0.12, 0.13, 0.14, 0.15])
    tilt = design_geometry(data, {"limits.joint_tilt_max_deg": 20.0}, "design")  # a dotted machine-file key
    assert tilt.joint_tilt_max == pytest.approx(math.radians(20.0))


def test_the_command_lists_what_the_library_knows():
    """The command registers without importing the simulator; its lists are the library's."""
    from scripts import cmd_sweep
    from sim.design import OBJECTIVES, PARAMETERS, SWEEP_RESOLUTION

    assert cmd_sweep.PARAMETER_NAMES == tuple(PARAMETERS)
    assert cmd_sweep.OBJECTIVE_NAMES == tuple(sorted(OBJECTIVES))
    assert cmd_sweep.DEFAULT_RESOLUTION == SWEEP_RESOLUTION


def test_a_sweep_in_the_fused_mode_is_that_mode_s_am_and_below_the_encoder_mode(tmp_path, capsys):
    """--mode offers every measuring mode: a one-design sweep in the fused mode holds the fused AM of
    that design (computed directly), which (at the Cramér-Rao bound) lies below the encoder mode's."""
    runs = {}
    for mode in ("fused", "encoder"):
        out = tmp_path / mode
        assert main(["sweep", "--param", "theta_deg=68:68:1", "--mode", mode, "--workers", "1", "--out", str(out),
                     "--json"]) == 0
        capsys.readouterr()
        runs[mode] = read_sweep(out / "sweep.nc")
    ds = runs["fused"]
    assert ds.attrs["mode"] == "fused" and float(ds["admissible"].values[0]) == 1
    g = kin.load_geometry()
    ws = kin.compute_workspace(g, resolution=SWEEP_RESOLUTION, check_pitch=0.005)
    state = NominalState.from_tips(g, cube_grid(ws.cube_100mm_center))
    am = analytic_model(state, InputModel.from_table(g, "design"), mode="fused")
    assert float(ds["am_vol3sigma_mean_m"].values[0]) == pytest.approx(np.mean(am.volumetric_3sigma), rel=1e-12)
    assert float(ds["am_vol3sigma_max_m"].values[0]) == pytest.approx(np.max(am.volumetric_3sigma), rel=1e-12)
    enc = runs["encoder"]
    assert np.all(am.volumetric_3sigma < analytic_model(state, InputModel.from_table(g, "design")).volumetric_3sigma)
    assert float(ds["am_vol3sigma_mean_m"].values[0]) < float(enc["am_vol3sigma_mean_m"].values[0])
