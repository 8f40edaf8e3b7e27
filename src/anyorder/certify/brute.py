"""Exact references by enumeration, for tests: slow, simple, independent of the engines.

Everything here follows the definitions of docs/design.md literally, by listing every
permutation (or every way of using the buffer), so that each engine can be
cross-checked on small cases.  Nothing here is meant for more than about eight
items.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from functools import lru_cache
from itertools import combinations, permutations

from anyorder.errors import InputError
from anyorder.model import CDG, Edge, ItemId


def _ancestors(cdg: CDG) -> dict[ItemId, set[ItemId]]:
    """Ancestors by repeated relaxation over the edge list (no topological order needed)."""
    anc: dict[ItemId, set[ItemId]] = {v: set() for v in cdg.items}
    changed = True
    while changed:
        changed = False
        for u, v in cdg.edges:
            before = len(anc[v])
            anc[v] |= {u} | anc[u]
            changed |= len(anc[v]) != before
    return anc


def is_compatible(order: Sequence[ItemId], cdg: CDG) -> bool:
    """True iff every edge ``(u, v)`` of ``cdg`` has ``u`` before ``v`` in ``order``.

    Examples
    --------
    >>> g = CDG(("a", "b"), [("a", "b")])
    >>> is_compatible(("a", "b"), g), is_compatible(("b", "a"), g)
    (True, False)
    """
    pos = {v: i for i, v in enumerate(order)}
    return all(pos[u] < pos[v] for u, v in cdg.edges)


def buffer_compatible(order: Sequence[ItemId], cdg: CDG, k: int) -> bool:
    """The k-buffer rule of docs/design.md: at every time t at most k arrived items have an ancestor still to come.

    Examples
    --------
    >>> g = CDG(("a", "b", "c"), [("a", "c"), ("b", "c")])
    >>> buffer_compatible(("c", "a", "b"), g, 0), buffer_compatible(("c", "a", "b"), g, 1)
    (False, True)
    """
    anc = _ancestors(cdg)
    arrived: set[ItemId] = set()
    for v in order:
        arrived.add(v)
        waiting = sum(1 for w in arrived if not anc[w] <= arrived)
        if waiting > k:
            return False
    return True


def brute_buffer_feasible(order: Sequence[ItemId], cdg: CDG, k: int) -> bool:
    """Search every way of holding and packing the arriving items with a k-item buffer.

    An arriving item is packed at once (if all its CDG predecessors are packed)
    or put in the buffer (if it holds fewer than k items); between arrivals any
    buffered item whose predecessors are packed may be packed.  True iff some
    sequence of such choices packs every item.  Independent of any greedy rule,
    so it checks that the greedy pack-as-soon-as-possible policy is optimal.

    Examples
    --------
    >>> g = CDG(("a", "b"), [("a", "b")])
    >>> brute_buffer_feasible(("b", "a"), g, 0), brute_buffer_feasible(("b", "a"), g, 1)
    (False, True)
    """
    if k < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {k}")
    order = tuple(order)
    parents = {v: frozenset(cdg.parents[v]) for v in cdg.items}

    @lru_cache(maxsize=None)
    def solvable(t: int, packed: frozenset[ItemId], held: frozenset[ItemId]) -> bool:
        if t == len(order) and not held:
            return True
        for h in held:
            if parents[h] <= packed and solvable(t, packed | {h}, held - {h}):
                return True
        if t < len(order):
            x = order[t]
            if parents[x] <= packed and solvable(t + 1, packed | {x}, held):
                return True
            if len(held) < k and solvable(t + 1, packed, held | {x}):
                return True
        return False

    return solvable(0, frozenset(), frozenset())


def uncovered_orders(items: Sequence[ItemId], cdgs: Sequence[CDG]) -> Iterator[tuple[ItemId, ...]]:
    """Every permutation of ``items`` compatible with none of ``cdgs``, in itertools order.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> list(uncovered_orders(items, [CDG(items, [("a", "b")]), CDG(items, [("b", "c")])]))
    [('c', 'b', 'a')]
    """
    for order in permutations(items):
        if not any(is_compatible(order, g) for g in cdgs):
            yield order


def brute_force_coverage(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
) -> tuple[ItemId, ...] | None:
    """One uncovered arrival order, or None when every order is covered.

    Parameters
    ----------
    items : sequence of str
    cdgs : sequence of CDG
    buffer : int
        With ``k > 0`` an order counts as covered when it is buffer-compatible
        (:func:`buffer_compatible`) with some CDG.
    classes : dict, optional
        Item id -> class.  Then a class string is covered iff *some* item order
        with that class sequence is (buffer-)compatible with some CDG; the
        answer is an uncovered class string, realised as the item order that
        takes the items of each class in their listed order.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g1, g2 = CDG(items, [("a", "b")]), CDG(items, [("b", "a"), ("c", "a")])
    >>> brute_force_coverage(items, [g1, g2])
    ('b', 'a', 'c')
    >>> brute_force_coverage(items, [g1, g2], buffer=1) is None
    True
    >>> brute_force_coverage(items, [g1, g2], classes={"a": "x", "b": "x", "c": "y"}) is None
    True
    """
    if buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer}")

    def accepted(order: tuple[ItemId, ...]) -> bool:
        if buffer:
            return any(buffer_compatible(order, g, buffer) for g in cdgs)
        return any(is_compatible(order, g) for g in cdgs)

    if classes is None:
        return next((o for o in permutations(items) if not accepted(o)), None)
    missing = [v for v in items if v not in classes]
    if missing:
        raise InputError(f"the class map misses item {missing[0]!r}")
    covered: dict[tuple[str, ...], bool] = {}
    first: dict[tuple[str, ...], tuple[ItemId, ...]] = {}
    for order in permutations(items):
        s = tuple(classes[v] for v in order)
        if s not in first:
            first[s] = order  # lexicographically first in item positions: each class in listed order
            covered[s] = False
        if not covered[s] and accepted(order):
            covered[s] = True
    return next((first[s] for s in first if not covered[s]), None)


def brute_min_prefix(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
) -> int | None:
    """Length of the shortest arrival prefix all of whose completions are uncovered; None if covered.

    Every permutation is tried: an arrival (with classes, a class string) is
    covered when some plan packs it (:func:`is_compatible`, or with a buffer
    :func:`brute_buffer_feasible`; with classes, some item order with that class
    sequence).  The answer is the shortest prefix of an uncovered arrival that
    no covered arrival shares.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> brute_min_prefix(items, [CDG(items, [("a", "b"), ("a", "c")]), CDG(items, [("b", "c")])])
    1
    >>> brute_min_prefix(items, [CDG(items, [("a", "b"), ("a", "c")])], buffer=1)
    2
    """
    names = dict(classes) if classes is not None else {v: v for v in items}

    def packs(order: tuple[ItemId, ...]) -> bool:
        if buffer:
            return any(brute_buffer_feasible(order, g, buffer) for g in cdgs)
        return any(is_compatible(order, g) for g in cdgs)

    covered: dict[tuple[str, ...], bool] = {}
    for order in permutations(items):
        s = tuple(names[v] for v in order)
        covered[s] = covered.get(s, False) or packs(order)
    alive = {s[:t] for s, ok in covered.items() if ok for t in range(len(s) + 1)}
    lengths = [next(t for t in range(len(s) + 1) if s[:t] not in alive) for s, ok in covered.items() if not ok]
    return min(lengths, default=None)


def brute_min_precedences(items: Sequence[ItemId], cdgs: Sequence[CDG]) -> int | None:
    """Fewest pairs in an acyclic must-precede set R all of whose linear extensions are uncovered.

    Every set of ordered pairs is tried, smallest first; a set's linear
    extensions are the permutations that put each pair's first item first (a
    bitmask over all permutations), it is acyclic iff it has one, and it is a
    counterexample iff none of them is compatible with a CDG.  None when
    covered; 0 when there are no CDGs.

    Examples
    --------
    >>> items = ("i1", "i2", "i3")
    >>> edges = [[("i3", "i2")], [("i1", "i3")], [("i1", "i2"), ("i3", "i1")], [("i1", "i2"), ("i3", "i2")]]
    >>> cdgs = [CDG(items, e) for e in edges]
    >>> brute_min_precedences(items, cdgs), brute_min_pairs(items, cdgs)
    (2, 3)
    """
    orders = list(permutations(items))
    covered = 0
    for k, order in enumerate(orders):
        if any(is_compatible(order, g) for g in cdgs):
            covered |= 1 << k
    everything = (1 << len(orders)) - 1
    if covered == everything:
        return None
    pairs = [(a, b) for a in items for b in items if a != b]
    extensions = {}
    for a, b in pairs:
        mask = 0
        for k, order in enumerate(orders):
            if order.index(a) < order.index(b):
                mask |= 1 << k
        extensions[a, b] = mask
    for size in range(len(items)):
        for chosen in combinations(pairs, size):
            mask = everything
            for p in chosen:
                mask &= extensions[p]
            if mask and not mask & covered:
                return size
    raise AssertionError("an uncovered order's chain of n - 1 pairs is always a counterexample")


def _acyclic(pairs: Sequence[Edge]) -> bool:
    succ: dict[ItemId, set[ItemId]] = {}
    for a, b in pairs:
        succ.setdefault(a, set()).add(b)
    # Repeatedly peel vertices with no incoming pair.
    nodes = set(succ) | {b for _, b in pairs}
    indeg = dict.fromkeys(nodes, 0)
    for a, b in set(pairs):
        indeg[b] += 1
    ready = [v for v in nodes if indeg[v] == 0]
    seen = 0
    while ready:
        v = ready.pop()
        seen += 1
        for w in succ.get(v, ()):
            indeg[w] -= 1
            if indeg[w] == 0:
                ready.append(w)
    return seen == len(nodes)


def brute_min_pairs(items: Sequence[ItemId], cdgs: Sequence[CDG]) -> int | None:
    """Fewest distinct pairs in an acyclic must-precede set R that reverses one edge of every CDG.

    The reference for ``--minimize reversed-edges``; :func:`brute_min_precedences`
    is the true minimum over all counterexample sets (never larger).

    R's pairs are reversed CDG edges (as listed in each CDG, not its closure).
    Every linear extension of such an R is uncovered, and one exists iff the
    CDGs do not cover the items.  None when covered; 0 when there are no CDGs.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g1, g2 = CDG(items, [("a", "c")]), CDG(items, [("b", "c")])
    >>> brute_min_pairs(items, [g1, g2]), brute_min_pairs(items, [g1, CDG(items, [("c", "a")])])
    (2, None)
    >>> brute_min_pairs(items, [CDG(items, [("a", "c")]), CDG(items, [("a", "c"), ("b", "c")])])
    1
    """
    candidates = sorted({(v, u) for g in cdgs for u, v in g.edges})
    edge_sets = [set(g.edges) for g in cdgs]
    for size in range(len(cdgs) + 1):
        for chosen in combinations(candidates, size):
            reversed_edges = {(b, a) for a, b in chosen}
            if all(es & reversed_edges for es in edge_sets) and _acyclic(chosen):
                return size
    return None
