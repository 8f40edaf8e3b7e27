"""The synthetic oracle's loops on item indices, compiled with numba (:func:`anyorder.oracle.synthetic.plain_plan`).

Items are indices ``0 .. n-1`` and ``pred[i]`` is the bitmask of the items a
request puts directly before item i.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def acyclic(pred, n):  # pragma: no cover - compiled
    """True iff the precedences have no cycle (items taken while all their predecessors are placed)."""
    placed = 0
    full = (1 << n) - 1
    while placed != full:
        step = placed
        for i in range(n):
            if not (placed >> i) & 1 and not (pred[i] & ~placed):
                step |= 1 << i
        if step == placed:
            return False
        placed = step
    return True


@njit(cache=True, nogil=True)
def extension_and_cdg(pred, n, tie, coins, keep, pos, edges):  # pragma: no cover - compiled
    """The order and the reduced CDG of one synthetic plan; returns the edge count.

    ``pos`` receives the order (item indices): among the items whose
    predecessors are all placed, the one of smallest ``tie`` first.  ``coins``
    holds one uniform per pair of positions ``(a, b)``, ``a < b``, in
    ``itertools.combinations`` order; the pair is drawn when its coin is below
    ``keep``.  ``edges[k] = u * n + v`` (item indices) receives the drawn pairs
    not implied by other drawn pairs, sorted by the positions of tail, then head.
    """
    placed = 0
    for k in range(n):
        best = -1
        for i in range(n):
            if not (placed >> i) & 1 and not (pred[i] & ~placed) and (best < 0 or tie[i] < tie[best]):
                best = i
        pos[k] = best
        placed |= 1 << best
    return reduced_pairs(pos, n, coins, keep, edges, 0)


@njit(cache=True, nogil=True)
def reduced_pairs(pos, n, coins, keep, edges, offset):  # pragma: no cover - compiled
    """The drawn pairs of positions along the order ``pos`` not implied by other drawn pairs; returns their count.

    ``coins`` and ``keep`` as for :func:`extension_and_cdg`; ``edges[offset + k]
    = u * n + v`` (item indices), sorted by the positions of tail, then head.
    """
    reach = np.zeros(n, np.int64)  # positions reachable from each position over the kept pairs
    kept = np.zeros(coins.shape[0], np.bool_)
    for a in range(n - 2, -1, -1):  # later tails first: their reach is known when an earlier tail needs it
        base = a * n - a * (a + 1) // 2 - a - 1  # pair (a, b) has coin base + b
        r = 0
        for b in range(a + 1, n):
            if coins[base + b] < keep and not (r >> b) & 1:  # drawn, and no earlier head of a reaches b
                kept[base + b] = True
                r |= (1 << b) | reach[b]
        reach[a] = r
    count = 0
    for a in range(n - 1):
        base = a * n - a * (a + 1) // 2 - a - 1
        for b in range(a + 1, n):
            if kept[base + b]:
                edges[offset + count] = pos[a] * n + pos[b]
                count += 1
    return count


@njit(cache=True, nogil=True)
def chain_cdg(orders, k, n, coins, keep, pred, edges, offset):  # pragma: no cover - compiled
    """The reduced CDG of the synthetic plan for the chain of the order ``orders[k]``; returns the edge count.

    A chain has one linear extension, the order itself, so the plan's order
    is ``orders[k]`` whatever the tie-breaking draws.  The edges go to
    ``edges[offset:]`` as :func:`reduced_pairs` writes them, and ``pred[i]``
    receives the bitmask of the items they put directly before item i.
    """
    pos = orders[k]
    count = reduced_pairs(pos, n, coins, keep, edges, offset)
    for i in range(n):
        pred[i] = 0
    for c in range(offset, offset + count):
        code = np.int64(edges[c])
        pred[code % n] |= np.int64(1) << (code // n)
    return count
