"""scipy.stats for the checks, imported at first use: about 1 s of import, which ``tetracmm
validate`` would otherwise pay before it starts its workers (no check needs it that early)."""

from __future__ import annotations

__all__ = ["stats", "chi2_ppf"]


def chi2_ppf(q, dof):
    """``scipy.stats.chi2.ppf(q, dof)`` by its own definition, ``2 gammaincinv(dof / 2, q)``
    (the same numbers to the bit), from ``scipy.special`` (~0.2 s to import, not scipy.stats' ~0.7 s)."""
    from scipy import special

    return 2.0 * special.gammaincinv(dof / 2, q)


def stats():
    """The ``scipy.stats`` module."""
    from scipy import stats as module

    return module
