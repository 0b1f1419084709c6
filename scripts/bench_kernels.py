"""``tetracmm bench`` sections of the compiled kernels and of start-up (issue 12).

Each row is a dict (see :func:`row`) with the measured time, an in-run baseline and the
ratio the issue's target is stated in:

- ``trilaterate_fraction_of_copy_limit``: time of a copy of trilateration's inputs (n x 12
  float64, ``np.copyto`` into preallocated arrays) over the time of the trilateration: the
  fraction of the memory-bandwidth limit reached (target >= 0.4).
- ``mc_ratio_to_copy``: a Monte Carlo of 10^4 trials at the 30 measuring points over a copy of
  its data, the (M, n, 3) samples and the (M, N) inputs (target <= 10).
- ``am_ratio_to_copy``: the AM at 10^5 points over a copy of its data, what it reads (tip,
  pivots, lengths: 15 float64 a point) and what it returns (Jacobian 3 N, covariance, sigma,
  volumetric, semi-axes, nonlinearity: 3 N + 17 a point) (target <= 20).
- ``import_seconds``: best wall time of ``python -c "import kinematics, errors"`` against
  ``python -c "import numpy"`` (target <= 0.3 s; the packages load their submodules at first
  use, :mod:`kinematics._lazy`); ``import_all_seconds`` the same with every public name of both
  loaded (what a program using all of them pays; no target); ``cli_help_seconds`` the same for
  ``tetracmm --help`` against ``python -c pass``; ``numba_load_seconds`` what a process pays
  once to import numba and load the cached kernels (a first trilateration with the kernels
  against one without).

The kernel rows run with ``kinematics.jit.policy("1")`` after one warm-up call (the JIT or its
cache load is ``numba_load_seconds``, not throughput); each row also carries the numpy
reference's time (``numpy_seconds``) and the best CPU time of the process (all threads) beside
the best wall time (``cpu_seconds``, ``baseline_cpu_seconds``): on a machine that other jobs
keep busy, the wall time of a two-thread kernel suffers most, its CPU time least.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .common import best_time

__all__ = ["row", "bench_trilateration", "bench_monte_carlo", "bench_analytic_map", "bench_startup",
           "SECTIONS"]


def row(name, label, items, seconds, baseline_seconds, baseline, *, ratio, ratio_of, target=None,
        **extra):
    """One bench row. ``ratio_of``: how ``ratio`` is formed (printed and in the JSON);
    ``target``: (op, value) with op ">=" or "<=", or None."""
    met = None if target is None else bool(ratio >= target[1] if target[0] == ">=" else ratio <= target[1])
    return dict(name=name, label=label, items=items, seconds=seconds, items_per_second=items / seconds,
                baseline=baseline, baseline_seconds=baseline_seconds, speedup=baseline_seconds / seconds,
                ratio=ratio, ratio_of=ratio_of, target=None if target is None else f"{target[0]} {target[1]}",
                met=met, **extra)


def _best_wall_and_cpu(fn, repeat):
    """Best wall time and best CPU time of this process (all its threads) over ``repeat`` calls."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        c, t = time.process_time(), time.perf_counter()
        fn()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return wall, cpu


def _fast_and_numpy(fn, repeat):
    """(kernel wall, kernel CPU, numpy wall): the kernel after one warm-up call (its cache load
    or compilation is not throughput)."""
    from kinematics import jit

    with jit.policy("1"):
        fn()
        fast, cpu = _best_wall_and_cpu(fn, repeat)
    with jit.policy("0"):
        ref = best_time(fn, max(1, min(repeat, 3)))
    return fast, cpu, ref


def bench_trilateration(g, repeat: int, n: int = 1_000_000):
    from kinematics import trilaterate

    rng = np.random.default_rng(0)
    pivots = g.pivots(rng.uniform(*g.motor_stroke, size=(n, 3)))
    tips = np.array([0.0, 0.0, -0.325]) + rng.normal(0.0, 0.03, size=(n, 3))
    lengths = np.linalg.norm(pivots - tips[:, None, :], axis=-1)
    p_dst, l_dst = np.empty_like(pivots), np.empty_like(lengths)
    copy, copy_cpu = _best_wall_and_cpu(lambda: (np.copyto(p_dst, pivots), np.copyto(l_dst, lengths)), 2 * repeat)
    fast, cpu, ref = _fast_and_numpy(lambda: trilaterate(pivots, lengths), repeat)
    return [row("trilaterate_fraction_of_copy_limit", "trilaterate, fused kernel (Eqs 1-3)", n, fast, copy,
                "np.copyto of the n x 12 inputs", ratio=copy / fast, ratio_of="copy time / trilateration time",
                target=(">=", 0.4), numpy_seconds=ref, cpu_seconds=cpu, baseline_cpu_seconds=copy_cpu)]


