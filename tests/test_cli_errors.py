"""The command line's bad-input table: every case ends in exit 2, exactly one line on stderr
(naming the offending option or value), nothing on stdout, no traceback and no warning. And a
non-project exception is a bug: it is not swallowed."""

from __future__ import annotations

import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from scripts.cli import main

REPO = Path(__file__).resolve().parent.parent
HEARTBEAT = re.compile(r"tetracmm [\w-]+: working, \d+ s")
FILE = REPO / "pyproject.toml"  # an existing regular file (a directory's stand-in that is not one)
HOME = ["0", "0", "-324.5261"]  # the home tip (mm): the design cube's centre

# (case id, argv, text the one line must contain)
CASES = [
    ("ik-two-numbers", ["ik", "1", "2"], "required: Z"),
    ("ik-bare", ["ik"], "required: X, Y, Z"),
    ("ik-unreachable", ["ik", "400", "0", "0"], "unreachable"),
    ("ik-nan", ["ik", "0", "0", "nan"], "finite"),
    ("fk-two-numbers", ["fk", "--motors", "1", "2"], "expected 3 arguments"),
    ("fk-not-a-number", ["fk", "--motors", "1", "2", "x"], "invalid"),
    ("fk-stroke", ["fk", "--motors", "200", "0", "0"], "motor_stroke"),
    ("fk-overflow-no-warning", ["fk", "--motors", "1e300", "0", "0"], "motor_stroke"),
    ("config-missing", ["--config", "/nonexistent.toml", "fk", "--motors", "0", "0", "0"], "not found"),
    ("config-missing-after", ["fk", "--motors", "0", "0", "0", "--config", "/nonexistent.toml"], "not found"),
    ("config-not-toml", ["workspace", "--config", str(REPO / "README.md")], "not valid TOML"),
    ("config-directory", ["budget", "--config", str(REPO)], str(REPO)),
    ("unknown-command", ["frobnicate"], "invalid choice"),
    ("workspace-resolution", ["workspace", "--resolution", "-1"], "resolution"),
    ("workspace-memory", ["workspace", "--resolution", "0.01"], "above the limit"),
    ("workspace-coarse", ["workspace", "--resolution", "1e300"], "resolution"),
    ("workspace-png-dir-missing", ["workspace", "--png", "/nonexistent/dir/fig.png"], "--png"),
    ("workspace-png-under-a-file", ["workspace", "--png", f"{FILE}/fig.png"], "--png"),
    ("budget-memory", ["budget", "--mc", "1000000000"], "above the limit"),
    ("budget-seed", ["budget", "--seed", "-1"], "--seed"),
    ("budget-points", ["budget", "--points", "31"], "points must be between 1 and 30"),
    ("budget-mc", ["budget", "--mc", "1"], "--mc must be >= 2"),
    ("budget-max-trials", ["budget", "--max-trials", "5"], "--max-trials"),
    ("budget-png-under-a-file", ["budget", "--png", f"{FILE}/figs"], "--png"),
    ("simulate-seed", ["simulate", "--seed", "-1"], "--seed"),
    ("simulate-speed", ["simulate", "--speed", "-1"], "speed"),
    ("simulate-too-slow", ["simulate", "--speed", "1e-9"], "above the limit"),
    ("simulate-errors-gone", ["simulate", "--errors", "design"], "unrecognized arguments: --errors"),
    ("simulate-rrd-dir-missing", ["simulate", "--rrd", "/nonexistent/dir/run.rrd"], "--rrd"),
    ("simulate-rrd-is-a-dir", ["simulate", "--rrd", str(REPO)], "--rrd"),
    ("simulate-alpha", ["simulate", "--alpha", "1.5"], "--alpha"),
    ("budget-mode", ["budget", "--mode", "best"], "--mode"),
    ("alarm-machines", ["alarm", "--machines", "3"], "--machines"),
    ("alarm-calibration-machines-alone", ["alarm", "--calibration-machines", "2"],
     "--calibration-machines needs --calibration"),
    ("alarm-calibration-machines-zero", ["alarm", "--calibration", "--calibration-machines", "0"],
     "--calibration-machines"),
    ("sweep-mode", ["sweep", "--param", "theta_deg=68:68:1", "--mode", "best", "--out", "/nonexistent/x"], "--mode"),
    ("calibrate-seed", ["calibrate", "--seed", "-1"], "--seed"),
    ("calibrate-poses", ["calibrate", "--poses", "2"], "--poses must be >= 4"),
    ("calibrate-out-dir-missing", ["calibrate", "--out", "/nonexistent/dir/x.toml"], "does not exist"),
    ("calibrate-sources-kinematic", ["calibrate", "--machine", "kinematic", "--sources", "all"], "--sources all"),
    ("budget-sources", ["budget", "--sources", "some"], "--sources"),
    ("validate-machines", ["validate", "--machines", "3"], "--machines"),
    ("validate-seed", ["validate", "--seed", "-1"], "--seed"),
    ("validate-out-is-a-file", ["validate", "--out", str(FILE), "--machines", "10"], "--out"),
    ("validate-en-machines", ["validate", "--en-machines", "-1"], "--en-machines"),
    ("validate-sources", ["validate", "--sources", "most"], "--sources"),
    ("validate-elastic-machines", ["validate", "--sources", "all", "--elastic-machines", "5"], "--elastic-machines"),
    ("validate-elastic-machines-table", ["validate", "--elastic-machines", "20"], "--elastic-machines"),
    ("bench-repeat", ["bench", "--repeat", "0"], "--repeat"),
    ("acceptance-seed", ["acceptance", "--test", "probing", "--seed", "-1"], "--seed"),
    ("acceptance-no-test", ["acceptance"], "required: --test"),
    ("acceptance-mode", ["acceptance", "--test", "probing", "--mode", "sideways"], "--mode"),
    ("acceptance-values", ["acceptance", "--test", "probing", "--values", "none"], "--values"),
    ("acceptance-centre-nan", ["acceptance", "--test", "probing", "--centre", "0", "0", "nan"], "--centre"),
    ("acceptance-centre-two", ["acceptance", "--test", "probing", "--centre", "0", "0"], "--centre"),
    ("acceptance-outside-workspace", ["acceptance", "--test", "probing", "--centre", "0", "0", "-100"],
     "outside the workspace"),
    ("acceptance-mpe-a", ["acceptance", "--test", "length", "--mpe-um", "0", "666"], "A must be a positive"),
    ("acceptance-mpe-k", ["acceptance", "--test", "length", "--mpe-um", "0.25", "-666"], "K must be positive"),
    ("acceptance-mpe-one", ["acceptance", "--test", "length", "--mpe-um", "0.25"], "--mpe-um"),
    ("acceptance-uncalibrated-alone", ["acceptance", "--test", "length", "--uncalibrated"],
     "--uncalibrated needs --config"),
    ("acceptance-png-dir-missing", ["acceptance", "--test", "probing", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("compliance-force-nan", ["compliance", "--force-N", "0", "0", "nan"], "finite"),
    ("compliance-force-two", ["compliance", "--force-N", "0", "1"], "expected 3 arguments"),
    ("compliance-magnify", ["compliance", "--magnify", "-1"], "--magnify"),
    ("compliance-pitch", ["compliance", "--png", "/tmp/x.png", "--map-pitch-mm", "0.1"], "--map-pitch-mm"),
    ("compliance-png-dir-missing", ["compliance", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("thermal-resolution", ["thermal", "--resolution", "0"], "--resolution"),
    ("thermal-delta-t-nan", ["thermal", "--delta-T", "nan"], "--delta-T"),
    ("thermal-gradient-two", ["thermal", "--gradient-K-per-m", "1", "2"], "expected 3 arguments"),
    ("thermal-png-dir-missing", ["thermal", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("acceptance-png-under-a-file", ["acceptance", "--test", "probing", "--png", f"{FILE}/x.png"], "--png"),
    ("acceptance-rrd-dir-missing", ["acceptance", "--test", "probing", "--rrd", "/nonexistent/dir/x.rrd"], "--rrd"),
    ("acceptance-rrd-is-a-dir", ["acceptance", "--test", "probing", "--rrd", str(REPO)], "--rrd"),
    ("dynamics-no-study", ["dynamics"], "STUDY"),
    ("dynamics-modes-unreachable", ["dynamics", "modes", "--at", "400", "0", "0"], "unreachable"),
    ("dynamics-settle-outside", ["dynamics", "settle", "--moves", "1000"], "unreachable"),
    ("dynamics-settle-accel", ["dynamics", "settle", "--accel", "-1"], "--accel"),
    ("dynamics-settle-timestep", ["dynamics", "settle", "--timestep", "0"], "--timestep"),
    ("dynamics-settle-speed", ["dynamics", "settle", "--speed", "-1"], "--speed"),
    ("dynamics-settle-moves", ["dynamics", "settle", "--moves", "-1"], "--moves"),
    ("dynamics-speed-negative", ["dynamics", "speed", "--speeds", "1", "-1"], "--speeds"),
    ("dynamics-speed-accel", ["dynamics", "speed", "--accel", "-0.5"], "--accel"),
    ("dynamics-speed-outside", ["dynamics", "speed", "--speeds", "100", "--duration", "2"], "outside stroke"),
    # which warning MuJoCo raises first (mjWARN_BADQACC, mjWARN_INERTIA, ...) depends on its solver's settings
    ("dynamics-speed-unstable", ["dynamics", "speed", "--speeds", "1", "--trajectories", "line", "--duration", "0.05",
                                 "--timestep", "0.002"], "run stopped"),
    ("dynamics-modes-map-pitch", ["dynamics", "modes", "--map", "--map-pitch-mm", "0"], "--map-pitch-mm"),
    ("dynamics-modes-elastic-rrd", ["dynamics", "modes", "--frame", "elastic", "--rrd", "/tmp/m.rrd"], "--rrd"),
    ("dynamics-speed-png-dir-missing", ["dynamics", "speed", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("dynamics-speed-frame", ["dynamics", "speed", "--frame", "soft"], "--frame"),
    ("dynamics-envelope-fraction", ["dynamics", "envelope", "--fraction", "0"], "--fraction"),
    ("dynamics-envelope-accels", ["dynamics", "envelope", "--accels", "0.1", "-1"], "--accels"),
    ("dynamics-envelope-move-accel", ["dynamics", "envelope", "--move-accel", "-1"], "--move-accel"),
    ("dynamics-envelope-rrd-is-a-dir", ["dynamics", "envelope", "--rrd", str(REPO)], "--rrd"),
    ("dynamics-reversal-points", ["dynamics", "reversal", "--points", "31"], "--points"),
    ("dynamics-settle-png-dir-missing", ["dynamics", "settle", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("dynamics-settle-rrd-is-a-dir", ["dynamics", "settle", "--rrd", str(REPO)], "--rrd"),
    ("dynamics-reversal-approach", ["dynamics", "reversal", "--approach", "-1"], "--approach"),
    ("dynamics-reversal-outside", ["dynamics", "reversal", "--at", "400", "0", "0"], "unreachable"),
    ("dynamics-reversal-ramp-zero", ["dynamics", "reversal", "--ramp", "0"], "--ramp"),
    ("dynamics-reversal-ramp-negative", ["dynamics", "reversal", "--ramp", "-0.1"], "--ramp"),
    ("dynamics-reversal-at-and-points", ["dynamics", "reversal", "--points", "2", "--at", *HOME], "--at"),
    ("dynamics-reversal-rrd-is-a-dir", ["dynamics", "reversal", "--rrd", str(REPO)], "--rrd"),
    ("dynamics-modes-png-dir-missing", ["dynamics", "modes", "--png", "/nonexistent/dir/x.png"], "--png"),
    ("dynamics-modes-rrd-is-a-dir", ["dynamics", "modes", "--rrd", str(REPO)], "--rrd"),
    ("uncertainty-seed", ["uncertainty", "--task", "sphere", "--at", *HOME, "--seed", "-1"], "--seed"),
    ("uncertainty-rrd-is-a-dir", ["uncertainty", "--task", "sphere", "--at", *HOME, "--trials", "100",
                                  "--rrd", str(REPO)], "--rrd"),
    ("uncertainty-rrd-dir-missing", ["uncertainty", "--task", "sphere", "--at", *HOME, "--trials", "100",
                                     "--rrd", "/nonexistent/dir/x.rrd"], "--rrd"),
    ("uncertainty-no-task", ["uncertainty"], "--task is required"),
    ("uncertainty-task", ["uncertainty", "--task", "cone", "--at", *HOME], "--task"),
    ("uncertainty-at-three-for-distance", ["uncertainty", "--task", "distance", "--at", *HOME], "needs 6 numbers"),
    ("uncertainty-at-nan", ["uncertainty", "--task", "sphere", "--at", "0", "0", "nan"], "--at"),
    ("uncertainty-sphere-three-points", ["uncertainty", "--task", "sphere", "--at", *HOME, "--points", "3"],
     "at least 4 points, got 3"),
    ("uncertainty-points-zero", ["uncertainty", "--task", "sphere", "--at", *HOME, "--points", "0"], "--points"),
    ("uncertainty-diameter", ["uncertainty", "--task", "sphere", "--at", *HOME, "--diameter", "-5"],
     "diameter must be > 0"),
    ("uncertainty-normal-zero", ["uncertainty", "--task", "plane", "--at", "10", "20", "-354.5", "--normal", "0", "0",
                                 "0"], "normal"),
    ("uncertainty-misses", ["uncertainty", "--task", "plane", "--at", "10", "20", "-354.5", "--approach", "1", "0",
                            "0", "--trials", "100"], "misses the artefact"),
    ("uncertainty-outside-workspace", ["uncertainty", "--task", "sphere", "--at", "0", "0", "-100", "--trials", "100"],
     "outside the workspace"),
    ("uncertainty-state-missing-file", ["uncertainty", "--task", "sphere", "--at", *HOME, "--state", "calibrated",
                                        "/nonexistent.toml"], "does not exist"),
    ("uncertainty-state-no-record", ["uncertainty", "--task", "sphere", "--at", *HOME, "--state", "calibrated",
                                     str(REPO / "models" / "machine.toml")], "no calibration record"),
    ("uncertainty-state-sideways", ["uncertainty", "--task", "sphere", "--at", *HOME, "--state", "sideways"],
     "--state must be"),
    ("uncertainty-values", ["uncertainty", "--task", "sphere", "--at", *HOME, "--values", "nominal"], "--values"),
    ("uncertainty-trials", ["uncertainty", "--task", "sphere", "--at", *HOME, "--trials", "1"], "--trials"),
    ("uncertainty-digits", ["uncertainty", "--task", "sphere", "--at", *HOME, "--digits", "0"], "--digits"),
    ("uncertainty-max-trials", ["uncertainty", "--task", "sphere", "--at", *HOME, "--max-trials", "5000"],
     "--max-trials must be at least two blocks"),
    ("uncertainty-max-trials-fixed", ["uncertainty", "--task", "sphere", "--at", *HOME, "--trials", "100",
                                      "--max-trials", "50000"], "not with --trials"),
    ("uncertainty-workers-alone", ["uncertainty", "--task", "sphere", "--at", *HOME, "--workers", "2"],
     "--workers: only with --validate"),
    ("uncertainty-machines-alone", ["uncertainty", "--task", "sphere", "--at", *HOME, "--machines", "20"],
     "--machines: only with --validate"),
    ("uncertainty-validate-task", ["uncertainty", "--validate", "--task", "sphere"], "--task: not with --validate"),
    ("uncertainty-validate-state", ["uncertainty", "--validate", "--state", "calibrated", str(FILE)],
     "--state: not with --validate"),
    ("uncertainty-validate-machines", ["uncertainty", "--validate", "--machines", "0"], "--machines"),
    ("uncertainty-validate-workers", ["uncertainty", "--validate", "--workers", "0"], "--workers must be >= 1"),
    ("uncertainty-validate-both", ["uncertainty", "--validate", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
     "not both"),
    ("uncertainty-validate-scheduler", ["uncertainty", "--validate", "--scheduler", "tcp://127.0.0.1:1"],
     "Dask scheduler"),
]


@pytest.fixture(scope="module")
def results():
    """Every case run once, four at a time: ``{case id: CompletedProcess}``."""
    def one(case):
        return case[0], subprocess.run([sys.executable, "-m", "scripts.cli", *case[1]], cwd=REPO,
                                       capture_output=True, text=True, timeout=120)

    with ThreadPoolExecutor(4) as pool:
        return dict(pool.map(one, CASES))


@pytest.mark.parametrize("case, argv, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_line_and_exit_2(results, case, argv, message):
    res = results[case]
    # the heartbeat (scripts.common.Heartbeat) speaks after 20 s of silence whatever follows, as
    # the README says: on a loaded machine a case that imports the simulator may reach it first
    lines = [ln for ln in res.stderr.strip().splitlines() if not HEARTBEAT.fullmatch(ln)]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1, res.stderr  # no traceback, no warning, no progress before the error
    assert message in lines[0] and lines[0].startswith("tetracmm")
    assert res.stdout == ""


def test_ik_help_is_usage_not_a_traceback():
    res = subprocess.run([sys.executable, "-m", "scripts.cli", "ik", "--help"], cwd=REPO, capture_output=True,
                         text=True)
    assert res.returncode == 0 and "Traceback" not in res.stderr
    assert "X Y Z" in res.stdout and "--config" in res.stdout


def test_a_bug_is_not_swallowed(monkeypatch):
    """Any exception that is not the project's, an OSError or an interrupt shows its traceback."""
    import scripts.cmd_kinematics as k

    def broken(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(k, "run_fk", broken)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["fk", "--motors", "0", "0", "0"])
    code = ("import sys, scripts.cmd_kinematics as k\n"
            "def broken(args): raise KeyError('a bug')\n"
            "k.run_fk = broken\n"
            "from scripts.cli import main\n"
            "sys.exit(main(['fk', '--motors', '0', '0', '0']))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 1 and "Traceback" in res.stderr and "KeyError: 'a bug'" in res.stderr


def test_a_broken_pipe_ends_quietly():
    cmd = [sys.executable, "-m", "scripts.cli", "budget", "--points", "30", "--mc", "200"]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # the reader goes away, as `| head -1` does
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 0 and err == "", err
