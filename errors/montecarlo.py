"""Monte Carlo propagation (MC) of the input distribution through the *nonlinear* measuring
model, to GUM Supplement 1 (JCGM 101) and Supplement 2 (JCGM 102).

A trial is one realisation of the inputs (drawn from :class:`~errors.parameters.InputModel`,
normal or uniform), evaluated at every point of the state: the inputs are re-run through
:func:`errors.model.measured_tip` (trilateration, and in paper mode Eqs 4-6), never through
the Jacobian. Trials and points are vectorised together, (M, n) model evaluations per call.
The same realisation serves all points of a trial (the machine's errors are one set of
values for the whole artefact); each point's statistics are those of its own M values.

Per point and coordinate: the estimate y (mean), the standard uncertainty u(y) (standard
deviation) with its standard error, the probabilistically symmetric 95 % coverage interval
(S1 §7.7), the covariance and the MC coverage hyperellipsoid of S2 §7.7.2: the smallest k_p
with a fraction p of the trials inside ``(y_r - y)^T U_y^-1 (y_r - y) <= k_p^2``. Trials
without an answer (paper mode, Eq 5 without a real root) are counted and left out.

``adaptive_monte_carlo`` is the adaptive procedure of S1 §7.9: blocks of M = 10^4 trials;
after each block h >= 2 the standard deviations of the h block values of y, u(y), y_low and
y_high (divided by sqrt(h)) are formed, and the run stops when twice each of them is at most
the numerical tolerance delta of u(y) for n_dig significant digits (S1 §7.9.2:
``u = c 10^l`` with c an n_dig-digit integer, ``delta = 10^l / 2``), for every coordinate of
every point whose trials all had an answer. Results use all h M trials for y, u(y) and the
covariance; the interval ends and k_p are the means of the block values (storing every
trial of a 10^6-trial run would take 10^6 x 3 x n floats; the block mean is the S1 §7.9.4
estimate of the same quantity, with the 2 s <= delta accuracy just checked).

Normal inputs are drawn from the counter-based stream of :mod:`errors._normal` (two keys per
block from the caller's generator; every draw a function of its row and trial only): the same
numbers in numpy and in the compiled kernel, on any number of threads. Uniform inputs are numpy's.

A block runs in numpy (:func:`_evaluate`, :func:`_block_stats`: the reference) or, when
:mod:`kinematics.jit` says the run is large enough, in the numba kernels of
:mod:`errors._kernels_mc`: the same random numbers in the same order, the same statistics
(tested against the reference; they agree bit for bit here), and in encoder mode the model
evaluation fused with the statistics. The kernels run on as many of numba's threads as there
are cores free at the time (:func:`_free_threads`): on a busy machine a second thread would
only make the first wait for it. Every thread count gives the same bits.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import threading
import time
import warnings

import numpy as np

from kinematics import check_memory, draw_errors, inv3, jit

from .analytic import chi2_quantile, coverage_factor, mahalanobis2, normal_pdf, normal_quantile
from .exceptions import InputError
from .model import NominalState, _check_mode, measured_tip
from . import _normal
from .components import fold_components
from .parameters import INDEX, InputModel

__all__ = ["MonteCarloResult", "monte_carlo", "adaptive_monte_carlo", "numerical_tolerance",
           "BLOCK", "BYTES_PER_TRIAL_POINT"]

BLOCK = 10_000
# trial-points on which the numpy block costs what loading numba once does (kinematics.jit)
_BREAK_EVEN_MC = 2_000_000
#: working memory of one trial at one point (measured peak 150-220 bytes, both modes)
BYTES_PER_TRIAL_POINT = 256


def _check_size(trials, points):
    check_memory(f"a Monte Carlo of {int(trials):.4g} trials at {points} points", float(trials) * points *
                 BYTES_PER_TRIAL_POINT, "use fewer trials, or the adaptive MC (blocks of 10^4)")


def numerical_tolerance(u, n_dig: int = 2) -> np.ndarray:
    """delta of GUM S1 §7.9.2 for standard uncertainties ``u`` (any shape) and n_dig digits."""
    if not (isinstance(n_dig, (int, np.integer)) and n_dig >= 1):
        raise InputError(f"n_dig must be an integer >= 1, got {n_dig!r}")
    u = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ell = np.floor(np.log10(u)) - (n_dig - 1)
        return np.where(u > 0, 0.5 * 10.0**ell, np.nan)


@dataclasses.dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """MC results at n points (arrays with the points first).

    Attributes
    ----------
    trials : int                   trials per point (including those without an answer)
    failed : (n,) int              trials without an answer
    mean : (n, 3) m                estimate y
    sigma : (n, 3) m               standard uncertainty u(y)
    sigma_se : (n, 3) m            standard error of ``sigma``
    covariance : (n, 3, 3) m^2
    low, high : (n, 3) m           95 % probabilistically symmetric coverage interval
    coverage_factor : (n,)         k_p of the MC hyperellipsoid (S2 §7.7.2)
    am_coverage : (n,)             fraction of trials inside the AM ellipsoid of coverage p (NaN without AM)
    tolerance : (n, 3) m           delta (n_dig) of u(y)
    interval_se : (n, 3) m         standard error of the interval ends (block spread, or the
                                   asymptotic quantile error with a Gaussian density for a fixed run)
    converged_points : (n,) bool   the adaptive rule holds at this point
    blocks : int                   blocks of the adaptive procedure (1 for a fixed run)
    converged : bool               the adaptive stopping rule was met (True for a fixed run)
    p : float
    """

    trials: int
    failed: np.ndarray
    mean: np.ndarray
    sigma: np.ndarray
    sigma_se: np.ndarray
    covariance: np.ndarray
    low: np.ndarray
    high: np.ndarray
    coverage_factor: np.ndarray
    am_coverage: np.ndarray
    tolerance: np.ndarray
    interval_se: np.ndarray
    converged_points: np.ndarray
    blocks: int = 1
    converged: bool = True
    p: float = 0.95

    @property
    def volumetric_3sigma(self) -> np.ndarray:
        """3 sqrt(u_x^2 + u_y^2 + u_z^2), (n,) m (Fig 12)."""
        return 3.0 * np.sqrt(np.sum(self.sigma**2, axis=-1))


def _check(state, inputs, rng, trials, p):
    if not isinstance(state, NominalState):
        raise InputError(f"state must be a NominalState, got {type(state).__name__}")
    if not isinstance(inputs, InputModel):
        raise InputError(f"inputs must be an InputModel, got {type(inputs).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator (pass one explicitly), "
                         f"got {type(rng).__name__}")
    if not (isinstance(trials, (int, np.integer)) and trials >= 2):
        raise InputError(f"trials must be an integer >= 2, got {trials!r}")
    if not 0 < p < 1:
        raise InputError(f"coverage probability must lie in (0, 1), got {p}")
    return state if state.shape else state[None]


def _draws(inputs, rng, m):
    """One block's inputs: the deviations dxt (N, m) (parameters first, the others 0) and the
    probe ball's offsets (3, m) (None when off): one realisation per trial, shared by all points.

    Normal inputs draw from the counter-based stream of :mod:`errors._normal` (keys from
    ``rng``): the compiled kernel when :mod:`kinematics.jit` has loaded it, else the numpy
    reference, the same numbers either way and for any number of threads; only the active
    parameters (and the probe) draw, each row sigma times its N(0, 1) row (correlated inputs:
    the covariance's factor times the rows). Uniform inputs draw from ``rng`` itself
    (:meth:`InputModel.draw`, numpy's uniforms cost about a copy).
    """
    n_par = len(inputs.epsilon)
    if inputs.distribution != "normal":  # the inputs first, then the probe (one stream)
        dxt = np.ascontiguousarray(inputs.draw(rng, (m,)).T)
        return dxt, _probe_uniform(inputs, rng, m)
    active = np.flatnonzero(inputs.epsilon > 0)
    probe_on = inputs.probe_epsilon > 0
    rows = np.concatenate([active, np.arange(n_par, n_par + 3 * probe_on)]).astype(np.int64)
    out = _draw_buffer(n_par + 3, m, rows)
    if rows.size:
        corr = not inputs._uncorrelated
        sig = np.concatenate([np.ones(active.size) if corr else inputs.sigma[active],
                              np.full(3 * probe_on, float(inputs.probe_sigma))])
        keys = _normal.block_keys(rng)
        if jit.loaded() and jit.use(rows.size * m, _BREAK_EVEN_MC):
            kern = jit.kernels("errors._kernels_mc")
            kern.normal_rows(np.uint64(keys[0]), np.uint64(keys[1]), rows, sig, out, *_normal.tables())
        else:
            out[rows] = _normal.normal_rows(keys, rows.size, m) * sig[:, None]
        if corr and active.size:
            c = inputs.covariance[np.ix_(active, active)]
            w, q = np.linalg.eigh(c)
            out[active] = (q * np.sqrt(np.clip(w, 0.0, None))) @ out[active]  # c = F F^T (PSD-safe)
    return out[:n_par], (out[n_par:] if probe_on else None)


def _draw_buffer(rows_total, m, rows):
    """A (rows_total, m) block, zero but in ``rows`` (which the caller overwrites): kept per
    Python thread and shape, the rows written last time zeroed again (fresh pages would cost a
    page fault each, as much as the draws). Valid until the thread's next block."""
    key = (rows_total, m)
    if getattr(_DRAWN, "key", None) != key:
        _DRAWN.key, _DRAWN.buf, _DRAWN.rows = key, np.zeros(key), np.zeros(0, np.int64)
    last = _DRAWN.rows
    if last.size and not np.array_equal(last, rows):
        stale = np.setdiff1d(last, rows)
        if stale.size:
            _DRAWN.buf[stale] = 0.0
    _DRAWN.rows = rows
    return _DRAWN.buf


_DRAWN = threading.local()


def _probe_uniform(inputs, rng, m):
    """The probe ball's uniform offsets (3, m) (None when off)."""
    if not inputs.probe_epsilon > 0:
        return None
    return np.ascontiguousarray(draw_errors(rng, inputs.probe_sigma, inputs.distribution, (m, 3)).T)


def _evaluate(state, inputs, rng, m, mode, reference):
    """Deviations from the nominal tip, (m, n, 3), and ok (m, n)."""
    dxt, probe = _draws(inputs, rng, m)
    tip, ok = measured_tip(state, dxt.T[:, None, :], mode=mode, reference=reference, inputs=inputs)
    dev = tip - state.tip
    if probe is not None:
        dev = dev + probe.T[:, None, :]
    return dev, ok


def _block(state, inputs, rng, m, mode, reference, p, am_cov):
    """One block of m trials at every point: the statistics of :func:`_block_stats`.

    The compiled kernels (:mod:`errors._kernels_mc`, when :mod:`kinematics.jit` says so) draw
    the same random numbers in the same order and give the same statistics to rounding; in
    encoder mode the model evaluation is fused with them.
    """
    n = len(state)
    if not jit.use(m * n, _BREAK_EVEN_MC):
        dev, ok = _evaluate(state, inputs, rng, m, mode, reference)
        return _block_stats(dev, ok, p, am_cov)
    kern = jit.kernels("errors._kernels_mc")
    _check_mode(mode, reference)
    par, am, has_am = _kernel_parameters(p, am_cov, n)
    work, okw = _workspace(kern, m)
    out = (np.empty(n, np.int64), np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)),
           np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n))
    with kern.thread_count(_free_threads(kern.threads())):
        if mode == "encoder" and not np.any(inputs.epsilon[INDEX.thermal]):  # the kernel: no thermal terms
            dxt, probe = _draws(inputs, rng, m)
            if np.any(inputs.epsilon[INDEX.components]):
                dxt = np.ascontiguousarray(fold_components(state.geometry, dxt.T).T)
            with kern.one_point_chunks():
                kern.mc_encoder_block(dxt, *_ROWS, np.ascontiguousarray(state.pivots.reshape(n, 9)),
                                      np.ascontiguousarray(state.lengths.reshape(n, 3)),
                                      np.ascontiguousarray(state.tip.reshape(n, 3)),
                                      np.zeros((3, 1)) if probe is None else probe,
                                      probe is not None, par, am, has_am, work, okw, *out)
        else:
            dev, ok = _evaluate(state, inputs, rng, m, mode, reference)
            with kern.one_point_chunks():
                kern.block_stats(np.ascontiguousarray(dev.transpose(1, 2, 0)), np.ascontiguousarray(ok.T),
                                 par, am, has_am, work, *out)
    n_ok, mean, cov, m4, low, high, kq, inside = out
    with np.errstate(invalid="ignore", divide="ignore"):
        return _finish(m, n_ok, mean, cov, m4, low, high, np.sqrt(kq), inside)


