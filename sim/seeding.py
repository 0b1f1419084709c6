"""Independent random streams from one user-facing seed."""

from __future__ import annotations

import numpy as np

__all__ = ["independent_seeds"]


def independent_seeds(seed: int, n: int, *key: int) -> list:
    """``n`` independent integer seeds from ``seed`` (and ``key``) by ``numpy.random.SeedSequence``.

    The draw of a machine, its sensors' noise, the master CMM and the Monte Carlo each get
    their own: streams started from one integer would repeat the same numbers (a laser's
    noise equal to its drawn bias).
    """
    state = np.random.SeedSequence([int(seed), *map(int, key)]).generate_state(n, dtype=np.uint32)
    return [int(v) for v in state]
