"""The executor layer: the same numbers, bit for bit, here, on 2 local processes and on a Dask cluster."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import kinematics as kin
from scripts.cli import main
from sim import SchedulerUnreachable, chunks, executor, task_seeds
from sim.calibration import KinematicMachine, payoff_study
from sim.validation import column_check, ensemble_errors

ROOT = Path(__file__).resolve().parent.parent


def _jobs(geometry, ex):
    """Three of the parallel jobs, small: ensemble errors (3 tasks), the column check (15), a study (3)."""
    tips = kin.measuring_points(geometry)[:4]
    motors = kin.inverse(geometry, tips)
    ens = ensemble_errors(geometry, motors, values="actual", machines=60, seed=4, modes=("encoder", "paper"),
                          executor=ex)
    cols = column_check(geometry, tips, executor=ex)
    study = payoff_study(geometry, seeds=range(3), poses=20, repeats=2, held_out=20,
                         machine_factory=KinematicMachine.draw, executor=ex)
    return ens, cols, study


def _same(a, b):
    (ea, ca, sa), (eb, cb, sb) = a, b
    for mode in ea:
        assert np.array_equal(ea[mode], eb[mode]), mode
    assert ca.to_dict() == cb.to_dict()
    for name in ("rms_before_m", "rms_after_full_m", "chi2", "normalised"):
        assert np.array_equal(getattr(sa, name), getattr(sb, name), equal_nan=True), name


@pytest.fixture(scope="module")
def serial(geometry):
    return _jobs(geometry, None)


def test_seeds_and_chunks_do_not_depend_on_the_workers():
    s = task_seeds(3, 10, 2)
    assert s == task_seeds(3, 10, 2) and len(set(s)) == 10
    assert task_seeds(3, 4, 2) == s[:4]  # a task's seeds do not depend on how many tasks there are
    assert chunks(range(7), 3) == [[0, 1, 2], [3, 4, 5], [6]]


def test_one_and_two_local_workers_give_the_same_numbers(geometry, serial):
    with executor(1) as one:
        assert one.kind == "serial"
        _same(serial, _jobs(geometry, one))
    with executor(2) as two:
        assert two.kind == "processes" and two.workers == 2
        _same(serial, _jobs(geometry, two))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dask_cluster_gives_the_same_numbers(geometry, serial, tmp_path):
    """A real `dask scheduler` and `dask worker` pair on 127.0.0.1, killed by pid at the end."""
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # the workers import this tree's packages
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                       "--port", str(port), "--no-dashboard"], env=env, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                                       "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=env, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while True:
            try:
                ex = executor(scheduler=f"tcp://127.0.0.1:{port}", timeout=5)
                if ex.workers >= 2:
                    break
                ex.close()
            except SchedulerUnreachable:
                pass
            assert time.monotonic() < deadline, "the Dask cluster did not come up"
            time.sleep(0.5)
        with ex:
            assert ex.kind == "dask"
            _same(serial, _jobs(geometry, ex))
        # the whole command on the cluster (its tasks of every kind at once) and here: the same JSON
        small = ["validate", "--machines", "20", "--points", "4", "--configurations", "10", "--mc", "200",
                 "--en-machines", "2"]
        assert main(small + ["--out", str(tmp_path / "dask"), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 0
        assert main(small + ["--out", str(tmp_path / "here"), "--workers", "1"]) == 0
        a, b = (json.loads((tmp_path / d / "validation.json").read_text()) for d in ("dask", "here"))
        for key in ("nominal", "column_check", "ensemble", "ensemble_design", "points30", "workspace", "en_coverage"):
            assert a[key] == b[key], key
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.parametrize("command", [["validate"], ["calibrate", "--machines", "2"]])
def test_an_unreachable_scheduler_is_a_one_line_error_before_any_work(command, tmp_path, capsys):
    out = tmp_path / "never"
    extra = ["--out", str(out)] if command[0] == "validate" else []
    t = time.perf_counter()
    assert main(command + extra + ["--scheduler", f"tcp://127.0.0.1:{_free_port()}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Dask scheduler" in err and "127.0.0.1" in err
    assert not out.exists() and time.perf_counter() - t < 5
    assert main(command + extra + ["--workers", "0"]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err


def _parallel_kernel(seed: int) -> float:
    """A task that runs numba's parallel trilateration kernel (in the worker)."""
    from kinematics import jit

    geometry = kin.load_geometry()
    rng = np.random.default_rng(seed)
    n = 200_000
    pivots = geometry.pivots(rng.uniform(-0.1, 0.1, (n, 3)))
    tips = kin.home_pose(geometry).tip + rng.normal(0.0, 0.02, (n, 3))
    with jit.policy("1"):
        out = kin.trilaterate(pivots, np.linalg.norm(pivots - tips[:, None, :], axis=-1))
    return float(np.max(np.abs(out - tips)))


