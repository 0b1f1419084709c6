"""One executor layer for every job made of independent tasks: local processes or a Dask cluster.

:func:`executor` gives an :class:`Executor`:

* ``workers=1``: the tasks run here, one after another (no process is started);
* ``workers=N`` (default: one per core): N local worker processes
  (``concurrent.futures.ProcessPoolExecutor``), started when the executor is made. They are
  forked (start-up in milliseconds) when this process runs no other thread yet, as the command
  line's is when it makes its executor first; otherwise they come from a fork server (a fork
  of a process with threads would inherit thread pools without their threads);
* ``scheduler="tcp://host:port"``: a Dask distributed cluster (a ``dask scheduler`` with its
  ``dask worker`` processes), through ``distributed.Client`` (Dask is imported only then). An
  address that does not answer within ``timeout`` seconds raises
  :class:`SchedulerUnreachable` before any task is sent.

Tasks are top-level functions with picklable arguments (a ``Geometry``, arrays, seeds: a
compiled ``MjModel`` pickles, an ``MjSpec`` does not, so tasks rebuild their models from the
geometry; each worker process keeps its compiled templates, :func:`sim.engine.template`).
Results come back in task order. A job splits its work into tasks whose contents do not
depend on the number of workers (fixed chunk sizes, one seed per task from
``numpy.random.SeedSequence.spawn``, :func:`task_seeds`), so its result is bit-identical for
1, 2 or N workers and for local processes or Dask.
"""

from __future__ import annotations

import os
import sys
import threading

import numpy as np

from .exceptions import SimError, SimInputError

__all__ = ["Executor", "executor", "gather", "SchedulerUnreachable", "task_seeds", "chunks", "default_workers"]


class SchedulerUnreachable(SimError):
    """The Dask scheduler at ``address`` did not answer."""

    def __init__(self, address: str, detail: str):
        self.address = address
        super().__init__(f"cannot reach the Dask scheduler at {address!r}: {detail}")


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


def task_seeds(seed: int, n: int, *key: int) -> list:
    """``n`` independent integer seed pairs ``(a, b)`` for ``n`` tasks: the children of
    ``SeedSequence([seed, *key])`` by ``spawn``, each giving two 32-bit seeds (e.g. a
    machine's draw and its sensors' noise)."""
    root = np.random.SeedSequence([int(seed), *map(int, key)])
    return [tuple(int(v) for v in child.generate_state(2, dtype=np.uint32)) for child in root.spawn(int(n))]


def chunks(items, size: int) -> list:
    """``items`` in consecutive lists of ``size`` (the last shorter): task contents that do not
    depend on the number of workers."""
    items = list(items)
    size = max(1, int(size))
    return [items[i:i + size] for i in range(0, len(items), size)]


class _Done:
    """A finished result with the interface of a future."""

    def __init__(self, value=None, error=None):
        self._value, self._error = value, error

    def result(self):
        if self._error is not None:
            raise self._error
        return self._value


def _noop():
    return os.getpid()


def _worker_threads(n: int) -> None:
    """A local worker's initializer: its compiled kernels' thread pool (numba's ``prange``) gets
    ``n`` threads, its share of the cores, so the workers do not oversubscribe them (one worker
    per core: one thread each, as Dask's nanny sets ``OMP_NUM_THREADS=1`` for its workers). With
    more threads than free cores, a parallel region's barrier spins waiting for a thread that is
    not running: about 2x the CPU of the same work on one thread (the workspace's flood fill
    beside the other tasks, measured). Results do not change: each point of a kernel is
    computed alone. numba reads the variable at its import (after the fork); if it is imported
    already, its setting is changed. A smaller ``NUMBA_NUM_THREADS`` set by the user is kept."""
    try:
        n = max(1, min(n, int(os.environ.get("NUMBA_NUM_THREADS", n))))
    except ValueError:  # not a number: numba's own error at its import, as without this
        return
    os.environ["NUMBA_NUM_THREADS"] = str(n)
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(min(n, sys.modules["numba"].config.NUMBA_NUM_THREADS))


