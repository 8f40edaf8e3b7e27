"""k-buffered coverage by a search along the chain of arrival sets, with a memo of dead states kept across rounds.

An arrival order is the chain of its prefix sets, and it overflows a plan's
k-buffer iff the chain passes through a set A where the plan's greedy buffer
holds more than k items (:mod:`anyorder.encodings.buffered_sets`: that buffer
depends only on the set arrived).  A counterexample is a chain that passes
through the *overflow region* ``B_i = {A : counts_i[A] > k}`` of every plan.
This module finds one, or proves there is none, by a depth-first search that
adds one item at a time from the empty set:

* state ``(A, need)``: the chain so far ends in A, and ``need`` (a bit per
  plan) holds the plans it has not yet overflowed;
* ``need`` empty: any completion of the chain is a counterexample;
* prune: a plan of ``need`` whose region has no superset of A (``reach[A]``,
  per set the plans with some superset-or-equal of it in their region)
  cannot be overflowed any more;
* memo: a state whose search failed is *dead*, and so is every ``(A, need')``
  with ``need'`` a superset of ``need`` (more plans to overflow).

Adding a plan keeps every dead state dead (the new plan's bit only makes
``need`` larger), so the memo is kept from round to round; a temporary plan
(:meth:`ChainSearch.drop`) retires its bit, which no later state carries, so
dead states recorded with it in ``need`` can no longer match and the others
stay valid (their deadness depends on the plans of their ``need`` only).

On the NDOP rounds of ``benchmarks/fig14_sessions.py`` (Buf 3, p = 0.5) the
search answered the same sequence of formulas 20 to 60 times faster than
CaDiCaL on the set-chain formula (``docs/encodings.md``, "Coverage sessions").
It is exponential in the item count (two ints per set), so it serves the same
small item counts as the set formula.
"""

from __future__ import annotations

import sys

import numpy as np

from anyorder.deadline import now


class SearchInterrupted(Exception):
    """The deadline passed during a search (the memo stays valid)."""


class ChainSearch:
    """The plans' overflow regions over all ``2^n`` arrival sets, and the search of the module docstring.

    Parameters
    ----------
    n : int
        Number of items (bit ``v`` of a set is item ``v``).
    k : int
        Buffer capacity.

    Examples
    --------
    >>> from anyorder.encodings.buffered_sets import blocked_counts
    >>> search = ChainSearch(3, 1)
    >>> _ = search.add(blocked_counts([0, 1, 1], 3))  # item 0 before items 1 and 2
    >>> search.find()  # 1 and 2 must arrive before 0: both wait
    [1, 2, 0]
    >>> _ = search.add(blocked_counts([6, 0, 0], 3))  # items 1 and 2 before item 0
    >>> search.find() is None
    True
    """

    CHECK_EVERY = 2048  # nodes between two readings of the clock

    def __init__(self, n: int, k: int) -> None:
        self.n, self.k = n, k
        size = 1 << n
        self._sets = np.arange(size, dtype=np.int64)
        self._hit = [0] * size  # per set: the plans whose region holds it
        self._reach = [0] * size  # per set: the plans whose region holds it or a superset
        self._dead: list[list[int]] = [[] for _ in range(size)]
        self.active = 0  # the bits of the plans present
        self._bits = 0  # bits handed out so far (a dropped plan's bit is not reused)
        self.nodes = 0  # search nodes visited, over all calls

    def add(self, counts: np.ndarray) -> int:
        """Add a plan by its blocked counts (:func:`~anyorder.encodings.buffered_sets.blocked_counts`); its bit."""
        region = counts > self.k
        up = region.copy()
        sets = self._sets
        for v in range(self.n):  # up[A] = some superset-or-equal of A in the region
            low = sets[(sets >> v) & 1 == 0]
            up[low] |= up[low | (1 << v)]
        index = self._bits
        self._bits += 1
        bit = 1 << index
        hit, reach = self._hit, self._reach
        for a in np.flatnonzero(region).tolist():
            hit[a] |= bit
        for a in np.flatnonzero(up).tolist():
            reach[a] |= bit
        self.active |= bit
        return index

    def drop(self, indices: list[int]) -> None:
        """Remove plans (by the bits :meth:`add` returned); their bits are retired."""
        mask = 0
        for i in indices:
            mask |= 1 << i
        if not mask:
            return
        keep = ~mask
        self.active &= keep
        self._hit = [h & keep for h in self._hit]
        self._reach = [r & keep for r in self._reach]

    def find(self, deadline: float | None = None) -> list[int] | None:
        """An arrival order (item indices) that overflows every plan present, or None when there is none.

        Raises
        ------
        SearchInterrupted
            When ``deadline`` (on :func:`anyorder.deadline.now`) passes first.
        """
        n = self.n
        if not self.active:
            return list(range(n))
        if self.active & ~self._reach[0]:  # some plan never overflows: it covers every order
            return None
        full = (1 << n) - 1
        hit, reach, dead = self._hit, self._reach, self._dead
        budget = [self.CHECK_EVERY]

        def search(a: int, need: int) -> list[int] | None:
            budget[0] -= 1
            if budget[0] <= 0:
                self.nodes += self.CHECK_EVERY
                budget[0] = self.CHECK_EVERY
                if deadline is not None and now() >= deadline:
                    raise SearchInterrupted
            for r in dead[a]:
                if need & r == r:
                    return None
            for v in range(n):
                bit = 1 << v
                if a & bit:
                    continue
                b = a | bit
                left = need & ~hit[b]
                if not left:
                    return [v]
                if b == full or left & ~reach[b]:
                    continue
                found = search(b, left)
                if found is not None:
                    found.append(v)
                    return found
            dead[a].append(need)
            return None

        limit = sys.getrecursionlimit()
        sys.setrecursionlimit(max(limit, 4 * n + 100))
        try:
            found = search(0, self.active)
        finally:
            self.nodes += self.CHECK_EVERY - budget[0]
            sys.setrecursionlimit(limit)
        if found is None:
            return None
        order = found[::-1]
        arrived = set(order)
        return order + [v for v in range(n) if v not in arrived]