#: seconds for which :func:`_free_threads`'s answer stands (reading /proc costs ~50 us)
_FREE_RECHECK = 0.05
_FREE = {"at": -math.inf, "n": 1}


def _free_threads(pool: int) -> int:
    """Threads for one block's kernels: numba's pool, less the cores that other processes'
    runnable threads hold right now (``/proc/loadavg``'s running count, this process's own
    running threads excluded), at least 1; the pool where /proc cannot be read.

    A block takes a few milliseconds; when no core is free, the second thread gets its share
    of a core late, the first waits for it at the end of each parallel loop (numba's OpenMP
    threads spin while they wait, which takes CPU from the first) and the block is several
    times slower than on one thread. Which thread computes a point does not change its
    result: every count gives the same bits. Re-read after :data:`_FREE_RECHECK` seconds.
    """
    now = time.monotonic()
    if now - _FREE["at"] < _FREE_RECHECK:
        return _FREE["n"]
    try:
        with open("/proc/loadavg") as f:
            running = int(f.read().split()[3].split("/")[0])
        mine = 0
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    stat = f.read()
            except OSError:  # a thread that ended meanwhile
                continue
            mine += stat[stat.rindex(")") + 2] == "R"
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        free = cores - max(running - mine, 0)  # the cores this process may use, as sim.executor counts them
        n = max(1, min(pool, free))
    except (OSError, ValueError, IndexError):
        n = pool
    _FREE["at"], _FREE["n"] = now, n
    return n


