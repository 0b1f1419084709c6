"""Small helpers shared by the subcommands: geometry loading, JSON and unit printing, option
types, progress on stderr."""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time

import numpy as np

from kinematics import MODES, TetracmmError

__all__ = ["load", "dump_json", "mm", "Progress", "Heartbeat", "finite_float", "int_at_least", "seed",
           "best_time", "UsageError", "PIPE_INTERVAL", "CLI_MODES", "add_executor_arguments", "add_sources_argument",
           "make_executor", "MAP_HALF_WIDTH", "home_plane_grid"]

#: seconds between two progress lines on a pipe (or a file)
PIPE_INTERVAL = 5.0
#: the measuring modes the commands offer (--mode): every one of kinematics.MODES (the fused mode
#: weighted by the readings' covariance of the run's Table 1 column)
CLI_MODES = MODES


class UsageError(TetracmmError):
    """A bad value or combination of command-line options (the message names the option)."""


def best_time(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls of ``fn()`` (seconds), for ``tetracmm bench``."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def add_executor_arguments(parser) -> None:
    """``--workers N`` and ``--scheduler ADDRESS``: where the command's independent tasks run."""
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local worker processes (default: one per core; 1 runs everything in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run the tasks on the Dask cluster of this scheduler (e.g. tcp://127.0.0.1:8786, "
                             "started with `dask scheduler` and `dask worker`) instead of local processes")


def add_sources_argument(parser, help: str) -> None:
    """``--sources table|all`` (:data:`errors.SOURCE_SETS`, the first the default): the input
    sources a command's model (and machines) hold; ``help`` says what they mean there."""
    from errors import SOURCE_SETS

    parser.add_argument("--sources", choices=SOURCE_SETS, default=SOURCE_SETS[0], help=help)


def make_executor(args):
    """The executor of ``--workers``/``--scheduler`` (checked: a bad count or an unreachable
    scheduler is a one-line error before any work). Make it before any other work: local
    workers are forked from this process as it is then."""
    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    if workers is not None and getattr(args, "scheduler", None):
        raise UsageError("give --workers or --scheduler, not both (the cluster's workers are the scheduler's)")
    from sim import executor

    run = getattr(args, "run", None)
    return executor(workers, getattr(args, "scheduler", None),
                    preload=(run.__module__,) if run is not None else ())


def load(args):
    """The machine of ``--config`` (or the nominal one)."""
    from kinematics import load_geometry

    return load_geometry(getattr(args, "config", None))


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dump_json(obj) -> None:
    """Print ``obj`` as JSON (SI units) on stdout."""
    json.dump(obj, sys.stdout, indent=2, default=_default, allow_nan=True)
    sys.stdout.write("\n")


def mm(x, digits=4) -> str:
    """Format metres as millimetres: a number or a vector."""
    a = np.asarray(x, dtype=float) * 1e3
    if a.ndim == 0:
        return f"{float(a):.{digits}f}"
    return "(" + ", ".join(f"{v:.{digits}f}" for v in a.ravel()) + ")"


def finite_float(text: str) -> float:
    """argparse type: a finite float."""
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"not a finite number: {text!r}")
    return v


def int_at_least(lowest: int):
    """argparse type: an integer >= ``lowest`` (the error names the value)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lowest}, got {text!r}")
        return v

    parse.__name__ = f"integer >= {lowest}"
    return parse


#: argparse type of ``--seed``: numpy's generators take integers >= 0
seed = int_at_least(0)


_last_line = [0.0]  # time.monotonic() of the last progress line on stderr (for the heartbeat)


class Progress:
    """Progress of a long command on stderr: a one-line bar on a terminal; on a pipe or a file
    a plain line every :data:`PIPE_INTERVAL` seconds (``label: 42 % (21/50), 12 s``), so a
    short command stays quiet and a long one is never silent."""

    def __init__(self, label: str, enabled: bool | None = None, interval: float = PIPE_INTERVAL):
        self.label = label
        self.tty = sys.stderr.isatty() if enabled is None else enabled
        self.interval = interval
        self._last = -1
        self._t0 = time.monotonic()
        self._printed = time.monotonic()
        self._lines = 0

    def __call__(self, done: int, total: int) -> None:
        if total <= 0:
            return
        pct = int(100 * done / total)
        if self.tty:
            if pct == self._last:
                return
            self._last = pct
            bar = "#" * (pct // 4)
            sys.stderr.write(f"\r{self.label} [{bar:<25}] {pct:3d}%")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
            _last_line[0] = time.monotonic()
            return
        now = time.monotonic()
        if now - self._printed >= self.interval or (done >= total and self._lines):
            if done >= total and pct == self._last:
                return
            self._last = pct
            self._printed = now
            self._lines += 1
            sys.stderr.write(f"{self.label.strip()}: {pct} % ({done}/{total}), {now - self._t0:.0f} s\n")
            sys.stderr.flush()
            _last_line[0] = now

    def close(self) -> None:
        if self.tty and self._last not in (-1, 100):
            sys.stderr.write("\n")
            sys.stderr.flush()


class Heartbeat:
    """While a command runs: a line ``tetracmm NAME: working, N s`` on stderr every
    ``interval`` seconds (default 20) in which no progress line was printed, so no long
    command is silent, even in a stage without progress (a command that fails sooner prints
    its one error line alone). A daemon thread; ``with Heartbeat(name):``."""

    def __init__(self, name: str, interval: float = 4 * PIPE_INTERVAL):
        self.name, self.interval = name, interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.fork_safe = True  # sim.executor may fork its workers beside it (its docstring)
        self._t0 = time.monotonic()

    def _beat(self):
        while not self._stop.wait(1.0):
            now = time.monotonic()
            if now - max(_last_line[0], self._t0) >= self.interval:
                _last_line[0] = now
                try:
                    if sys.stderr.isatty():
                        sys.stderr.write("\r")
                    sys.stderr.write(f"tetracmm {self.name}: working, {now - self._t0:.0f} s\n")
                    sys.stderr.flush()
                except (OSError, ValueError):  # stderr closed: stay quiet
                    return

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=2.0)
        return False


#: m, the workspace maps' square about the home tip (the workspace's footprint there, Fig 10)
MAP_HALF_WIDTH = 0.100


def home_plane_grid(g, pitch: float):
    """A workspace map's reachable grid points at the home height (pitch m, the square of
    :data:`MAP_HALF_WIDTH` about the home tip): (m, 3) tips, (m, 3) motors, (m,) reachable, the
    x and y axes."""
    from kinematics import forward, home_pose, inverse, limit_violations

    c = home_pose(g).tip
    ticks = np.arange(-MAP_HALF_WIDTH, MAP_HALF_WIDTH + pitch / 2, pitch)
    xx, yy = np.meshgrid(c[0] + ticks, c[1] + ticks, indexing="ij")
    tips = np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, c[2])], axis=-1)
    z, ok = inverse(g, tips, strict=False, check_limits=False)
    ok = np.asarray(ok, bool) & np.all(np.isfinite(z), axis=-1)
    pose = forward(g, np.where(ok[:, None], z, 0.0), strict=False, check_limits=False)
    ok &= ~np.any(np.stack(list(limit_violations(g, pose).values())), axis=0)
    ok &= np.linalg.norm(np.where(ok[:, None], pose.tip - tips, 0.0), axis=-1) < 1e-9
    return tips, z, ok, c[0] + ticks, c[1] + ticks
