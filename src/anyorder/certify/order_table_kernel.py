"""The order table's loops, compiled with numba (:mod:`anyorder.certify.order_table` holds the table).

Ranks are lexicographic over item indices 0 .. n-1; ``fact[k]`` is k!.
"""

from __future__ import annotations

import numpy as np
from numba import njit


POPCOUNT = np.array([bin(k).count("1") for k in range(1 << 12)], dtype=np.int64)
"""Bits set in each 12-bit number (the item sets of a table's orders), a constant of the compiled loops."""


@njit(cache=True, nogil=True)
def popcount(x):  # pragma: no cover - compiled
    """Bits set in a 64-bit word (the SWAR sum: a fixed dozen operations, not one step per bit)."""
    x = np.uint64(x)
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@njit(cache=True, nogil=True)
def set_range(bits, lo, hi):  # pragma: no cover - compiled
    """Set bits [lo, hi); return how many were clear."""
    if hi - lo == 1:  # the usual leaf: one order
        w = lo >> 6
        mask = np.uint64(1) << np.uint64(lo & 63)
        if bits[w] & mask:
            return 0
        bits[w] |= mask
        return 1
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
def mark_extensions(pred, n, fact, bits, lo=0):  # pragma: no cover - compiled
    """Set the bit of every linear extension of the DAG given by ``pred`` (bitmask of predecessors per item).

    Depth first over the placed sets, each with the bitmask of the items that
    may come next (every predecessor placed), tried lowest first: placing one
    makes ready only successors of it, so a child's set is its parent's with
    that item out and some of its successors in.  When the ready set is every
    unplaced item, the completions are one block of ranks.  Ranks below ``lo``
    are known to be set already: a prefix whose completions all lie below it is
    not entered.
    """
    full = (1 << n) - 1
    succ = np.zeros(n, np.int64)
    first = 0
    for j in range(n):
        m = pred[j]
        if m == 0:
            first |= 1 << j
        while m:
            low = m & -m
            succ[POPCOUNT[low - 1]] |= 1 << j
            m ^= low
    placed = np.zeros(n + 1, np.int64)
    rank = np.zeros(n + 1, np.int64)
    ready = np.zeros(n + 1, np.int64)
    left = np.zeros(n + 1, np.int64)  # the ready items at each depth not tried yet
    ready[0] = first
    new = 0
    d = 0
    enter = True
    while d >= 0:
        here = placed[d]
        if enter:
            if rank[d] + fact[n - d] <= lo:  # every completion is set already
                d -= 1
                enter = False
                continue
            if ready[d] == full & ~here:
                new += set_range(bits, rank[d], rank[d] + fact[n - d])
                d -= 1
                enter = False
                continue
            left[d] = ready[d]
        cand = left[d]
        if cand == 0:
            d -= 1
            enter = False
            continue
        low = cand & -cand
        left[d] = cand ^ low
        i = POPCOUNT[low - 1]
        now = here | low
        nxt = ready[d] ^ low
        s = succ[i]
        while s:
            b = s & -s
            if not (pred[POPCOUNT[b - 1]] & ~now):
                nxt |= b
            s ^= b
        placed[d + 1] = now
        ready[d + 1] = nxt
        rank[d + 1] = rank[d] + (i - POPCOUNT[here & (low - 1)]) * fact[n - 1 - d]
        d += 1
        enter = True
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
def first_clear_order(bits, extra, start, total, n, fact, out):  # pragma: no cover - compiled
    """``first_unfilled``, ``first_clear`` and ``unrank`` in one call.

    Returns the new first unfilled word of ``bits`` and whether a rank is
    clear; when one is, the order of the first is written to ``out``.
    """
    w = first_unfilled(bits, start)
    r = first_clear(bits, extra, w, total)
    if r < 0:
        return w, False
    out[:] = unrank(r, n, fact)
    return w, True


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


@njit(cache=True, nogil=True)
def next_order(bits, extra, start, total, n, fact, orders, k, pred):  # pragma: no cover - compiled
    """``first_clear_order`` into ``orders[k]``, checked against the DAG ``pred`` added last.

    Returns the new first unfilled word of ``bits`` and a state: 0 when no
    rank is clear, 1 when ``orders[k]`` holds the first clear order and ``pred``
    does not allow it, 2 when ``pred`` allows it (the table disagrees with
    the DAG it was just given).
    """
    w, found = first_clear_order(bits, extra, start, total, n, fact, orders[k])
    if not found:
        return w, 0
    placed = 0
    allowed = True
    for d in range(n):
        i = np.int64(orders[k, d])
        if pred[i] & ~placed:
            allowed = False
        placed |= 1 << i
    return w, 2 if allowed else 1