def test_local_workers_start_after_numba_parallel_kernels_ran():
    """numba's parallel kernels start a native (GNU OpenMP) thread pool, which a forked child must
    not inherit (its first parallel kernel terminates it: "fork() called from a process already
    using GNU OpenMP"); the workers then come from a fork server."""
    here = _parallel_kernel(0)
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    assert parallel is not None and parallel._is_initialized  # the pool is running in this process
    with executor(2) as ex:
        assert ex.map(_parallel_kernel, [0, 1])[0] == here


def test_workers_fork_beside_a_fork_safe_thread_only():
    """A thread marked ``fork_safe`` (the command line's heartbeat) leaves the workers forked from
    this process; any other thread sends them to a fork server. Both pools run tasks."""
    import threading

    from sim.executor import _native_pool_running

    stop = threading.Event()
    for safe in (True, False):
        t = threading.Thread(target=stop.wait, daemon=True)
        t.fork_safe = safe
        t.start()
        try:
            with executor(2) as ex:
                method = ex._pool._mp_context.get_start_method()
                assert ex.submit(sum, [1, 2, 3]).result() == 6
        finally:
            stop.set()
            t.join()
            stop.clear()
        if not _native_pool_running():  # (a numba pool in this process sends them to one anyway)
            assert method == ("fork" if safe else "forkserver")
        else:
            assert method == "forkserver"


def _kernel_threads(_):
    """A worker's numba threads after one of its parallel kernels ran (the kernel loads numba)."""
    import numba

    _parallel_kernel(0)
    return numba.get_num_threads(), os.environ.get("NUMBA_NUM_THREADS")


def test_each_local_worker_gets_its_share_of_the_cores_for_its_kernels():
    """Two workers on this machine's cores: each worker's parallel kernels run on cores // 2
    threads (at least 1), not on every core (which oversubscribes them), whether the worker was
    forked before numba loaded here or came from a fork server after; the results are the same."""
    from sim.executor import _threads_per_worker, default_workers

    share = max(1, default_workers() // 2)
    assert _threads_per_worker(2) == share and _threads_per_worker(1) == default_workers()
    for _ in range(2):  # the second time numba's pool runs here: a fork server's workers
        with executor(2) as ex:
            assert ex.map(_kernel_threads, [0, 1]) == [(share, str(share))] * 2
        _parallel_kernel(0)


def test_a_smaller_numba_thread_count_set_by_the_user_is_kept(monkeypatch):
    """The worker initializer lowers NUMBA_NUM_THREADS to the worker's share, never raises it."""
    from sim.executor import _worker_threads

    monkeypatch.delitem(sys.modules, "numba", raising=False)  # as in a worker before numba loads (restored after)
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    _worker_threads(4)
    assert os.environ["NUMBA_NUM_THREADS"] == "1"
    monkeypatch.setenv("NUMBA_NUM_THREADS", "8")
    _worker_threads(2)
    assert os.environ["NUMBA_NUM_THREADS"] == "2"


def test_released_workers_exit_while_this_process_goes_on():
    """release(): the local workers exit without this process waiting for them; a later task runs here."""
    with executor(2) as ex:
        pids = set(ex.map(_worker_pid, range(4)))
        assert os.getpid() not in pids and len(pids) >= 1
        ex.release()
        assert ex.submit(_worker_pid, 0).result() == os.getpid()
    deadline = time.time() + 30
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids)


def _worker_pid(_):
    return os.getpid()


def _alive(pid):
    """The process runs (Linux: a zombie, exited but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False
