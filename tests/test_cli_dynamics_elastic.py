"""``tetracmm dynamics`` on the elastic frame: modes against the coupled closed forms, the speed
study and the envelope (short runs)."""

import json

import numpy as np
import pytest

import kinematics as kin
from errors import InputModel, NominalState, analytic_model
from scripts.cli import main

G = kin.load_geometry()


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_of_the_elastic_twin_against_the_coupled_closed_forms(capsys):
    """The lowest three within 5 % of the independent model (legs as Ritz beams; measured 0.5 %),
    the lowest six within 0.5 % of the twin's own legs as hinged bars (measured 0.18 %)."""
    out = _json(capsys, ["dynamics", "modes", "--frame", "elastic", "--json"])
    assert out["frame_setting"] == "elastic" and len(out["frequencies_hz"]) >= 6
    ritz, hinge = out["coupled"]["ritz"], out["coupled"]["hinge"]
    assert np.all(np.abs(ritz["relative_difference"][:3]) < 5e-2)
    assert np.all(np.abs(hinge["relative_difference"][:6]) < 5e-3)
    # the frame bends: the servo-held elastic machine is not the rigid one
    rigid = _json(capsys, ["dynamics", "modes", "--json"])
    assert abs(out["frequencies_hz"][0] / rigid["frequencies_hz"][0] - 1) > 5e-2


def test_speed_reports_the_dynamic_error_per_trajectory(capsys, tmp_path):
    """Encoder mode: the lasers read the bent legs, the frame's deflection (tens of um on the
    100 mm/s line, ramps at 2 m/s^2) reaches the estimate only at second order (< 1e-4 of it);
    mechanism mode: the whole deflection is the dynamic error."""
    from rerun.chunk import RrdReader

    png, rrd = tmp_path / "speed.png", tmp_path / "speed.rrd"
    argv = ["dynamics", "speed", "--speeds", "1", "100", "--duration", "0.02", "--accel", "2", "--trajectories", "line"]
    out = _json(capsys, argv + ["--json", "--png", str(png), "--rrd", str(rrd)])
    assert out["speeds_m_s"] == pytest.approx([1e-3, 0.1]) and out["integrator"] == "RK4"
    r = out["trajectories"]["line"]
    assert len(r["max_dynamic_error_m"]) == 2 == len(r["rms_dynamic_error_m"])
    assert np.all(np.array(r["rms_dynamic_error_m"]) <= np.array(r["max_dynamic_error_m"]))
    assert r["max_deflection_m"][1] > 1e-6 and r["max_dynamic_error_m"][1] < 1e-4 * r["max_deflection_m"][1]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = RrdReader(str(rrd)).store().summary()
    assert all(e in summary for e in ("/vibration_x1000/legs", "/metrics/deflection_x_m", "/metrics/motor_a_encoder_m"))
    mech = _json(capsys, ["dynamics", "speed", "--speeds", "100", "--duration", "0.02", "--accel", "2",
                          "--trajectories", "line", "--mode", "mechanism", "--json"])["trajectories"]["line"]
    assert mech["max_dynamic_error_m"][0] == pytest.approx(r["max_deflection_m"][1], abs=5e-8)


def test_the_envelope_against_the_am_sigma(capsys, tmp_path):
    """Mechanism mode (the encoders and the nominal frame: the deflection, whole): the limits are
    where the measured errors cross 10 % of the AM's smallest sigma; the moves' error grows
    with the acceleration as the quasi-static inertial deflection does (x10 for x10)."""
    from rerun.chunk import RrdReader

    png, rrd = tmp_path / "envelope.png", tmp_path / "envelope.rrd"
    out = _json(capsys, ["dynamics", "envelope", "--mode", "mechanism", "--speeds", "1", "10", "--accels", "0.001",
                         "0.01", "--trajectories", "line", "--duration", "0.02", "--json", "--png", str(png),
                         "--rrd", str(rrd)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = RrdReader(str(rrd)).store().summary()
    assert all(e in summary for e in ("/vibration_x1000/legs", "/events"))
    state = NominalState.from_tips(G, kin.measuring_points(G))
    moves = np.array(out["move_max_dynamic_error_m"])
    assert 7.0 < moves[1] / moves[0] < 13.0
    for table, r in out["tables"].items():
        sigma = analytic_model(state, InputModel.from_table(G, table), mode="mechanism").sigma.min()
        assert r["threshold_m"] == pytest.approx(0.1 * sigma, rel=1e-12)
        a, bound = r["acceleration_limit_m_s2"], r["acceleration_limit_bound"]
        ok = moves <= r["threshold_m"]
        if bound == "above":
            assert ok.all() and a == out["accelerations_m_s2"][-1]
        elif bound == "below":
            assert not ok[0]
        else:
            assert ok[0] and not ok[1] and out["accelerations_m_s2"][0] < a < out["accelerations_m_s2"][1]
    # the actual table's sigma is ~80x the design's: its limits are no lower
    d, a = out["tables"]["design"], out["tables"]["actual"]
    assert a["acceleration_limit_m_s2"] >= d["acceleration_limit_m_s2"]
    assert a["speed_limit_m_s"] >= d["speed_limit_m_s"]
