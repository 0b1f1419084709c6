"""errors.budget and ``tetracmm budget``: JSON keys, units, exit codes, figures."""

import json
import subprocess
import sys

import numpy as np
import pytest

from errors import error_budget
from scripts.cli import main

POINT_KEYS = {"tip", "pivots", "lengths", "am_sigma_m", "mc_sigma_m", "am_volumetric_3sigma_m",
              "mc_volumetric_3sigma_m", "gum_s1_validated"}


def test_budget_dict(geometry):
    b = error_budget(geometry, values="actual", points=4, trials=2000, seed=3)
    d = b.to_dict()
    assert {"points", "contributions", "mc_trials"} <= set(d)
    assert len(d["points"]) == 4 and d["mc_trials"] == 2000
    assert POINT_KEYS <= set(d["points"][0])
    assert sum(d["contributions"].values()) == pytest.approx(1.0, rel=1e-12)
    assert np.shape(d["points"][0]["pivots"]) == (3, 3)
    json.dumps(d, default=lambda o: o.tolist() if hasattr(o, "tolist") else o)


def test_paper_claim_reported(geometry):
    b = error_budget(geometry, points=30, trials=100)
    pc = b.paper_claim
    s = np.asarray(pc["encoder"]["model_sigma_mean_m"])
    # our model with the design values: about 420, 420, 257 nm, not the paper's 70, 60, 50 nm
    assert np.all(s > 3 * np.array([70e-9, 60e-9, 50e-9]))
    assert pc["encoder"]["es_share"] > 0.999


def test_cli_json(capsys):
    assert main(["budget", "--points", "3", "--mc", "500", "--seed", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mc_trials"] == 500 and len(d["points"]) == 3
    assert POINT_KEYS <= set(d["points"][0])
    assert d["points"][0]["am_sigma_m"][0] < 1e-6  # SI


def test_cli_table_and_png(capsys, tmp_path):
    assert main(["budget", "--values", "actual", "--mode", "paper", "--points", "30", "--mc", "1000",
                 "--png", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "first order FAILS" in out and "um" in out
    assert (tmp_path / "fig12_volumetric.png").stat().st_size > 10_000
    assert (tmp_path / "fig13_am_vs_mc.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, match", [
    (["budget", "--points", "31"], "points must be between 1 and 30"),
    (["budget", "--mc", "1"], "--mc must be >= 2"),
])
def test_cli_bad_input(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1


def test_import_errors_loads_no_simulator():
    code = ("import sys, errors, errors.budget; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'rerun')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
