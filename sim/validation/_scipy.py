"""scipy.stats for the checks, imported at first use: about 1 s of import, which ``tetracmm
validate`` would otherwise pay before it starts its workers (no check needs it that early)."""

from __future__ import annotations

__all__ = ["stats"]


def stats():
    """The ``scipy.stats`` module."""
    from scipy import stats as module

    return module
