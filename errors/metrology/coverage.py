"""The E_n coverage check of a virtual CMM against known truth (ISO/TS 15530-4 validation).

Over N machines whose true task values are known, ``E_n = |measured - true| / U`` with U the
virtual CMM's expanded uncertainty (k = 2) for that machine's state of knowledge. Machine i's
statement claims the probability p_i that its interval +-U holds the true value: the
fraction of its Monte Carlo errors within U of their mean
(:attr:`~.uncertainty.TaskUncertainty.coverage_probability`). If every statement is right, the
number of machines with ``|E_n| <= 1`` is a sum of independent Bernoulli(p_i), Poisson-binomial
(Binomial(N, p) when every p_i is p); the check passes when the observed fraction lies in that
distribution's central 99 % interval (:func:`coverage_interval`): too few inside means U is too
small, too many that it is too large.

Why p_i and not 0.95: U = 2 u is a k = 2 statement, not a 95 % one. For a normal output its
probability is P(|z| <= 2) = 0.9545, and the interval about 0.95 then fails machines whose
u is exact with a probability that grows with N instead of staying 1 %: at N = 1000, 0.9545
lies 1.9 standard errors below the top of [0.931, 0.967]; at N = 5000 the check fails 27 of
200 times (``tests/test_metrology_features.py``, 2 of 200 with the claim). A caller without the statements' own
probability passes ``p = 0.95``, the GUM's "about 95 %" for k = 2.

A limit: a claim is estimated from the run's trials and taken as exact. A claim of 1 (an output
dominated by one uniform input lies within 2u entirely) makes the interval [1, 1], so one machine
outside U fails the cell; the validation's tasks claim 0.954-0.956.

Beside the verdict, the scale of u itself: ``u_ratio = rms(2 E_n)``, the rms of the errors in
units of u = U / 2 (1 for an exact u), and its 99 % interval (:func:`u_ratio_interval`: for
normal errors N u_ratio^2 / rho^2 is chi-square with N degrees of freedom, rho the true ratio).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..analytic import chi2_ppf
from ..exceptions import InputError

__all__ = ["binomial_interval", "coverage_interval", "u_ratio_interval", "CoverageCheck", "coverage_check"]


def binomial_interval(n: int, p: float = 0.95, level: float = 0.99) -> tuple:
    """Central ``level`` interval of the fraction of successes of Binomial(n, p): (lo, hi)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"need at least one machine, got {n!r}")
    a = (1.0 - level) / 2.0
    return float(_binom_quantile(a, n, p) / n), float(_binom_quantile(1.0 - a, n, p) / n)


def coverage_interval(p, level: float = 0.99) -> tuple:
    """Central ``level`` interval of the fraction of successes of independent Bernoulli(p_i), the
    Poisson-binomial distribution, for ``p`` (N,) the claimed probabilities: (lo, hi). Equal p_i
    give :func:`binomial_interval`'s ends (the same function); otherwise the probability
    mass function by the exact recursion over the trials, O(N^2)."""
    ps = np.asarray(p, dtype=float).ravel()
    if ps.size == 0:
        raise InputError("need at least one machine, got 0")
    if not np.all((ps >= 0.0) & (ps <= 1.0)):
        raise InputError(f"claimed probabilities must lie in [0, 1], got {ps[~((ps >= 0) & (ps <= 1))][:3]}")
    if np.all(ps == ps[0]):
        return binomial_interval(int(ps.size), float(ps[0]), level)
    pmf = np.zeros(ps.size + 1)
    pmf[0] = 1.0
    for k, pk in enumerate(ps):
        head = pmf[: k + 2].copy()
        pmf[1: k + 2] = head[1:] * (1.0 - pk) + head[:-1] * pk
        pmf[0] = head[0] * (1.0 - pk)
    cdf = np.cumsum(pmf)
    a = (1.0 - level) / 2.0
    return float(_quantile(cdf, a) / ps.size), float(_quantile(cdf, 1.0 - a) / ps.size)