#: the parameters' rows for the encoder kernel: pivots (leg, coord), lengths, ecos + eab, bores
_ROWS = tuple(np.ascontiguousarray(a, dtype=np.int64)
              for a in (INDEX.pivot, INDEX.length, INDEX.common_length, INDEX.bore))
_WORK = threading.local()  # per Python thread: kernel scratch, reused (fresh pages cost more)


def _workspace(kern, m):
    """Scratch of the MC kernels for blocks of m trials: (threads, work_size) floats and
    (threads, m) flags, allocated once per thread and block size."""
    key = (m, kern.threads())
    if getattr(_WORK, "key", None) != key:
        _WORK.key, _WORK.bufs = key, (np.empty((key[1], kern.work_size(m))),
                                      np.empty((key[1], m), dtype=bool))
    return _WORK.bufs


#: the tails' candidates: the values beyond where a normal (resp. chi^2_3) model puts this
#: multiple of the tail's probability (at 10^4 trials and p = 0.95: 375 candidates for the
#: 251 needed, 6 standard deviations to spare; fewer means fewer mispredicted branches)
_TAIL_MARGIN = 1.5


def _kernel_parameters(p, am_cov, n):
    """The kernels' constants: quantile levels, the tails' candidates' thresholds
    (:data:`_TAIL_MARGIN`), p, k^2 of the AM ellipsoid; and the AM covariances (n, 3, 3), which
    the kernels invert as :func:`errors.analytic.mahalanobis2` does (zeros without AM)."""
    par = np.array(_kernel_constants(float(p)))
    if am_cov is None:
        return par, np.zeros((n, 3, 3)), False
    am = np.ascontiguousarray(np.broadcast_to(np.asarray(am_cov, dtype=float), (n, 3, 3)))
    return par, am, True


