"""The Monte Carlo's normal draws: a counter-based stream, the same numbers for any threads.

Element j of a block (row r of R rows, trial t of m: j = r m + t) is a pure function of the
block's two keys (k1, k2: drawn from the caller's ``numpy.random.Generator``, so one seed gives
one run) and of j, never of the order in which it is computed: the compiled kernel
(:func:`errors._kernels_mc.normal_rows`) fills the rows in parallel chunks and gives the same
bits as the numpy reference here (:func:`normal_rows`) on any number of threads.

- Words: SplitMix64 (Steele, Lea & Flood 2014; Stafford's mix13 finaliser) of the counter,
  ``w_j = mix(k1 + j gamma)``: the SplitMix64 sequence itself, which passes BigCrush. A draw
  that needs further words (the ziggurat's rejections, about 1.2 % of them) takes them from
  ``mix(k2 + (256 j + a) gamma)``, a = 0, 1, ...: its own words, so no other element moves.
- Normal: the ziggurat of Marsaglia & Tsang (2000) in the 256-strip, 52-bit form of numpy's
  ``standard_normal`` (strip index from the low 8 bits, the sign from bit 8, 52 bits of
  magnitude; tails by Marsaglia's exponential rejection). The tables are built here from their
  definition (:func:`tables`); given the same words the transform is numpy's to 1e-13
  (``tests/test_kernels_errors.py``).

Why not numpy's generator: its ``standard_normal`` costs about 9 ns a number on this machine, 9x a
copy of the Monte Carlo's data for the 21 active inputs of 10^4 trials alone; a counter-based
stream costs one hash a number (no state) and runs on every core with fixed results.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["tables", "block_keys", "normal_rows", "one_normal", "GAMMA", "ZIGGURAT_R"]

MASK64 = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15
_M1, _M2 = 0xBF58476D1CE4E5B9, 0x94D049BB133111EB
#: the ziggurat's right-most strip edge for 256 strips (Marsaglia & Tsang 2000)
ZIGGURAT_R = 3.6541528853610088
_MASK52 = 0x000FFFFFFFFFFFFF
_TWO53 = 1.0 / 9007199254740992.0
#: words a draw may take from its own further stream before it would share another's (never
#: reached in practice: each attempt succeeds with probability > 0.98)
SLOW_WORDS = 256


@functools.lru_cache(maxsize=1)
def tables():
    """(ki (256,) uint64, wi (256,), fi (256,)): the ziggurat's strips for N(0, 1).

    x_255 = r, v = r f(r) + int_r^inf f (the area of each strip), x_{i-1} = f^-1(v / x_i + f(x_i)),
    f(x) = exp(-x^2/2); strip i accepts a 52-bit magnitude below ki[i] = 2^52 x_{i-1} / x_i at
    once, as x = magnitude * wi[i] (wi = x_i / 2^52); fi[i] = f(x_i). Strip 0 is the base with
    the tail (its width v / f(r))."""
    r = ZIGGURAT_R
    f = lambda x: math.exp(-0.5 * x * x)  # noqa: E731
    v = r * f(r) + math.sqrt(math.pi / 2) * math.erfc(r / math.sqrt(2.0))
    ki = np.zeros(256, dtype=np.uint64)
    wi = np.zeros(256)
    fi = np.zeros(256)
    m1 = 2.0**52
    q = v / f(r)
    ki[0] = int((r / q) * m1)
    wi[0], wi[255] = q / m1, r / m1
    fi[0], fi[255] = 1.0, f(r)
    dn = tn = r
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + f(dn)))
        ki[i + 1] = int((dn / tn) * m1)
        tn = dn
        fi[i], wi[i] = f(dn), dn / m1
    for a in (ki, wi, fi):
        a.setflags(write=False)
    return ki, wi, fi


def block_keys(rng: np.random.Generator) -> tuple[int, int]:
    """The two 64-bit keys of one block, from the caller's generator (two words of it)."""
    k = rng.integers(0, 2**64, size=2, dtype=np.uint64, endpoint=False)
    return int(k[0]), int(k[1])


def _mix(z: int) -> int:
    z = ((z ^ (z >> 30)) * _M1) & MASK64
    z = ((z ^ (z >> 27)) * _M2) & MASK64
    return z ^ (z >> 31)


def one_normal(w: int, next_word) -> float:
    """The ziggurat's N(0, 1) value from the word ``w`` and, when it is rejected, further words
    from ``next_word()`` (numpy's order of use: a double is the top 53 bits)."""
    ki, wi, fi = tables()
    while True:
        idx = w & 0xFF
        rabs = (w >> 9) & _MASK52
        x = rabs * float(wi[idx])
        if (w >> 8) & 1:
            x = -x
        if rabs < int(ki[idx]):
            return x
        if idx == 0:  # the tail beyond r
            while True:
                xx = -math.log1p(-(next_word() >> 11) * _TWO53) / ZIGGURAT_R
                yy = -math.log1p(-(next_word() >> 11) * _TWO53)
                if yy + yy > xx * xx:
                    return -(ZIGGURAT_R + xx) if (rabs >> 8) & 1 else ZIGGURAT_R + xx
        if (float(fi[idx - 1]) - float(fi[idx])) * ((next_word() >> 11) * _TWO53) + float(fi[idx]) \
                < math.exp(-0.5 * x * x):
            return x
        w = next_word()


def _words(k, j):
    """mix(k + j gamma) of uint64 counters ``j`` (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = np.uint64(k) + j * np.uint64(GAMMA)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
    return z ^ (z >> np.uint64(31))


def normal_rows(keys, rows: int, m: int) -> np.ndarray:
    """(rows, m) N(0, 1) draws of element j = r m + t (module docstring; the numpy reference of
    :func:`errors._kernels_mc.normal_rows`)."""
    ki, wi, _ = tables()
    k1, k2 = keys
    w = _words(k1, np.arange(rows * m, dtype=np.uint64))
    idx = (w & np.uint64(0xFF)).astype(np.intp)
    rabs = (w >> np.uint64(9)) & np.uint64(_MASK52)
    x = rabs.astype(float) * wi[idx]
    x = np.where((w >> np.uint64(8)) & np.uint64(1), -x, x)
    for j in np.flatnonzero(rabs >= ki[idx]):  # rejected at once: the slow path, word by word
        base = (int(j) * SLOW_WORDS) & MASK64
        count = iter(range(1 << 62))
        x[j] = one_normal(int(w[j]), lambda: _mix((k2 + ((base + next(count)) & MASK64) * GAMMA) & MASK64))
    return x.reshape(rows, m)
