"""Where one arrival order overflows the k-buffer of every plan, for many plans at once.

A buffered coverage session checks each counterexample against every plan
(all must overflow) and needs the latest of the plans' first overflow times
(the witness prefix, :func:`anyorder.certify.variants.buffered_counterexample`).
Running :func:`anyorder.compat.buffer_compatible` per plan makes that check
grow with the plan count in Python; here the plans' ancestor masks sit in one
numpy array and one order is checked against all of them in a few array
operations.  After ``t`` arrivals the greedy buffer of a plan is the set of
arrived items with an unarrived ancestor (``anyorder.compat``), so the order
overflows at the first ``t`` where that set has more than ``k`` items.

Masks are 64-bit integers, so this holds up to 62 items; larger sessions use
the per-plan check.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from anyorder.compat import BitGraph
from anyorder.model import CDG, ItemId

MAX_ITEMS = 62


class OverflowTable:
    """The ancestor masks of a growing list of plans, over a fixed item numbering.

    Parameters
    ----------
    items : sequence of str
        Bit ``i`` stands for ``items[i]`` (at most :data:`MAX_ITEMS`).

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> table = OverflowTable(items)
    >>> table.add(CDG(items, [("a", "b"), ("a", "c")]))
    >>> table.add(CDG(items, [("c", "b")]))
    >>> table.overflow_times(("b", "c", "a"), 1).tolist()  # plan 0 after 2 arrivals; plan 1 never
    [2, 0]
    """

    def __init__(self, items: Sequence[ItemId]) -> None:
        self.items = tuple(items)
        if len(self.items) > MAX_ITEMS:
            raise ValueError(f"an overflow table holds at most {MAX_ITEMS} items")
        self._index = {v: i for i, v in enumerate(self.items)}
        self._masks = np.zeros((16, len(self.items)), dtype=np.int64)
        self.size = 0

    def add(self, cdg: CDG) -> None:
        """Append one plan."""
        if self.size == len(self._masks):
            self._masks = np.concatenate([self._masks, np.zeros_like(self._masks)])
        self._masks[self.size] = BitGraph.of(cdg, self.items).ancestors
        self.size += 1

    def truncate(self, size: int) -> None:
        """Keep only the first ``size`` plans."""
        self.size = min(self.size, size)

    def overflow_times(self, order: Sequence[ItemId], k: int) -> np.ndarray:
        """Per plan: the length of the shortest prefix of ``order`` that overflows its k-buffer, 0 if none does."""
        over = self._overflows([order], k, 0)[0]
        return np.where(over.any(axis=0), over.argmax(axis=0) + 1, 0)

    def overflow_all(self, orders: Sequence[Sequence[ItemId]], k: int, first: int = 0) -> np.ndarray:
        """Per order: True iff it overflows the k-buffer of every plan from number ``first`` on."""
        return self._overflows(orders, k, first).any(axis=1).all(axis=1)

    def _overflows(self, orders: Sequence[Sequence[ItemId]], k: int, first: int) -> np.ndarray:
        """``over[o, t - 1, plan]``: more than k items wait in that plan after t arrivals of order o."""
        n = len(self.items)
        index = self._index
        arrived = np.zeros((len(orders), n + 1), dtype=np.int64)  # arrived[o, t]: the first t arrivals
        for o, order in enumerate(orders):
            for t, v in enumerate(order, start=1):
                arrived[o, t] = arrived[o, t - 1] | (1 << index[v])
        arrived = arrived[:, 1:]
        bit = np.int64(1) << np.arange(n, dtype=np.int64)
        masks = self._masks[first: self.size]
        # waiting[o, t - 1, plan, v]: v among the first t arrivals and one of its ancestors is not
        waiting = (((masks[None, None, :, :] & ~arrived[:, :, None, None]) != 0)
                   & ((arrived[:, :, None] & bit) != 0)[:, :, None, :])
        return waiting.sum(axis=3) > k


class BlockedCountTable:
    """Per plan, the size of its greedy buffer after every arrival *set*, for a growing list of plans.

    The buffer after some arrivals depends only on the set of items arrived
    (:mod:`anyorder.encodings.buffered_sets`), so a plan is one column of
    ``2^n`` counts (:func:`~anyorder.encodings.buffered_sets.blocked_counts`),
    and an order is checked against every plan by reading the rows of its n
    prefix sets: one gather of ``n x plans`` bytes.  For small item counts
    (the set-chain formula's :data:`~anyorder.encodings.buffered_sets.MAX_SET_ITEMS`).

    Parameters
    ----------
    items : sequence of str
        Bit ``i`` of a set stands for ``items[i]``.

    Examples
    --------
    >>> from anyorder.encodings.buffered_sets import blocked_counts
    >>> items = ("a", "b", "c")
    >>> table = BlockedCountTable(items)
    >>> table.add(blocked_counts(BitGraph.of(CDG(items, [("a", "b"), ("a", "c")]), items).ancestors, 3))
    >>> table.add(blocked_counts(BitGraph.of(CDG(items, [("c", "b")]), items).ancestors, 3))
    >>> table.overflow_times(("b", "c", "a"), 1).tolist()  # plan 0 after 2 arrivals; plan 1 never
    [2, 0]
    """

    def __init__(self, items: Sequence[ItemId]) -> None:
        self.items = tuple(items)
        self._index = {v: i for i, v in enumerate(self.items)}
        self._counts = np.zeros((1 << len(self.items), 16), dtype=np.int8)  # [set, plan]
        self.size = 0

    def add(self, counts: np.ndarray) -> None:
        """Append one plan's column of counts (indexed by set mask)."""
        if self.size == self._counts.shape[1]:
            self._counts = np.concatenate([self._counts, np.zeros_like(self._counts)], axis=1)
        self._counts[:, self.size] = counts
        self.size += 1

    def truncate(self, size: int) -> None:
        """Keep only the first ``size`` plans."""
        self.size = min(self.size, size)

    def overflow_times(self, order: Sequence[ItemId], k: int) -> np.ndarray:
        """Per plan: the length of the shortest prefix of ``order`` that overflows its k-buffer, 0 if none does."""
        sets = []
        arrived = 0
        for v in order:
            arrived |= 1 << self._index[v]
            sets.append(arrived)
        over = self._counts[sets, : self.size] > k  # [t - 1, plan]
        return np.where(over.any(axis=0), over.argmax(axis=0) + 1, 0)
