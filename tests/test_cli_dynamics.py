"""``tetracmm dynamics``: its JSON against the models it reports (short runs)."""

import json

import numpy as np
import pytest

import kinematics as kin
from errors import FrameModel, servo_friction_reversal, tripod_modes
from scripts.cli import main
from sim import ModelSettings

G = kin.load_geometry()


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_reports_the_twin_and_the_frame(capsys):
    out = _json(capsys, ["dynamics", "modes", "--json"])
    assert len(out["frequencies_hz"]) == 3 == len(out["damping_ratios"]) == len(out["mode_shapes"])
    # the vertical mode at home is the loop as tuned (tests/test_dynamics_modes.py checks the rest)
    assert out["frequencies_hz"][2] == pytest.approx(G.dynamics.servo.bandwidth, rel=1e-5)
    frame = FrameModel.from_geometry(G, bearings=False, gravity=(0.0, 0.0, -9.81))
    ref = tripod_modes(frame, kin.home_pose(G)).frequencies
    assert np.allclose(out["frame"]["frequencies_hz"], ref[:6], rtol=1e-12)


def test_settle_times_are_ordered_by_threshold(capsys, tmp_path):
    from rerun.chunk import RrdReader

    png, rrd = tmp_path / "settle.png", tmp_path / "settle.rrd"
    out = _json(capsys, ["dynamics", "settle", "--moves", "30", "--dwell", "0.1", "--json", "--png", str(png),
                         "--rrd", str(rrd)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    reader = RrdReader(str(rrd))
    summary = reader.store().summary()
    assert all(e in summary for e in ("/metrics/motor_b_command_m", "/metrics/motor_b_encoder_m", "/events"))
    (events,) = reader.store().stream().filter(content="/events", components="TextLog:text")
    rb = events.to_record_batch()
    text = [t[0] for t in rb.column("TextLog:text").to_pylist()]
    steps = dict(zip(text, rb.column("step").to_pylist()))
    dt = G.dynamics.integration.timestep
    # the events are at the first samples at or after the plan's exact end and the (interpolated) settle instant
    row = out["moves"][0]
    assert 0.0 <= steps["move of 30 mm ends"] * dt - row["move_end_s"] < dt
    lag = steps["settled within 0.1 um"] * dt - row["move_end_s"] - row["settle_time_s"]["1e-07"]
    assert 0.0 <= lag < dt
    (row,) = out["moves"]
    t1, t01 = row["settle_time_s"]["1e-06"], row["settle_time_s"]["1e-07"]
    assert 0.0 <= t1 <= t01 < 0.1 and t01 > 0
    # the sin^2 ramps' peak acceleration is as asked: pi v / (2 T)
    assert np.pi * row["speed_m_s"] / (2 * row["ramp_s"]) == pytest.approx(row["peak_acceleration_m_s2"])


def test_the_first_frequency_map_over_the_workspace(capsys):
    """--map: the grid at the home height holds, at the home tip, the twin's first frequency there
    (the top-level result at the default pose), and the 30 points' values as linear_modes gives them."""
    from sim import VirtualMachine, linear_modes

    out = _json(capsys, ["dynamics", "modes", "--map", "--map-pitch-mm", "50", "--json"])
    grid = out["map"]["grid"]
    xs, ys = np.array(grid["x_m"]), np.array(grid["y_m"])
    home = kin.home_pose(G).tip
    i, j = int(np.argmin(abs(xs - home[0]))), int(np.argmin(abs(ys - home[1])))
    assert grid["z_m"] == home[2] and len(grid["twin_first_hz"]) == len(xs) * len(ys) == 25
    assert grid["twin_first_hz"][i * len(ys) + j] == pytest.approx(out["frequencies_hz"][0], rel=1e-9)
    reachable = [f for f in grid["twin_first_hz"] if f is not None]
    assert 5 <= len(reachable) < 25 and min(reachable) < out["frequencies_hz"][0]  # the corners are out of reach
    vm = VirtualMachine(G, settings=ModelSettings.from_geometry(G))
    z = kin.inverse(G, np.array(out["map"]["tips_m"][:2]))
    assert np.allclose([linear_modes(vm, zk).frequencies_hz[0] for zk in z], out["map"]["twin_first_hz"][:2],
                       rtol=1e-9)


def test_modes_figure_and_recording(capsys, tmp_path):
    """--png: the frequencies and the map; --rrd: every mode (the twin's three, the frame's first
    three) animated over one period, the tip at the mode's amplitude along its shape."""
    from rerun.chunk import RrdReader

    png, rrd = tmp_path / "modes.png", tmp_path / "modes.rrd"
    out = _json(capsys, ["dynamics", "modes", "--map", "--json", "--png", str(png), "--rrd", str(rrd)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = RrdReader(str(rrd)).store().summary()
    names = [f"/modes/twin_{k + 1}_{f:.2f}Hz/tip" for k, f in enumerate(out["frequencies_hz"])]
    names += [f"/modes/frame_{k + 1}_{f:.2f}Hz/legs" for k, f in enumerate(out["frame"]["frequencies_hz"][:3])]
    assert all(n in summary for n in names), (names, summary)
    (tip,) = RrdReader(str(rrd)).store().stream().filter(content=names[0], components="Points3D:positions")
    pos = np.array([p[0] for p in tip.to_record_batch().column("Points3D:positions").to_pylist()], float)
    home = np.array(out["tip_m"])
    from scripts.cmd_dynamics import MODE_AMPLITUDE_M

    # float32 positions: the excursions are +- the amplitude along the shape (sin over the period)
    shape = MODE_AMPLITUDE_M * np.array(out["mode_shapes"][0])
    assert len(pos) == 32
    assert np.allclose(pos[8] - home, shape, atol=1e-5) and np.allclose(pos[24] - home, -shape, atol=1e-5)


def test_reversal_matches_the_closed_form(capsys, tmp_path):
    """Point 0 along x and y: the twin (model-based feedforward, the solver to 1e-12) meets the
    Coulomb closed form within 0.2 % (limit 5 %); the closed form with the frictions 10 % off
    misses it. The recording has both approaches' commanded and actual motors and the reversal."""
    from rerun.chunk import RrdReader

    png, rrd = tmp_path / "reversal.png", tmp_path / "reversal.rrd"
    out = _json(capsys, ["dynamics", "reversal", "--points", "1", "--json", "--png", str(png), "--rrd", str(rrd)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    store = RrdReader(str(rrd)).store()
    summary = store.summary()
    assert all(f"/reversal/{side}/motor_{leg}_{kind}_m" in summary for side in ("plus", "minus") for leg in "abc"
               for kind in ("command", "encoder"))
    (events,) = store.stream().filter(content="/events", components="TextLog:text")
    text = [x[0] for x in events.to_record_batch().column("TextLog:text").to_pylist()]
    rev = np.linalg.norm(out["reversal_vector_m"][0][0])
    assert any(f"reversal {rev * 1e6:.4f} um" in line for line in text), text
    assert max(out["closed_form_difference"][0][:2]) < 0.05
    p = kin.measuring_points(G)[0]
    s = ModelSettings.from_geometry(G)
    pose = kin.forward(G, kin.inverse(G, p))
    for axis in (0, 1):
        twin = np.array(out["reversal_vector_m"][0][axis])
        for scale, meets in ((1.0, True), (1.1, False), (0.9, False)):
            cf = servo_friction_reversal(G, pose, np.eye(3)[axis], scale * s.runner_frictionloss, s.motor_kp,
                                         joint_coulomb=scale * s.frame_frictionloss)
            assert (np.linalg.norm(twin - cf) <= 0.05 * np.linalg.norm(cf)) == meets, (axis, scale, twin, cf)
    # x, y: the soft friction's creep at rest only relaxes the reversal
    assert np.all(np.array(out["reversal_after_dwell_m"])[:, :2] <= np.array(out["reversal_error_m"])[:, :2])


def test_the_settle_time_converges_in_the_timestep(capsys):
    """RK4 (the study's default): halving the step changes the settle times of the 1 mm move by
    0.01 % (1 um: 11.786 and 11.784 ms) and 0.05 % (0.1 um: 31.241 and 31.227 ms; each step's
    command at its middle, the settle time from the plan's exact end); Euler at 0.1 ms gives
    20.0 ms to 0.1 um, 36 % off. (The 50 mm move ends within 0.1 um: its settle time is 0 at
    every step, no test of convergence.)"""
    dt = G.dynamics.integration.timestep
    t = np.array([list(_json(capsys, ["dynamics", "settle", "--moves", "1", "--dwell", "0.1", "--timestep", str(step),
                                      "--json"])["moves"][0]["settle_time_s"].values()) for step in (dt, dt / 2)])
    assert np.all(t[1] > 0) and np.all(np.abs(t[0] / t[1] - 1) < 1e-2), t  # the limit: < 1 %
    euler = _json(capsys, ["dynamics", "settle", "--moves", "1", "--dwell", "0.1", "--integrator", "Euler",
                           "--json"])["moves"][0]["settle_time_s"]["1e-07"]
    assert abs(euler / t[1, 1] - 1) > 0.05
