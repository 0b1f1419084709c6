"""``tetracmm bench`` sections of the simulator, each against a bare MuJoCo baseline in the same run.

* ``quasi_static_ratio_to_mj_forward``: one quasi-static configuration of a perturbed machine
  (Table 1 actual values, random parts drawn; new motor commands every repeat, so the batched
  start is included) against one ``mj_forward`` of the same model (issue 12: <= 8).
* ``ensemble_machine_ratio_to_compile``: one machine of an ensemble (its draw, edits, the 30
  measuring points, the estimates in both modes; a task of 25 machines) against one bare
  compile of the same perturbed model (issue 12: <= 3).
* ``rollout_ratio_to_mj_step``: a recorded dynamic run (``run_trajectory``: state, sensors,
  body poses and loop residuals of every step) against a bare ``mj_step`` loop from Python
  with the same controls on the same model, as steps per second (issue 12: >= 0.8).
* the dynamic run with its Rerun log, as before (the row's name gives the real-time factor).

Each row is ``(name, items, seconds, baseline_seconds, baseline_name, extras)``: ``seconds``
for ``items`` of the work, ``baseline_seconds`` for ``items`` of the baseline; ``extras`` has
the ``ratio`` the issue states its target in and the ``target``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from .common import best_time

__all__ = ["bench_quasi_static", "bench_ensemble_machine", "bench_rollout", "bench_dynamic_run", "SECTIONS"]


def paired(fast, base, rounds: int) -> tuple[float, float, float]:
    """``fast()`` and ``base()`` alternately, ``rounds`` times each (a busy machine slows both
    alike): the medians of their times and the median of the per-round ratios fast / base."""
    f, b = [], []
    for _ in range(max(1, rounds)):
        f.append(_timed(fast))
        b.append(_timed(base))
    f, b = np.array(f), np.array(b)
    return float(np.median(f)), float(np.median(b)), float(np.median(f / b))


def _per_call(fn, n: int, repeat: int) -> float:
    """Best over ``repeat`` of the mean time of ``n`` calls of ``fn`` (s)."""
    best = float("inf")
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def bench_quasi_static(g, repeat: int, n: int = 30):
    import mujoco

    from kinematics import random_configurations
    from sim import Perturbation, VirtualMachine
    from sim.validation import ENSEMBLE_SOURCES

    rounds = max(3, repeat)
    vm = VirtualMachine(g, Perturbation.draw(g, "actual", seed=1, sources=ENSEMBLE_SOURCES), seed=2)
    batches = iter(random_configurations(g, np.random.default_rng(5), n * (2 * rounds + 2)).reshape(-1, n, 3))
    vm.measure(next(batches))  # first use: the template's start data
    m, d = vm.model, vm.data

    def forwards():
        for _ in range(n):
            mujoco.mj_forward(m, d)

    fast, base, ratio = paired(lambda: vm.measure(next(batches)), forwards, rounds)
    z = next(batches)
    vm.measure(z)
    _, _, warm = paired(lambda: vm.measure(z), forwards, rounds)  # the start cached (the ensembles' case)
    return [("quasi_static_ratio_to_mj_forward", n, fast, base, "mj_forward of the same model",
             {"ratio": ratio, "target": "<= 8", "warm_ratio": warm,
              "note": f"{n} new motor commands per batch (the batched start included); warm_ratio: the same "
                      "commands again (the ensembles' case, the start cached); medians of paired rounds"})]


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def bench_ensemble_machine(g, repeat: int, machines: int = 25):
    from kinematics import inverse, measuring_points
    from sim import Perturbation, machine_spec, task_seeds
    from sim.validation import ENSEMBLE_SOURCES, machine_errors

    rounds = max(3, repeat)
    z = inverse(g, measuring_points(g))
    seeds = task_seeds(123, machines * (rounds + 1), 2)
    machine_errors(seeds[:machines], g, "actual", z, ("encoder", "paper"), strict=False)  # templates built
    chunks = iter(range(1, rounds + 1))
    spec = Perturbation.draw(g, "actual", seed=seeds[0][0], sources=ENSEMBLE_SOURCES).apply(machine_spec(g))

    def task():
        k = next(chunks)
        machine_errors(seeds[machines * k:machines * (k + 1)], g, "actual", z, ("encoder", "paper"), strict=False)

    def compiles():
        for _ in range(machines):
            spec.compile()

    fast, base, ratio = paired(task, compiles, rounds)
    return [("ensemble_machine_ratio_to_compile", machines, fast, base, "bare compile of the same perturbed model",
             {"ratio": ratio, "target": "<= 3",
              "note": "per machine: draw, edits, 30 configurations, estimates in both modes (a task of 25 "
                      "machines); medians of paired rounds"})]


def bench_rollout(g, repeat: int, speed: float = 0.01):
    import mujoco

    from sim import VirtualMachine, build_trajectory, run_trajectory

    vm = VirtualMachine(g)
    tr = build_trajectory("line", g, speed, vm.model.opt.timestep)
    ctrl = vm.slide_positions(tr.motors)
    run_trajectory(vm, tr)  # first use: the recording model

    def bare():
        vm.reset()
        m, d = vm.model, vm.data
        for k in range(len(ctrl)):
            d.ctrl[:] = ctrl[k]
            mujoco.mj_step(m, d)

    fast, base, ratio = paired(lambda: run_trajectory(vm, tr), bare, max(3, repeat))
    return [("rollout_ratio_to_mj_step", len(ctrl), fast, base, "bare mj_step loop from Python",
             {"ratio": 1.0 / ratio, "target": ">= 0.8",
              "note": "steps per second of the recorded run (state, sensors, body poses, loop residuals) over "
                      "those of the bare loop; medians of paired rounds"})]


def bench_dynamic_run(g, repeat: int, speed: float = 0.01):
    """The default line at ``speed`` m/s, recorded and logged to an .rrd (issue: >= 20x real time)."""
    import mujoco
    import rerun  # noqa: F401  (one-off imports are start-up, not part of the run)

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


SECTIONS = [bench_quasi_static, bench_ensemble_machine, bench_rollout, bench_dynamic_run]
