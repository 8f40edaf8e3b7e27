"""Arrival orders against CDGs: dead prefixes, counterexamples and their validation.

Pure combinatorics shared by every engine; no solver code.  A prefix *kills* a
CDG when no completion of it is compatible: some edge ``(u, v)`` has ``v`` in
the prefix without ``u`` before it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from anyorder.errors import AnyorderError
from anyorder.graphs import find_cycle
from anyorder.model import CDG, Counterexample, Edge, ItemId


class InvalidCounterexample(AnyorderError):
    """An engine produced a witness that does not hold (a bug, never bad input)."""


def positions(order: Sequence[ItemId]) -> dict[ItemId, int]:
    """Item -> index in ``order`` (computed once per order, shared by every CDG it is checked against).

    Examples
    --------
    >>> positions(["b", "a"])
    {'b': 0, 'a': 1}
    """
    return {v: i for i, v in enumerate(order)}


def dead_position(cdg: CDG, order: Sequence[ItemId], pos: dict[ItemId, int] | None = None) -> int | None:
    """Length of the shortest prefix of ``order`` that kills ``cdg``; None if compatible.

    ``order`` may itself be a prefix: items missing from it count as "later".
    ``pos`` is ``positions(order)`` when the caller already has it: the cost is
    then proportional to the CDG's edges only.

    Examples
    --------
    >>> g = CDG(("a", "b", "c"), [("a", "c")])
    >>> dead_position(g, ["b", "c", "a"]), dead_position(g, ["a", "c", "b"])
    (2, None)
    """
    if pos is None:
        pos = positions(order)
    best: int | None = None
    for u, v in cdg.edges:
        pv = pos.get(v)
        if pv is None:
            continue
        pu = pos.get(u)
        if pu is None or pu > pv:
            if best is None or pv + 1 < best:
                best = pv + 1
    return best


def prefix_kills_all(cdgs: Iterable[CDG], prefix: Sequence[ItemId]) -> bool:
    """True iff every completion of ``prefix`` is compatible with none of ``cdgs``."""
    return all(dead_position(g, prefix) is not None for g in cdgs)


def shortest_dead_prefix(cdgs: Sequence[CDG], order: Sequence[ItemId]) -> tuple[ItemId, ...]:
    """The shortest prefix of an uncovered ``order`` all of whose completions are uncovered.

    Raises
    ------
    InvalidCounterexample
        If some CDG is compatible with ``order``.
    """
    length = 0
    pos = positions(order)
    for i, g in enumerate(cdgs):
        t = dead_position(g, order, pos)
        if t is None:
            raise InvalidCounterexample(f"order is compatible with CDG {i}")
        length = max(length, t)
    return tuple(order[:length])


def precedences_for_prefix(cdgs: Sequence[CDG], prefix: Sequence[ItemId]) -> tuple[Edge, ...]:
    """A must-precede set R read off a killing prefix: one reversed edge per CDG.

    For each CDG the violated edge ``(u, v)`` whose head ``v`` comes earliest in
    the prefix gives the pair ``(v, u)``.  Pairs are deduplicated, in first-seen order.
    """
    pos = {v: i for i, v in enumerate(prefix)}
    big = len(prefix)
    out: dict[Edge, None] = {}
    for i, g in enumerate(cdgs):
        best: Edge | None = None
        best_pos = big
        for u, v in g.edges:
            pv = pos.get(v)
            if pv is None:
                continue
            if pos.get(u, big) > pv and pv < best_pos:
                best, best_pos = (v, u), pv
        if best is None:
            raise InvalidCounterexample(f"prefix does not kill CDG {i}")
        out[best] = None
    return tuple(out)


def complete_prefix(items: Sequence[ItemId], prefix: Sequence[ItemId]) -> tuple[ItemId, ...]:
    """The prefix followed by the remaining items in their listed order."""
    placed = set(prefix)
    return tuple(prefix) + tuple(v for v in items if v not in placed)


def counterexample_from_prefix(
    items: Sequence[ItemId], cdgs: Sequence[CDG], prefix: Sequence[ItemId]
) -> Counterexample:
    """Build the full witness (order, shortest prefix, R) from a killing prefix.

    Examples
    --------
    >>> items = ("a", "b")
    >>> cdgs = [CDG(items, [("a", "b")])]
    >>> counterexample_from_prefix(items, cdgs, ["b"]).precedences
    (('b', 'a'),)
    """
    order = complete_prefix(items, prefix)
    short = shortest_dead_prefix(cdgs, order)
    return Counterexample(order, short, precedences_for_prefix(cdgs, short))


def counterexample_from_order(
    items: Sequence[ItemId], cdgs: Sequence[CDG], order: Sequence[ItemId]
) -> Counterexample:
    """Build the full witness from one uncovered full order."""
    short = shortest_dead_prefix(cdgs, order)
    return Counterexample(tuple(order), short, precedences_for_prefix(cdgs, short))


def validate_counterexample(items: Sequence[ItemId], cdgs: Sequence[CDG], cx: Counterexample) -> None:
    """Check a plain (unbuffered, classless) counterexample exactly.

    * ``order`` is a permutation of ``items`` compatible with no CDG;
    * ``prefix`` is a prefix of ``order`` that kills every CDG;
    * ``precedences`` (R) is acyclic, ``order`` extends it, and for every CDG
      ``R + G`` is cyclic, so every linear extension of R violates every CDG.

    Raises
    ------
    InvalidCounterexample
        Naming the first property that fails.
    """
    if sorted(cx.order) != sorted(items) or len(set(cx.order)) != len(items):
        raise InvalidCounterexample("order is not a permutation of the items")
    if tuple(cx.order[: len(cx.prefix)]) != tuple(cx.prefix):
        raise InvalidCounterexample("prefix is not a prefix of the order")
    pos = positions(cx.order)
    prefix_pos = {v: i for v, i in pos.items() if i < len(cx.prefix)}
    for i, g in enumerate(cdgs):
        if all(pos[u] < pos[v] for u, v in g.edges):
            raise InvalidCounterexample(f"order is compatible with CDG {i}")
        if dead_position(g, cx.prefix, prefix_pos) is None:
            raise InvalidCounterexample(f"prefix has a completion compatible with CDG {i}")
    if not cx.precedences:
        if cdgs:
            raise InvalidCounterexample("empty precedence set")
        return
    known = set(items)
    for a, b in cx.precedences:
        if a not in known or b not in known or a == b:
            raise InvalidCounterexample(f"bad precedence pair {(a, b)!r}")
    if find_cycle(items, cx.precedences):
        raise InvalidCounterexample("precedence set is cyclic")
    if any(pos[a] > pos[b] for a, b in cx.precedences):
        raise InvalidCounterexample("order does not extend the precedence set")
    reach = _reach_masks(cx.order, cx.precedences)
    index = positions(cx.order)
    for i, g in enumerate(cdgs):
        if any(reach[v] >> index[u] & 1 for u, v in g.edges):
            continue  # an edge (u, v) with v ->R u: a cycle with one edge of G, the usual case
        touched = {v for e in g.edges for v in e}
        if len(touched) ** 2 <= len(cx.precedences) + len(g.edges):
            # R's paths between G's items, as closure edges: R + G is cyclic iff G + these is.
            edges = list(g.edges) + [(a, b) for a in touched for b in touched if reach[a] >> index[b] & 1]
            cyclic = find_cycle(list(touched), edges) is not None
        else:
            edges = list(cx.precedences) + list(g.edges)
            cyclic = find_cycle(list({v: None for e in edges for v in e}), edges) is not None
        if not cyclic:
            raise InvalidCounterexample(f"some linear extension of R is compatible with CDG {i}")


def _reach_masks(order: Sequence[ItemId], precedences: Sequence[Edge]) -> dict[ItemId, int]:
    """Item -> bitmask (bit = position in ``order``) of the items it reaches along ``precedences``.

    ``order`` must extend the precedences, so its reverse is a topological order.
    """
    index = positions(order)
    succ: dict[ItemId, list[ItemId]] = {}
    for a, b in precedences:
        succ.setdefault(a, []).append(b)
    reach: dict[ItemId, int] = {}
    for v in reversed(order):
        mask = 0
        for w in succ.get(v, ()):
            mask |= reach[w] | 1 << index[w]
        reach[v] = mask
    return reach


def chain(order: Sequence[ItemId]) -> tuple[Edge, ...]:
    """Must-precede pairs of a sequence: each item before the next.

    Examples
    --------
    >>> chain(["a", "b", "c"])
    (('a', 'b'), ('b', 'c'))
    """
    return tuple(zip(order, order[1:]))


def prefix_cover(items: Sequence[ItemId], prefix: Sequence[ItemId]) -> CDG:
    """A virtual CDG compatible with exactly the orders that start with ``prefix``.

    Examples
    --------
    >>> g = prefix_cover(["a", "b", "c"], ["b"])
    >>> g.is_compatible(["b", "c", "a"]), g.is_compatible(["a", "b", "c"])
    (True, False)
    """
    rest = [v for v in items if v not in set(prefix)]
    edges = list(chain(prefix))
    if prefix:
        edges += [(prefix[-1], v) for v in rest]
    return CDG(items, edges)
