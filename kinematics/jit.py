"""When the compiled kernels (numba) run instead of the numpy reference.

The hot loops (trilateration, the Monte Carlo block, the AM's per-point statistics, the
workspace's reachable() and flood fill) have two implementations: the numpy one, which is
the reference the tests hold the other to, and a fused numba kernel (:mod:`kinematics._kernels`,
:mod:`kinematics._kernels_mech`, :mod:`errors._kernels`; parallel over points, no fastmath,
compiled once and cached on disk). numba is imported only when a kernel is first
wanted, never when :mod:`kinematics` or :mod:`errors` is imported.

Loading numba and its cached kernels costs a process 0.6-0.7 s of CPU once (importing numba,
setting up its compiler, loading the cached machine code: ``numba_load_seconds`` of
``tetracmm bench``; compiling them the first time on a machine, about 20 s), which is more
than a small job saves. So by default (``auto``) each call
site credits its numpy work, in fractions of that one-time cost, to a per-process account and
the kernels take over once the account reaches 1 (one call as large as the break-even size, or
enough smaller ones); after that they run for every call of at least :data:`WARM_MIN` items.
``tetracmm fk`` or a single budget never load numba; a map of 10^6 points or an adaptive
Monte Carlo of many blocks do.

The environment variable ``TETRACMM_NUMBA`` sets the policy: ``auto`` (default), ``1``
(kernels for every call, e.g. for benchmarks), ``0`` (numpy only). :func:`policy` changes it
inside a ``with`` block (the tests run both paths). Without numba installed, numpy runs.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import sys

from .exceptions import InputError

__all__ = ["available", "use", "policy", "current_policy", "kernels", "loaded", "refresh_stale_cache",
           "KERNEL_SOURCES", "WARM_MIN", "POLICIES"]

POLICIES = ("auto", "1", "0")
#: items below which even loaded kernels are not worth their call (the numpy path runs)
WARM_MIN = 256

_ENV = os.environ.get("TETRACMM_NUMBA", "auto").strip().lower()
_policy = {"on": "1", "true": "1", "off": "0", "false": "0"}.get(_ENV, _ENV)
if _policy not in POLICIES:
    _policy = "auto"
_credit = 0.0
_available: bool | None = None


def available() -> bool:
    """numba is installed (found without importing it)."""
    global _available
    if _available is None:
        _available = importlib.util.find_spec("numba") is not None
    return _available


def loaded() -> bool:
    """numba is imported in this process (by these kernels or by anyone)."""
    return "numba" in sys.modules


def current_policy() -> str:
    return _policy


def use(n: int, break_even: float) -> bool:
    """Whether a call on ``n`` items runs the compiled kernel.

    ``break_even``: the items on which the numpy path costs about as much as loading numba
    and its kernels once (the call site's own figure). The first True imports numba; if that
    fails (a broken install), numba counts as unavailable from then on, with a warning.
    """
    global _credit
    if _policy == "0" or not available():
        return False
    if _policy == "1":
        go = n >= 1
    elif n < WARM_MIN:
        return False
    elif loaded():
        go = True
    else:
        _credit += n / break_even
        go = _credit >= 1.0
    return go and _import_ok()


def _import_ok() -> bool:
    global _available
    if "kinematics._kernels" in sys.modules:
        return True
    try:
        importlib.import_module("kinematics._kernels")
    except Exception as exc:  # noqa: BLE001 -- any failure to load numba means: numpy
        import warnings

        _available = False
        warnings.warn(f"numba could not be loaded ({type(exc).__name__}: {exc}); the numpy "
                      "paths run instead", RuntimeWarning, stacklevel=3)
        return False
    return True


@contextlib.contextmanager
def policy(value: str):
    """Run a block under policy ``value`` ("auto", "1", "0") with a fresh credit; both are
    restored after."""
    global _policy, _credit
    if value not in POLICIES:
        raise InputError(f"policy must be one of {POLICIES}, got {value!r}")
    old = _policy, _credit
    _policy, _credit = value, 0.0
    try:
        yield
    finally:
        _policy, _credit = old


def kernels(module: str = "kinematics._kernels"):
    """The kernel module (importing numba on first use)."""
    return importlib.import_module(module)


#: the files whose code or constants the cached kernels contain (the kernel modules inline
#: kinematics._kernels and freeze the tolerances of trilateration and linalg)
KERNEL_SOURCES = ("kinematics/_kernels.py", "kinematics/trilateration.py", "kinematics/linalg.py")


def refresh_stale_cache(module: str, dispatchers, sources=KERNEL_SOURCES) -> None:
    """Drop the disk cache of ``dispatchers`` (numba functions of ``module``: all of them, the
    helpers too, whose caches hold what they inlined) when one of the ``sources`` (paths
    relative to the project root) changed since it was written.

    numba keys a cached kernel on its own file only, so machine code inlined from another
    file, or a constant imported from one, would load stale after that file changed. A digest
    of the sources is kept beside the cache; on a mismatch the index is flushed (the kernels
    recompile once). Uses numba's ``Dispatcher._cache`` (``cache_path``, ``flush``); if that
    is not there, nothing is done.
    """
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for rel in sources:
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes())
    digest = h.hexdigest()
    try:
        cache_dir = Path(dispatchers[0]._cache.cache_path)
        stamp = cache_dir / f"{module}.sources.sha256"
        if stamp.exists() and stamp.read_text() == digest:
            return
        for d in dispatchers:
            d._cache.flush()
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except (AttributeError, OSError):
        pass