def _quantile(cdf, q: float) -> int:
    """The smallest k with cdf[k] >= q (the last k if none is)."""
    return int(np.argmax(cdf >= q)) if cdf[-1] >= q else len(cdf) - 1


def _binom_quantile(q: float, n: int, p: float) -> int:
    """The smallest k with P(X <= k) >= q for X ~ Binomial(n, p) (``scipy.stats.binom.ppf``'s
    definition, tested against it for n in 1..500, tests/test_metrology_features.py;
    ``scipy.special.bdtr``, without importing scipy.stats)."""
    from scipy import special

    return _quantile(special.bdtr(np.arange(n + 1), n, p), q)


def u_ratio_interval(ratio: float, n: int, level: float = 0.99) -> tuple:
    """The ``level`` interval of the true rms ratio of errors to u given the observed ``ratio`` over
    ``n`` normal errors (module docstring): (lo, hi)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"need at least one machine, got {n!r}")
    a = (1.0 - level) / 2.0
    return (float(ratio * np.sqrt(n / chi2_ppf(1.0 - a, n))), float(ratio * np.sqrt(n / chi2_ppf(a, n))))


@dataclasses.dataclass(frozen=True, eq=False)
class CoverageCheck:
    """One task in one state: ``en`` (N,) the E_n values, ``fraction_within`` |E_n| <= 1,
    ``claimed`` (N,) the probabilities the statements claim for +-U, ``interval99`` the 99 %
    interval of the fraction if they are right (:func:`coverage_interval`), ``passed``."""

    task: str
    state: str
    en: np.ndarray
    fraction_within: float
    interval99: tuple
    passed: bool
    claimed: np.ndarray

    @property
    def machines(self) -> int:
        return int(len(self.en))

    @property
    def u_ratio(self) -> float:
        """rms of the errors in units of u = U / 2 (module docstring)."""
        return float(2.0 * np.sqrt(np.mean(self.en ** 2)))

    def to_dict(self) -> dict:
        return {"task": self.task, "state": self.state, "machines": self.machines,
                "u_ratio": self.u_ratio, "u_ratio_interval99": list(u_ratio_interval(self.u_ratio, self.machines)),
                "fraction_within": self.fraction_within, "interval99": list(self.interval99),
                "claimed_coverage_mean": float(np.mean(self.claimed)),
                "passed": self.passed, "en_max": float(np.max(np.abs(self.en))),
                "en_rms": float(np.sqrt(np.mean(self.en ** 2))),
                "fraction_within_half_U": float(np.mean(np.abs(self.en) <= 0.5)), "en": self.en.tolist()}


def coverage_check(task: str, state: str, measured, true, expanded_u, *, p=0.95,
                   level: float = 0.99) -> CoverageCheck:
    """The check for measured and true values (N,) m and expanded uncertainties (N,) m, whose
    statements claim the probabilities ``p`` for +-U (a scalar for all, or (N,); module
    docstring)."""
    m, t, u = (np.asarray(x, dtype=float).ravel() for x in (measured, true, expanded_u))
    if not (m.shape == t.shape == u.shape) or m.size == 0:
        raise InputError("coverage check: need equally many measured values, true values and uncertainties")
    if np.any(~(u > 0)):
        raise InputError("coverage check: every expanded uncertainty must be > 0")
    claimed = np.broadcast_to(np.asarray(p, dtype=float), m.shape) if np.ndim(p) == 0 else np.asarray(p, float)
    if claimed.shape != m.shape:
        raise InputError(f"coverage check: need one claimed probability or {m.size}, got {claimed.size}")
    en = (m - t) / u
    frac = float(np.mean(np.abs(en) <= 1.0))
    lo, hi = coverage_interval(claimed, level)
    return CoverageCheck(task, state, en, frac, (lo, hi), bool(lo <= frac <= hi), np.array(claimed))
