"""k-buffered coverage by the paper's recursive search (Alg. 7, Verify-CDG-Coverage-Buf).

The search walks arrival prefixes.  Each live plan carries its greedy state:
the items it has *packed* and the items waiting in its *buffer* (both bitmasks;
the plan's remaining graph ``G_i`` is its CDG without the packed items).  One
call does, in the paper's order:

1. clean every buffer: pack each buffered item whose ancestors are all packed,
   repeatedly (line 1);
2. fail if some unarrived v has no plan left to go to: v is a root of no
   ``G_i`` and every buffer is full (line 2, exact: a plan survives v iff v is
   a root of ``G_i`` or ``|B_i| < k``);
3. succeed if some ``G_i`` has at least ``n - k + |B_i|`` roots among the
   ``n`` unarrived items (line 3): its non-roots (the only items that can ever
   be buffered again) plus its buffer fit in k slots, whatever comes next;
4. drop every unarrived item that is a singleton of every ``G_i`` (line 4):
   it is packed on arrival by every plan and frees nobody;
5. branch on the next arrival v (lines 5-18): a plan survives with v packed
   when v is a root of ``G_i``, or with v buffered when ``|B_i| < k``.

Plan states are immutable integers, so a child costs O(m) words and "undo"
is free; the ``n`` of line 3 is the number of *unarrived* items of the current
call, after earlier singleton removals (see ``docs/encodings-variants.md``).
States proved covered are remembered, so a prefix reached twice (two arrival
orders of the same items ending in the same plan states) is explored once.
"""

from __future__ import annotations

from collections.abc import Sequence

from anyorder.compat import BitGraph, bits
from anyorder.deadline import deadline_after, now
from anyorder.errors import TimeLimitReached
from anyorder.model import CDG, ItemId

PlanState = tuple[int, int, int]  # (plan index, packed mask, buffer mask)

_MEMO_LIMIT = 2_000_000


def clean_buffer(graph: BitGraph, packed: int, buffer: int) -> tuple[int, int]:
    """Pack every buffered item whose ancestors are all packed, until none is left.

    Returns
    -------
    (int, int)
        The new packed and buffer masks.

    Examples
    --------
    >>> g = BitGraph.of(CDG(("a", "b", "c"), [("c", "b"), ("b", "a")]), ("a", "b", "c"))
    >>> clean_buffer(g, 0b100, 0b011)  # c packed, a and b waiting: both follow
    (7, 0)
    """
    changed = True
    while changed and buffer:
        changed = False
        for i in bits(buffer):
            if not graph.ancestors[i] & ~packed:
                packed |= 1 << i
                buffer &= ~(1 << i)
                changed = True
    return packed, buffer


class _BufferSearch:
    def __init__(self, items: Sequence[ItemId], cdgs: Sequence[CDG], k: int, time_limit: float | None) -> None:
        self.items = tuple(items)
        self.graphs = [BitGraph.of(g, self.items) for g in cdgs]
        self.k = k
        self.deadline = deadline_after(time_limit)
        self.time_limit = time_limit
        self.calls = 0
        self.memo_hits = 0
        self.covered: set[tuple[int, frozenset[PlanState]]] = set()

    def stats(self) -> dict[str, int]:
        return {"calls": self.calls, "memo_hits": self.memo_hits, "memo_states": len(self.covered)}

    def _tick(self) -> None:
        self.calls += 1
        if self.deadline is not None and self.calls % 512 == 0 and now() > self.deadline:
            raise TimeLimitReached(self.time_limit or 0.0, self.stats())

    def search(self, unarrived: int, states: list[PlanState]) -> list[int] | None:
        """A killing arrival prefix (bit indices) from this node, or None if covered."""
        self._tick()
        k, graphs = self.k, self.graphs
        # line 1: clean the buffers
        cleaned = []
        for i, packed, buffer in states:
            packed, buffer = clean_buffer(graphs[i], packed, buffer)
            cleaned.append((i, packed, buffer))
        # line 2: an arrival no plan survives
        for v in bits(unarrived):
            if not any(
                not graphs[i].ancestors[v] & ~packed or buffer.bit_count() < k for i, packed, buffer in cleaned
            ):
                return [v]
        # line 3: roots >= n - k + |B_i|, i.e. the unarrived non-roots plus the
        # buffer fit in k slots; counted with an early exit
        pending = bits(unarrived)
        for i, packed, buffer in cleaned:
            anc = graphs[i].ancestors
            waiting = buffer.bit_count()
            for u in pending:
                if anc[u] & ~packed:
                    waiting += 1
                    if waiting > k:
                        break
            if waiting <= k:
                return None
        # line 4: singletons of every remaining graph
        for v in bits(unarrived):
            bit = 1 << v
            if all(
                not (graphs[i].ancestors[v] | graphs[i].descendants[v]) & ~packed for i, packed, _ in cleaned
            ):
                unarrived &= ~bit
                cleaned = [(i, packed | bit, buffer) for i, packed, buffer in cleaned]
        if not unarrived:
            return None
        key = (unarrived, frozenset(cleaned))
        if key in self.covered:
            self.memo_hits += 1
            return None
        # lines 5-18: branch on the next arrival, fewest surviving plans first
        branches = []
        for v in bits(unarrived):
            bit = 1 << v
            child: list[PlanState] = []
            for i, packed, buffer in cleaned:
                if not graphs[i].ancestors[v] & ~packed:
                    child.append((i, packed | bit, buffer))
                elif buffer.bit_count() < k:
                    child.append((i, packed, buffer | bit))
            branches.append((len(child), v, child))
        branches.sort(key=lambda b: (b[0], b[1]))
        for _, v, child in branches:
            found = self.search(unarrived & ~(1 << v), child)
            if found is not None:
                return [v, *found]
        if len(self.covered) < _MEMO_LIMIT:
            self.covered.add(key)
        return None


def buffered_killing_prefix(
    items: Sequence[ItemId], cdgs: Sequence[CDG], k: int, *, time_limit: float | None = None
) -> tuple[tuple[ItemId, ...] | None, dict[str, int]]:
    """Run Alg. 7: an arrival prefix that overflows every plan's buffer, or None.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        One per plan, over ``items``.
    k : int
        Buffer capacity.
    time_limit : float, optional
        Seconds before :class:`~anyorder.errors.TimeLimitReached`.

    Returns
    -------
    (tuple of str or None, dict)
        The prefix (None: every order is buffer-compatible with some plan) and
        the search statistics.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g = CDG(items, [("a", "b"), ("a", "c")])
    >>> buffered_killing_prefix(items, [g], 1)[0]
    ('b', 'c')
    >>> buffered_killing_prefix(items, [g], 2)[0] is None
    True
    """
    search = _BufferSearch(items, cdgs, k, time_limit)
    start = [(i, 0, 0) for i in range(len(cdgs))]
    found = search.search((1 << len(search.items)) - 1, start)
    prefix = None if found is None else tuple(search.items[i] for i in found)
    return prefix, search.stats()
