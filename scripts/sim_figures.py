"""The issue's figures, measured: ``python -m scripts.sim_figures`` prints them (SI, plus nm).

* quasi-static agreement of the unperturbed machine with the kinematics (>= 200 random
  configurations across the workspace);
* a dynamic run at 10 mm/s: the constraint residual's maximum and simulated seconds per
  wall second with the Rerun log written;
* one explicit perturbation per source: the change of the estimation error over the 30
  measuring points, with the record's why.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

import kinematics as kin

from sim import Perturbation, VirtualMachine, build_trajectory, inject, run_trajectory, write_rrd

__all__ = ["quasi_static_agreement", "dynamic_figure", "perturbation_figures", "explicit_perturbations"]


def explicit_perturbations(geometry) -> list:
    """One explicit perturbation per source and the measuring mode it shows in; the Abbé and
    leg-angle ones at the size of Table 1's actual values."""
    t = geometry.error_table("actual")
    return [
        (inject("es", "a", offset=[1e-6, 0, 0]), "encoder"),
        (inject("eb", "b", offset=[1e-6, 0]), "paper"),
        (inject("em", "c", gap=2e-6), "encoder"),
        (inject("ed", "a", bias=1e-6, random={"bias": 1e-7}), "encoder"),
        (inject("ecos", "b", tilt=[1e-3, 0]), "encoder"),
        (inject("eab", "c", offset=t.eab_offset, angle=t.eab_angle), "encoder"),
        (inject("etheta", "a", rotation=[t.etheta / geometry.home_leg_length, 0]), "paper"),
        (inject("ep", None, offset=[0, 0, 0.5e-6]), "encoder"),
        (inject("motor_path", "b", position=[10e-6, 0, 0], tilt=[1e-4, 0]), "encoder"),
    ]


def quasi_static_agreement(g, n: int = 1000, seed: int = 0) -> dict:
    """Max |MuJoCo tip - forward|, max |estimate - true tip|, max residual over ``n`` configurations."""
    z = kin.random_configurations(g, np.random.default_rng(seed), n)
    vm = VirtualMachine(g)
    t = time.perf_counter()
    q = vm.measure(z)
    wall = time.perf_counter() - t
    return {"configurations": n, "max_tip_vs_forward_m": float(np.max(np.linalg.norm(q.tip_true - kin.forward(g, z).tip, axis=-1))),
            "max_estimation_error_m": float(q.estimation_error(g).max()),
            "max_constraint_residual_m": q.max_residual, "seconds_per_configuration": wall / n}


def dynamic_figure(g, name: str = "line", speed: float = 0.01) -> dict:
    """A dynamic run at ``speed``, logged to a temporary .rrd: residual and real-time factor."""
    import rerun  # noqa: F401  (start-up imports, outside the timing)

    vm = VirtualMachine(g)
    run = run_trajectory(vm, build_trajectory(name, g, speed, vm.model.opt.timestep))
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        write_rrd(Path(d) / "run.rrd", run, vm, g)
        log = time.perf_counter() - t
    wall = run.wall_seconds + log
    return {"trajectory": name, "speed_m_s": speed, "steps": run.steps, "sim_seconds": run.sim_seconds,
            "max_constraint_residual_m": float(run.residual.max()),
            "max_estimation_error_m": float(run.estimation_error(g).max()),
            "wall_seconds_with_log": wall, "real_time_factor_with_log": run.sim_seconds / wall,
            "real_time_factor_stepping": run.real_time_factor, "settings": run.settings}


def perturbation_figures(g) -> list:
    """Per explicit perturbation: max estimation error at the 30 points, clean and perturbed."""
    tips = kin.measuring_points(g)
    z = kin.inverse(g, tips)
    rows = []
    for injection, mode in explicit_perturbations(g):
        zz = z if mode == "encoder" else z + np.array([0.03, -0.02, 0.0])  # paper mode: no level pivots
        clean = VirtualMachine(g).measure(zz).estimation_error(g, mode)
        vm = VirtualMachine(g, Perturbation.of(injection), seed=1)
        err = vm.measure(zz).estimation_error(g, mode)
        rows.append({"source": injection.source, "mode": mode, "clean_max_m": float(clean.max()),
                     "perturbed_max_m": float(err.max()), "max_change_m": float(np.max(np.abs(err - clean))),
                     "why": injection.why})
    return rows


if __name__ == "__main__":
    g = kin.load_geometry()
    qs = quasi_static_agreement(g)
    print(f"quasi-static, {qs['configurations']} random configurations: |tip - forward| max "
          f"{qs['max_tip_vs_forward_m']:.2e} m, |estimate - tip| max {qs['max_estimation_error_m']:.2e} m, "
          f"residual max {qs['max_constraint_residual_m']:.2e} m, {qs['seconds_per_configuration'] * 1e3:.2f} ms each")
    for name in ("line", "raster"):
        dy = dynamic_figure(g, name)
        print(f"dynamic {name} at 10 mm/s, {dy['steps']} steps ({dy['settings']['integrator']}, "
              f"{dy['settings']['timestep'] * 1e3:g} ms): residual max {dy['max_constraint_residual_m']:.2e} m, "
              f"estimation error max {dy['max_estimation_error_m']:.2e} m, "
              f"{dy['real_time_factor_with_log']:.1f}x real time with the log "
              f"({dy['real_time_factor_stepping']:.1f}x stepping only)")
    print("explicit perturbations, 30 measuring points (max over points):")
    for r in perturbation_figures(g):
        print(f"  {r['source']:10s} {r['mode']:7s} clean {r['clean_max_m'] * 1e9:9.3f} nm -> "
              f"{r['perturbed_max_m'] * 1e9:11.3f} nm | {r['why']}")
