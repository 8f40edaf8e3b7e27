"""Plain coverage as a table of every arrival order: one bit per permutation, compiled with numba.

Up to :data:`TABLE_ITEMS` items, the n! arrival orders fit in memory as bits
(12 items: 479,001,600 orders, 57 MiB), indexed by their lexicographic rank
over the session's item list.  Adding a CDG sets the bit of each of its linear
extensions; the next counterexample is the first order whose bit is clear.
Both are exact, so the table answers as the SAT formula does, at a cost that
does not grow with the plan count: a CDG costs its linear extensions, and the
search for a clear bit moves forward through the table once over a whole run
(bits are only ever set, except those of temporary CDGs).

Extensions are enumerated depth first over the items that may come next (all
their predecessors placed).  Once no edge is left among the unplaced items,
every completion of the prefix is an extension, and those are one contiguous
block of ranks, set a word at a time: an edgeless CDG costs n! / 64 word
writes, not n! leaves.

Examples
--------
>>> table = OrderTable(3)
>>> table.add(np.array([0, 0, 0b001], dtype=np.int64))  # item 0 before item 2: 3 of the 6 orders
3
>>> table.first_clear()
3
>>> table.unrank(3)
[1, 2, 0]
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TABLE_ITEMS = 12
"""The most items a table is built for (13 would take 742 MiB)."""

@njit(cache=True, nogil=True)
def _popcount(x):  # pragma: no cover - compiled
    x = np.uint64(x)
    count = 0
    while x:
        x &= x - np.uint64(1)
        count += 1
    return count


@njit(cache=True, nogil=True)
def _set_range(bits, lo, hi):  # pragma: no cover - compiled
    """Set bits [lo, hi); return how many were clear."""
    new = 0
    w_lo, w_hi = lo >> 6, (hi - 1) >> 6
    for w in range(w_lo, w_hi + 1):
        a = lo - (w << 6) if w == w_lo else 0
        b = hi - (w << 6) if w == w_hi else 64
        if b - a == 64:
            mask = np.uint64(0xFFFFFFFFFFFFFFFF)
        else:
            mask = ((np.uint64(1) << np.uint64(b - a)) - np.uint64(1)) << np.uint64(a)
        new += _popcount(mask & ~bits[w])
        bits[w] |= mask
    return new


@njit(cache=True, nogil=True)
def _mark_extensions(pred, n, fact, bits):  # pragma: no cover - compiled
    """Set the bit of every linear extension of the DAG given by ``pred`` (bitmask of predecessors per item)."""
    placed = np.zeros(n + 1, np.int64)
    rank = np.zeros(n + 1, np.int64)
    cand = np.zeros(n + 1, np.int64)
    new = 0
    d = 0
    while d >= 0:
        here = placed[d]
        if cand[d] == 0:  # first visit: is any edge left among the unplaced items?
            free = True
            for i in range(n):
                if not (here >> i) & 1 and pred[i] & ~here:
                    free = False
                    break
            if free:
                new += _set_range(bits, rank[d], rank[d] + fact[n - d])
                d -= 1
                continue
        i = cand[d]
        while i < n and ((here >> i) & 1 or pred[i] & ~here):
            i += 1
        if i >= n:
            d -= 1
            continue
        cand[d] = i + 1
        smaller = i - _popcount(here & ((1 << i) - 1))
        placed[d + 1] = here | (1 << i)
        rank[d + 1] = rank[d] + smaller * fact[n - 1 - d]
        cand[d + 1] = 0
        d += 1
    return new


@njit(cache=True, nogil=True)
def _first_unfilled(bits, start):  # pragma: no cover - compiled
    """The first word at or after ``start`` with a clear bit (the word count if none)."""
    w = start
    while w < bits.shape[0] and bits[w] == np.uint64(0xFFFFFFFFFFFFFFFF):
        w += 1
    return w


@njit(cache=True, nogil=True)
def _first_clear(bits, extra, start, total):  # pragma: no cover - compiled
    """The first rank at or after word ``start`` clear in ``bits | extra`` (below ``total``), or -1."""
    words = bits.shape[0]
    use_extra = extra.shape[0] == words
    for w in range(start, words):
        x = bits[w]
        if use_extra:
            x |= extra[w]
        if x != np.uint64(0xFFFFFFFFFFFFFFFF):
            inv = ~x
            b = 0
            while not (inv >> np.uint64(b)) & np.uint64(1):
                b += 1
            r = (w << 6) + b
            return r if r < total else -1
    return -1


@njit(cache=True, nogil=True)
def _unrank(r, n, fact):  # pragma: no cover - compiled
    left = np.arange(n)
    out = np.empty(n, np.int64)
    size = n
    for d in range(n):
        q = r // fact[n - 1 - d]
        r -= q * fact[n - 1 - d]
        out[d] = left[q]
        for k in range(q, size - 1):
            left[k] = left[k + 1]
        size -= 1
    return out


class OrderTable:
    """One bit per arrival order of ``n`` items, set for the orders some added CDG allows.

    Parameters
    ----------
    n : int
        The item count, at most :data:`TABLE_ITEMS`.

    Examples
    --------
    >>> table = OrderTable(2)
    >>> table.add(np.array([0, 0], dtype=np.int64)), table.first_clear()
    (2, None)
    """

    def __init__(self, n: int) -> None:
        if not 1 <= n <= TABLE_ITEMS:
            raise ValueError(f"an order table holds 1 to {TABLE_ITEMS} items, not {n}")
        self.n = n
        self.total = math.factorial(n)
        self.fact = np.array([math.factorial(k) for k in range(n + 1)], dtype=np.int64)
        words = (self.total + 63) // 64
        self.bits = np.zeros(words, dtype=np.uint64)
        self.extra = np.zeros(0, dtype=np.uint64)  # the temporary CDGs' orders, allocated when first needed
        self.covered = 0
        self._start = 0  # every word before it is full in ``bits``

    def add(self, pred: np.ndarray, *, temporary: bool = False) -> int:
        """Set the orders allowed by a DAG (``pred[i]``: bitmask of the items before item i); return how many were new."""
        if temporary:
            if self.extra.shape[0] == 0:
                self.extra = np.zeros_like(self.bits)
            return int(_mark_extensions(pred, self.n, self.fact, self.extra))
        new = int(_mark_extensions(pred, self.n, self.fact, self.bits))
        self.covered += new
        return new

    def clear_temporary(self) -> None:
        """Forget the temporary CDGs' orders."""
        self.extra = np.zeros(0, dtype=np.uint64)

    def first_clear(self) -> int | None:
        """The lexicographically first order no CDG allows, as its rank; None when every order is allowed."""
        self._start = int(_first_unfilled(self.bits, self._start))
        r = int(_first_clear(self.bits, self.extra, self._start, self.total))
        return None if r < 0 else r

    def unrank(self, r: int) -> list[int]:
        """The order (item indices) of lexicographic rank ``r``."""
        return [int(v) for v in _unrank(r, self.n, self.fact)]