def _threads_per_worker(workers: int) -> int:
    """The threads of each of ``workers`` local worker processes' kernels: the cores split among them."""
    return max(1, default_workers() // max(1, int(workers)))


#: imported on every Dask worker (and by a fork server) before any task: the packages import
#: scipy's modules where they first use them, and a Dask worker's first imports may run on two
#: threads at once
PRELOAD = ("sim", "sim.validation", "sim.calibration", "sim.metrology", "sim.design",
           "scipy.special", "scipy.linalg", "scipy.optimize")


def _preload(modules) -> list:
    """Import ``modules`` (run on every worker before any task)."""
    import importlib

    return [importlib.import_module(m).__name__ for m in modules]


def _only_fork_safe_threads() -> bool:
    """Whether every other Python thread of this process is marked ``fork_safe`` (a thread that
    holds nothing a forked child uses, e.g. the command line's heartbeat, which only waits on its
    own event and writes a line after 20 s of silence, long after the workers are forked here)."""
    me = threading.current_thread()
    return all(t is me or getattr(t, "fork_safe", False) for t in threading.enumerate())


def _native_pool_running() -> bool:
    """Whether this process runs a native thread pool that a fork must not inherit: numba's
    parallel kernels' (its GNU OpenMP layer terminates a forked child: "fork() called from a
    process already using GNU OpenMP"). Python's own threads are counted separately."""
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    return bool(parallel is not None and getattr(parallel, "_is_initialized", False))


class Executor:
    """Runs tasks here, in local processes or on a Dask cluster (see the module docstring).

    Attributes
    ----------
    workers : int     the worker processes (1: here)
    kind : "serial" | "processes" | "dask"
    address : str or None
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *, timeout: float = 5.0,
                 preload=()):
        self.address = scheduler
        self._pool = self._client = None
        modules = list(dict.fromkeys([*PRELOAD, *preload]))
        if scheduler is not None:
            self.kind = "dask"
            self._client = _connect(scheduler, timeout)
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
            # import the tasks' modules on every worker first: a Dask worker unpickles a task on
            # one thread while it runs another on a second, and two first imports of one package
            # from two threads can deadlock
            try:
                self._client.run(_preload, modules)
            except Exception as exc:  # noqa: BLE001 (any worker-side import failure)
                self.close()
                raise SimError(f"the Dask workers at {scheduler} cannot import the tasks' modules "
                               f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__}): start them "
                               "where this package is importable") from None
            return
        n = default_workers() if workers is None else int(workers)
        if n < 1:
            raise SimInputError(f"workers must be >= 1, got {workers}")
        self.workers = n
        self.kind = "serial" if n == 1 else "processes"
        if n > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            method = "fork" if _only_fork_safe_threads() and not _native_pool_running() else "forkserver"
            ctx = multiprocessing.get_context(method)
            if method == "forkserver":
                ctx.set_forkserver_preload(modules)
            self._pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_threads,
                                             initargs=(_threads_per_worker(n),))
            self._pool.submit(_noop)  # start (fork) the workers now, before this process starts threads

    # ---- tasks -------------------------------------------------------------------------------
    def submit(self, fn, *args, **kwargs):
        """Start ``fn(*args, **kwargs)``; returns an object with ``result()``."""
        if self._client is not None:
            return self._client.submit(fn, *args, pure=False, **kwargs)
        if self._pool is not None:
            return self._pool.submit(fn, *args, **kwargs)
        try:
            return _Done(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 (re-raised by result(), as a pool would)
            return _Done(error=exc)

    def map(self, fn, tasks, *args, progress=None) -> list:
        """``[fn(task, *args) for task in tasks]`` on the workers, in order; ``progress(done,
        total)`` as results arrive (in order)."""
        futures = [self.submit(fn, t, *args) for t in tasks]
        return gather(futures, progress)

    def release(self) -> None:
        """No more tasks (every result is in): local workers are told to exit and do so while this
        process goes on (a worker's exit takes ~0.1 s); the interpreter's exit waits for them.
        ``close()`` then has nothing to wait for; a task submitted after runs here. A Dask client is
        closed by ``close()``."""
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self) -> str:
        if self.kind == "dask":
            return f"Dask cluster at {self.address} ({self.workers} workers)"
        return "this process" if self.kind == "serial" else f"{self.workers} local processes"


def gather(futures, progress=None) -> list:
    """The results of ``futures`` in order (``progress(done, total)`` after each)."""
    out = []
    for k, f in enumerate(futures):
        out.append(f.result())
        if progress is not None:
            progress(k + 1, len(futures))
    return out


def _probe(address: str, timeout: float) -> None:
    """A TCP connection to the scheduler's port, before Dask is imported (fast failure)."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise SchedulerUnreachable(address, "expected tcp://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise SchedulerUnreachable(address, exc.strerror or type(exc).__name__) from None


def _connect(address: str, timeout: float):
    _probe(address, timeout)
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover (a dependency)
        raise SimError(f"--scheduler needs dask[distributed]: {exc}") from None
    try:
        _identify(address, timeout)
        return Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 (the port answers, but not as a Dask scheduler)
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerUnreachable(address, f"no Dask scheduler answered ({detail})") from None


def _identify(address: str, timeout: float) -> None:
    """Ask the endpoint who it is (the scheduler's ``identity``) before a Client is made: a
    Client that fails half-made complains again when it is collected."""
    import asyncio

    from distributed.comm import connect

    async def ask():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            reply = await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()
        if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
            raise OSError(f"the endpoint is not a Dask scheduler ({str(reply)[:60]})")

    asyncio.run(ask())


def executor(workers: int | None = None, scheduler: str | None = None, *, timeout: float = 5.0,
             preload=()) -> Executor:
    """An :class:`Executor`: ``scheduler`` (a Dask address) if given, else ``workers`` local
    processes (default one per core; 1 runs the tasks here). ``preload``: modules of the
    tasks beyond :data:`PRELOAD` (the Dask workers and a fork server import them first)."""
    return Executor(workers, scheduler, timeout=timeout, preload=preload)