@functools.lru_cache(maxsize=64)
def _kernel_constants(p):
    q_lo, q_hi = (1 - p) / 2, (1 + p) / 2
    z = -normal_quantile(_TAIL_MARGIN * q_lo) if _TAIL_MARGIN * q_lo < 0.5 else 0.0
    d2_tail = chi2_quantile(1 - _TAIL_MARGIN * (1 - p), 3) if _TAIL_MARGIN * (1 - p) < 1 else 0.0
    return (q_lo, q_hi, z, z, d2_tail, p, coverage_factor(p, 3) ** 2)


def _finish(m, n_ok, mean, cov, m4, low, high, k, inside):
    """The block's statistics (dict, points first) from its sums and order statistics."""
    var = np.diagonal(cov, axis1=-2, axis2=-1)
    nk = n_ok[:, None].astype(float)
    var_s2 = np.clip((m4 - var**2 * (nk - 3) / (nk - 1)) / nk, 0.0, None)
    sigma = np.sqrt(var)
    se = np.sqrt(var_s2) / (2 * sigma)
    return dict(n_ok=n_ok, failed=m - n_ok, mean=mean, cov=cov, sigma=sigma, se=se, low=low,
                high=high, k=k, inside=inside)


def _quiet(fn):
    """``fn`` without numpy's "empty slice" warnings: a point whose trials all failed gets NaN,
    as documented, not a warning."""

    def call(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return fn(*args, **kwargs)

    return call


def _block_stats(dev, ok, p, am_cov):
    """Statistics of one block: dict of arrays with the points first (numpy: the reference)."""
    m = dev.shape[0]
    nan = not np.all(ok)
    mean_f, q_f = (_quiet(np.nanmean), _quiet(np.nanquantile)) if nan else (np.mean, np.quantile)
    n_ok = ok.sum(axis=0)
    mean = mean_f(dev, axis=0)
    c = dev - mean
    if nan:
        c = np.where(ok[..., None], c, 0.0)
    cov = np.einsum("mni,mnj->nij", c, c) / np.maximum(n_ok - 1, 1)[:, None, None]
    c2 = c * c
    m4 = np.sum(c2 * c2, axis=0) / np.maximum(n_ok, 1)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q_f(dev, [(1 - p) / 2, (1 + p) / 2], axis=0)
        d2 = mahalanobis2(c, cov)
        if nan:
            d2 = np.where(ok, d2, np.nan)
        k = np.sqrt(q_f(d2, p, axis=0, method="inverted_cdf"))
        if am_cov is None:
            inside = np.full(dev.shape[1], np.nan)
        else:
            d2am = mahalanobis2(dev, am_cov)
            inside = np.sum((d2am <= coverage_factor(p, 3) ** 2) & ok, axis=0) / np.maximum(n_ok, 1)
        return _finish(m, n_ok, mean, cov, m4, q[0], q[1], k, inside)


def monte_carlo(state: NominalState, inputs: InputModel, rng: np.random.Generator, *,
                trials: int = BLOCK, mode: str = "encoder", reference="b", am_covariance=None,
                p: float = 0.95, n_dig: int = 2) -> MonteCarloResult:
    """Fixed-size MC (the paper's 10,000 iterations) at the n points of ``state``.

    Parameters
    ----------
    state : NominalState, batch shape (n,) (or a single point)
    inputs : InputModel
    rng : numpy.random.Generator        passed explicitly: same seed, same numbers
    trials : int
    mode, reference                     measuring model
    am_covariance : (n, 3, 3), optional  the AM's covariance: enables ``am_coverage``
    p : coverage probability
    n_dig : significant digits of u(y) for the numerical tolerance
    """
    st = _check(state, inputs, rng, trials, p)
    _check_size(trials, len(st))
    b = _block(st, inputs, rng, int(trials), mode, reference, p, am_covariance)
    q = (1 - p) / 2
    n_ok = np.maximum(b["n_ok"], 1)[:, None]
    qse = b["sigma"] * math.sqrt(q * (1 - q)) / (normal_pdf(normal_quantile(q)) * np.sqrt(n_ok))
    return MonteCarloResult(
        trials=int(trials), failed=b["failed"], mean=st.tip + b["mean"], sigma=b["sigma"],
        sigma_se=b["se"], covariance=b["cov"], low=st.tip + b["low"], high=st.tip + b["high"],
        coverage_factor=b["k"], am_coverage=b["inside"],
        tolerance=numerical_tolerance(b["sigma"], n_dig), interval_se=qse,
        converged_points=np.ones(len(st), bool), p=p)


def adaptive_monte_carlo(state: NominalState, inputs: InputModel, rng: np.random.Generator, *,
                         block: int = BLOCK, n_dig: int = 2, max_trials: int = 1_000_000,
                         mode: str = "encoder", reference="b", am_covariance=None,
                         p: float = 0.95, progress=None) -> MonteCarloResult:
    """The adaptive MC of GUM S1 §7.9 (see the module docstring).

    Stops when the rule is met for every coordinate of every point whose trials all had an
    answer, or after ``max_trials`` trials (``converged`` False). ``progress(done, total)``
    is called after each block.
    """
    st = _check(state, inputs, rng, block, p)
    _check_size(block, len(st))
    if not (isinstance(max_trials, (int, np.integer)) and max_trials >= 2 * block):
        raise InputError(f"max_trials must be an integer >= 2 blocks ({2 * block}), got {max_trials!r}")
    keys = ("mean", "sigma", "low", "high")
    hist = {k: [] for k in keys + ("k", "se")}
    n_tot = np.zeros(len(st), dtype=np.int64)
    s1 = np.zeros((len(st), 3))
    s2 = np.zeros((len(st), 3, 3))
    inside = np.zeros(len(st))
    failed = np.zeros(len(st), dtype=np.int64)
    h = 0
    converged = False
    point_ok = np.zeros(len(st), bool)
    max_blocks = int(max_trials) // int(block)
    while h < max_blocks:
        b = _block(st, inputs, rng, int(block), mode, reference, p, am_covariance)
        h += 1
        for k in keys:
            hist[k].append(b[k])
        hist["k"].append(b["k"])
        n_tot += b["n_ok"]
        failed += b["failed"]
        nb = b["n_ok"][:, None]
        mb = np.nan_to_num(b["mean"])
        s1 += nb * mb  # pooled sums of the deviations and their outer products
        s2 += np.nan_to_num((nb[..., None] - 1) * b["cov"]) + nb[..., None] * mb[:, :, None] * mb[:, None, :]
        inside += np.nan_to_num(b["inside"]) * b["n_ok"]
        if progress is not None:
            progress(h, max_blocks)
        if h < 2:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / n_tot[:, None]
            var = (np.diagonal(s2, axis1=-2, axis2=-1) - n_tot[:, None] * mean**2) / (n_tot[:, None] - 1)
            delta = numerical_tolerance(np.sqrt(np.clip(var, 0, None)), n_dig)
            clean = failed == 0
            spread = [np.std(np.stack(hist[k]), axis=0, ddof=1) / math.sqrt(h) for k in keys]
            point_ok = np.all([np.all(2 * s <= delta, axis=-1) for s in spread], axis=0)
            # the points without failed trials decide; none such: no decision (never "converged")
            rule = bool(np.any(clean)) and bool(np.all(point_ok[clean]))
        if rule:
            converged = True
            break
    if progress is not None:
        progress(max_blocks, max_blocks)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / n_tot[:, None]
        cov = (s2 - n_tot[:, None, None] * mean[:, :, None] * mean[:, None, :]) / (n_tot - 1)[:, None, None]
        sigma = np.sqrt(np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0, None))
        se = np.std(np.stack(hist["sigma"]), axis=0, ddof=1) / math.sqrt(h)
        ise = np.maximum(np.std(np.stack(hist["low"]), axis=0, ddof=1),
                         np.std(np.stack(hist["high"]), axis=0, ddof=1)) / math.sqrt(h)
        am_cov = np.nan if am_covariance is None else inside / n_tot
    return MonteCarloResult(
        trials=h * int(block), failed=failed, mean=st.tip + mean, sigma=sigma, sigma_se=se,
        covariance=cov, low=st.tip + np.mean(hist["low"], axis=0),
        high=st.tip + np.mean(hist["high"], axis=0), coverage_factor=np.mean(hist["k"], axis=0),
        am_coverage=np.broadcast_to(am_cov, (len(st),)).astype(float),
        tolerance=numerical_tolerance(sigma, n_dig), interval_se=ise, converged_points=point_ok,
        blocks=h, converged=converged, p=p)
