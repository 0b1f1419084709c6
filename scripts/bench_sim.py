"""``tetracmm bench`` section of the simulator: a dynamic run with its Rerun log.

The baseline is the bare MuJoCo loop (``mj_step`` with the same controls, nothing read or
recorded) on the same model and steps, measured in the same run; the row's name gives the
run's simulated seconds per wall second.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from .common import best_time

__all__ = ["bench_dynamic_run", "SECTIONS"]


def bench_dynamic_run(g, repeat: int, speed: float = 0.01):
    """The default line at ``speed`` m/s, recorded and logged to an .rrd (issue: >= 20x real time)."""
    import mujoco
    import rerun  # noqa: F401  (one-off imports are start-up, not part of the run)
    import trimesh  # noqa: F401

    from sim import VirtualMachine, build_trajectory, run_trajectory, write_rrd

    vm = VirtualMachine(g)
    tr = build_trajectory("line", g, speed, vm.model.opt.timestep)
    ctrl = vm.slide_positions(tr.motors)

    def run_and_log():
        with tempfile.TemporaryDirectory() as tmp:
            write_rrd(Path(tmp) / "bench.rrd", run_trajectory(vm, tr), vm, g)

    def bare():
        vm.reset()
        m, d = vm.model, vm.data
        for k in range(len(ctrl)):
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d)

    fast = best_time(run_and_log, max(1, min(repeat, 2)))
    base = best_time(bare, max(1, min(repeat, 2)))
    sim_s = len(ctrl) * vm.model.opt.timestep
    return [(f"dynamic run + .rrd, line 10 mm/s ({sim_s / fast:.0f}x real time)", len(ctrl), fast, base,
             f"bare mj_step loop, {sim_s / base:.0f}x real time")]


SECTIONS = [bench_dynamic_run]