def bench_monte_carlo(g, repeat: int, trials: int = 10_000):
    from errors import InputModel, NominalState, analytic_model, monte_carlo
    from kinematics import measuring_points

    state = NominalState.from_tips(g, measuring_points(g))
    inputs = InputModel.from_table(g, "design")
    cov = analytic_model(state, inputs).covariance
    samples = np.random.default_rng(1).normal(size=(trials, len(state), 3))
    drawn = inputs.draw(np.random.default_rng(2), (trials,))
    s_dst, d_dst = np.empty_like(samples), np.empty_like(drawn)
    copy, copy_cpu = _best_wall_and_cpu(lambda: (np.copyto(s_dst, samples), np.copyto(d_dst, drawn)), 4 * repeat)
    fast, cpu, ref = _fast_and_numpy(
        lambda: monte_carlo(state, inputs, np.random.default_rng(0), trials=trials, am_covariance=cov), repeat)
    return [row("mc_ratio_to_copy", f"MC {trials} trials x {len(state)} points (encoder, fused)",
                trials * len(state), fast, copy, "np.copyto of the (M, n, 3) samples + (M, N) inputs",
                ratio=fast / copy, ratio_of="MC time / copy time", target=("<=", 10.0), numpy_seconds=ref,
                cpu_seconds=cpu, baseline_cpu_seconds=copy_cpu)]


def bench_analytic_map(g, repeat: int, n: int = 100_000):
    from errors import InputModel, NominalState, analytic_model
    from kinematics import forward

    rng = np.random.default_rng(1)
    z = rng.uniform(*g.motor_stroke, size=(2 * n, 3)) * 0.5
    z = z[forward(g, z, strict=False, check_limits=False).ok][:n]
    state = NominalState.from_motors(g, z)
    inputs = InputModel.from_table(g, "actual")
    k = len(z)
    src = [np.ascontiguousarray(a) for a in (state.tip, state.pivots, state.lengths)]
    nq = inputs.covariance.shape[0]
    src += [rng.normal(size=(k, 3, nq)), rng.normal(size=(k, 3, 3)), rng.normal(size=(k, 3)),
            rng.normal(size=k), rng.normal(size=(k, 3)), rng.normal(size=k)]
    dst = [np.empty_like(a) for a in src]
    copy, copy_cpu = _best_wall_and_cpu(lambda: [np.copyto(d, s) for d, s in zip(dst, src)], 2 * repeat)
    fast, cpu, ref = _fast_and_numpy(lambda: analytic_model(state, inputs), repeat)
    return [row("am_ratio_to_copy", f"AM at {k} points (encoder, fused)", k, fast, copy,
                f"np.copyto of its inputs + outputs ({15 + 3 * nq + 17} float64 a point)", ratio=fast / copy,
                ratio_of="AM time / copy time", target=("<=", 20.0), numpy_seconds=ref,
                cpu_seconds=cpu, baseline_cpu_seconds=copy_cpu)]


def _wall(code: str, repeat: int, env=None):
    """Best wall time and best CPU time (user + system) of a fresh interpreter running
    ``code`` in the project's directory. The CPU time is the steadier figure on a busy machine."""
    import resource

    import kinematics

    root = Path(kinematics.__file__).resolve().parents[1]
    cmd = [sys.executable, "-c", code]
    wall = cpu = float("inf")
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(cmd, cwd=root, env=env, check=True, capture_output=True)
        wall = min(wall, time.perf_counter() - t)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = min(cpu, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return wall, cpu


def bench_startup(g, repeat: int):
    n = max(5, 2 * repeat)
    imp, imp_cpu = _wall("import kinematics, errors", n)
    bare, bare_cpu = _wall("import numpy", n)
    full, full_cpu = _wall("import kinematics, errors\n"
                           "for p in (kinematics, errors):\n    [getattr(p, n) for n in p.__all__]", n)
    cli, cli_cpu = _wall("import sys; sys.argv = ['tetracmm', '--help']\nimport runpy\ntry:\n"
                         "    runpy.run_module('scripts.cli', run_name='__main__')\nexcept SystemExit:\n    pass", n)
    nothing, nothing_cpu = _wall("pass", n)
    first = ("import numpy as np, kinematics as k\ng = k.load_geometry()\n"
             "p = g.pivots(np.zeros((1000, 3))); k.trilaterate(p, np.full((1000, 3), 0.425))")
    env1 = dict(os.environ, TETRACMM_NUMBA="1")
    env0 = dict(os.environ, TETRACMM_NUMBA="0")
    _wall(first, 1, env1)  # compile and cache, if not cached yet
    with_jit, with_cpu = _wall(first, max(3, repeat), env1)
    without, without_cpu = _wall(first, max(3, repeat), env0)
    return [row("import_seconds", "python -c 'import kinematics, errors'", 1, imp, bare, "python -c 'import numpy'",
                ratio=imp, ratio_of="seconds", target=("<=", 0.3), cpu_seconds=imp_cpu,
                baseline_cpu_seconds=bare_cpu),
            row("import_all_seconds", "every public name of kinematics and errors loaded", 1, full, bare,
                "python -c 'import numpy'", ratio=full, ratio_of="seconds", cpu_seconds=full_cpu,
                baseline_cpu_seconds=bare_cpu),
            row("cli_help_seconds", "tetracmm --help", 1, cli, nothing, "python -c pass",
                ratio=cli, ratio_of="seconds", target=("<=", 0.3), cpu_seconds=cli_cpu,
                baseline_cpu_seconds=nothing_cpu),
            row("numba_load_seconds", "first trilateration with the kernels (cached)", 1, with_jit, without,
                "the same with numpy", ratio=with_jit - without, ratio_of="seconds more, once a process",
                cpu_seconds=with_cpu, baseline_cpu_seconds=without_cpu)]


SECTIONS = [bench_trilateration, bench_monte_carlo, bench_analytic_map, bench_startup]
