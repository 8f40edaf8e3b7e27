"""The order table's loops, compiled with numba (:mod:`anyorder.certify.order_table` holds the table).

Ranks are lexicographic over item indices 0 .. n-1; ``fact[k]`` is k!.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def popcount(x):  # pragma: no cover - compiled
    x = np.uint64(x)
    count = 0
    while x:
        x &= x - np.uint64(1)
        count += 1
    return count


@njit(cache=True, nogil=True)
def set_range(bits, lo, hi):  # pragma: no cover - compiled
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
        new += popcount(mask & ~bits[w])
        bits[w] |= mask
    return new


@njit(cache=True, nogil=True)
def mark_extensions(pred, n, fact, bits):  # pragma: no cover - compiled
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
                new += set_range(bits, rank[d], rank[d] + fact[n - d])
                d -= 1
                continue
        i = cand[d]
        while i < n and ((here >> i) & 1 or pred[i] & ~here):
            i += 1
        if i >= n:
            d -= 1
            continue
        cand[d] = i + 1
        smaller = i - popcount(here & ((1 << i) - 1))
        placed[d + 1] = here | (1 << i)
        rank[d + 1] = rank[d] + smaller * fact[n - 1 - d]
        cand[d + 1] = 0
        d += 1
    return new


@njit(cache=True, nogil=True)
def first_unfilled(bits, start):  # pragma: no cover - compiled
    """The first word at or after ``start`` with a clear bit (the word count if none)."""
    w = start
    while w < bits.shape[0] and bits[w] == np.uint64(0xFFFFFFFFFFFFFFFF):
        w += 1
    return w


@njit(cache=True, nogil=True)
def first_clear(bits, extra, start, total):  # pragma: no cover - compiled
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
def unrank(r, n, fact):  # pragma: no cover - compiled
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
