"""Verify-CDG-Coverage, the paper's Alg. 1, with in-place CDG updates and an undo log.

The search assigns one vertex at a time.  Assigning ``v`` keeps the CDGs in
which ``v`` is a root (with ``v`` removed) and drops the others, which the
prefix already kills.  Two base cases end a branch:

1. some remaining vertex is a root in no remaining CDG: the prefix followed by
   it kills every CDG, a counterexample;
2. some remaining CDG has no edges: it accepts every completion, the branch is
   covered.

Vertices that are singletons in every remaining CDG are dropped (singleton
pruning), and the others are tried fewest-roots first: a vertex that is a root
in few CDGs leaves few CDGs to satisfy, so a counterexample, when one exists,
is met sooner.  On a covered instance every branch is explored anyway and the
order changes nothing.

The CDGs are held as integer-indexed lists (successors, in-degrees, degrees,
edge counts) and updated in place; each assignment records what it changed so
the parent can undo it after the child returns.  Per-vertex counters (in how
many live CDGs a vertex is a non-root, or has an edge) make both base cases and
the pruning one pass over the remaining vertices.  The recursion runs on an
explicit stack, so depth is bounded only by the number of items.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from anyorder.deadline import deadline_after, now
from anyorder.errors import InputError, TimeLimitReached
from anyorder.graphs import transitive_reduction
from anyorder.model import CDG, CoverageResult, ItemId
from anyorder.orders import counterexample_from_prefix

VERTEX_ORDERS = ("fewest-roots", "most-roots", "listed")
_CHECK_EVERY = 256
_MEMO_LIMIT = 2_000_000


class Memo:
    """Prefixes (item indices) known covered: every order that starts with one is covered.

    Adding CDGs keeps a covered prefix covered, so a session keeps these across
    rounds.  Prefixes learnt while temporary CDGs are present go to
    ``temporary`` and are forgotten with them (:meth:`forget_temporary`).
    """

    def __init__(self) -> None:
        self.kept: set[tuple[int, ...]] = set()
        self.temporary: set[tuple[int, ...]] = set()
        self.learning_temporary = False

    def covers(self, prefix: Sequence[int]) -> bool:
        key = tuple(prefix)
        return key in self.kept or key in self.temporary

    def learn(self, prefix: Sequence[int]) -> None:
        target = self.temporary if self.learning_temporary else self.kept
        if len(target) < _MEMO_LIMIT:
            target.add(tuple(prefix))

    def forget_temporary(self) -> None:
        self.temporary.clear()


class _Search:
    """The mutable state of one Alg. 1 run (all items and graphs as integers)."""

    def __init__(self, items: Sequence[ItemId], cdgs: Sequence[CDG]) -> None:
        self.index = {v: i for i, v in enumerate(items)}
        n = len(items)
        self.n = n
        self.succ: list[list[Sequence[int]]] = []
        self.indeg: list[list[int]] = []
        self.deg: list[list[int]] = []
        self.touched: list[list[int]] = []
        self.edge_count: list[int] = []
        self.incident: list[list[int]] = [[] for _ in range(n)]
        self.live: list[bool] = []
        self.live_count = 0
        self.empty_live = 0
        # nonroot[x]: live CDGs in which x has a predecessor; linked[x]: live CDGs in which x has an edge.
        self.nonroot = [0] * n
        self.linked = [0] * n
        self.present = [True] * n
        for cdg in cdgs:
            self.add(cdg)

    def add(self, cdg: CDG) -> None:
        """Append one CDG, live (only between searches: every vertex present, every CDG live)."""
        index, n, g = self.index, self.n, len(self.succ)
        for w in cdg.items:
            if w not in index:
                raise InputError(f"unknown item {w!r} in CDG {g}")
        edges = transitive_reduction(n, [(index[u], index[v]) for u, v in cdg.edges])
        succ: list = [()] * n  # one shared empty tuple for the many vertices without successors
        indeg = [0] * n
        deg = [0] * n
        for iu, iv in edges:
            if not succ[iu]:
                succ[iu] = []
            succ[iu].append(iv)
            indeg[iv] += 1
            deg[iu] += 1
            deg[iv] += 1
        touched = [x for x in range(n) if deg[x]]
        for x in touched:
            self.incident[x].append(g)
            if indeg[x]:
                self.nonroot[x] += 1
            self.linked[x] += 1
        self.succ.append(succ)
        self.indeg.append(indeg)
        self.deg.append(deg)
        self.touched.append(touched)
        self.edge_count.append(len(edges))
        self.live.append(True)
        self.live_count += 1
        self.empty_live += not edges

    def pop(self) -> None:
        """Remove the last CDG (only between searches)."""
        indeg = self.indeg.pop()
        for x in self.touched.pop():
            self.incident[x].pop()
            if indeg[x]:
                self.nonroot[x] -= 1
            self.linked[x] -= 1
        self.succ.pop()
        self.deg.pop()
        self.empty_live -= not self.edge_count.pop()
        self.live.pop()
        self.live_count -= 1

    # assign/undo are the hot path: the per-graph updates are written inline.

    def assign(self, v: int) -> tuple[int, list[int], list[int]]:
        """Keep the live CDGs where ``v`` is a root (minus ``v``), drop the rest; return the undo record."""
        live, indeg_of, deg_of = self.live, self.indeg, self.deg
        nonroot, linked, edge_count = self.nonroot, self.linked, self.edge_count
        kept: list[int] = []
        dropped: list[int] = []
        for g in self.incident[v]:
            if live[g]:
                if indeg_of[g][v]:
                    dropped.append(g)
                else:
                    kept.append(g)
        for g in dropped:
            # The prefix kills g: it stops counting towards any vertex.
            live[g] = False
            indeg, deg = indeg_of[g], deg_of[g]
            for x in self.touched[g]:
                if indeg[x]:
                    nonroot[x] -= 1
                if deg[x]:
                    linked[x] -= 1
        for g in kept:
            indeg, deg = indeg_of[g], deg_of[g]
            out = self.succ[g][v]
            for w in out:
                indeg[w] -= 1
                if not indeg[w]:
                    nonroot[w] -= 1
                deg[w] -= 1
                if not deg[w]:
                    linked[w] -= 1
            deg[v] = 0
            linked[v] -= 1
            edge_count[g] -= len(out)
            if not edge_count[g]:
                self.empty_live += 1
        self.live_count -= len(dropped)
        self.present[v] = False
        return v, kept, dropped

    def undo(self, record: tuple[int, list[int], list[int]]) -> None:
        """Reverse :meth:`assign` exactly."""
        v, kept, dropped = record
        live, indeg_of, deg_of = self.live, self.indeg, self.deg
        nonroot, linked, edge_count = self.nonroot, self.linked, self.edge_count
        self.present[v] = True
        self.live_count += len(dropped)
        for g in kept:
            indeg, deg = indeg_of[g], deg_of[g]
            out = self.succ[g][v]
            if not edge_count[g]:
                self.empty_live -= 1
            edge_count[g] += len(out)
            deg[v] = len(out)
            linked[v] += 1
            for w in out:
                if not indeg[w]:
                    nonroot[w] += 1
                indeg[w] += 1
                if not deg[w]:
                    linked[w] += 1
                deg[w] += 1
        for g in dropped:
            live[g] = True
            indeg, deg = indeg_of[g], deg_of[g]
            for x in self.touched[g]:
                if indeg[x]:
                    nonroot[x] += 1
                if deg[x]:
                    linked[x] += 1


def verify_recursive(
    items: tuple[ItemId, ...],
    cdgs: tuple[CDG, ...],
    *,
    time_limit: float | None = None,
    vertex_order: str = "fewest-roots",
) -> CoverageResult:
    """Decide coverage with Verify-CDG-Coverage (Alg. 1).

    Parameters
    ----------
    items : tuple of str
        The item ids (at least one).
    cdgs : tuple of CDG
        The dependency graphs; an empty tuple covers nothing.
    time_limit : float, optional
        Seconds; checked every few hundred calls.
    vertex_order : {"fewest-roots", "most-roots", "listed"}
        The order in which a call tries its vertices: by the number of live CDGs
        in which each is a root, ascending (the default) or descending, or in
        item order.  Ties keep item order.

    Returns
    -------
    CoverageResult
        Engine ``"recursive"``; the counterexample is built from the prefix the
        search stops at.  ``stats``: ``calls`` (recursive calls), ``max_depth``
        (most vertices assigned at any call; the first call has depth 0),
        ``pruned_singletons`` (singleton removals over all calls), ``seconds``.

    Raises
    ------
    TimeLimitReached
        When ``time_limit`` passes before an answer (partial stats attached).
    InputError
        On an empty item list, an unknown item or an unknown ``vertex_order``.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g1 = CDG(items, [("a", "b"), ("a", "c")])
    >>> g2 = CDG(items, [("b", "c")])
    >>> r = verify_recursive(items, (g1, g2))
    >>> r.covered, r.counterexample.prefix
    (False, ('c',))
    >>> verify_recursive(items, (g1, CDG(items, [("b", "a"), ("c", "a")]))).covered
    False
    >>> verify_recursive(("a", "b"), (CDG(("a", "b"), [("a", "b")]), CDG(("a", "b"), [("b", "a")]))).covered
    True
    """
    if not items:
        raise InputError("the item list is empty")
    if vertex_order not in VERTEX_ORDERS:
        raise InputError(f"unknown vertex order {vertex_order!r} (choose from {', '.join(VERTEX_ORDERS)})")
    start = time.perf_counter()
    deadline = deadline_after(time_limit)
    search = _Search(items, cdgs)
    stats = {"calls": 0, "max_depth": 0, "pruned_singletons": 0}
    prefix = _run(search, stats, deadline, time_limit, vertex_order)
    stats["seconds"] = round(time.perf_counter() - start, 6)
    if prefix is None:
        return CoverageResult(True, None, "recursive", stats)
    cx = counterexample_from_prefix(items, cdgs, [items[i] for i in prefix])
    return CoverageResult(False, cx, "recursive", stats)


def _run(
    search: _Search,
    stats: dict[str, int],
    deadline: float | None,
    time_limit: float | None,
    vertex_order: str,
    memo: Memo | None = None,
) -> list[int] | None:
    """The search loop; returns the killing prefix (item indices) or None when covered.

    The search is left as it was found (every assignment undone) however the
    loop ends, so a session can add CDGs to it afterwards.
    """
    frames: list[list] = []
    try:
        return _search_loop(search, stats, deadline, time_limit, vertex_order, memo, frames)
    finally:
        for frame in reversed(frames):
            if frame[3] is not None:
                search.undo(frame[3])
            for x in frame[2]:
                search.present[x] = True


def _search_loop(
    search: _Search,
    stats: dict[str, int],
    deadline: float | None,
    time_limit: float | None,
    vertex_order: str,
    memo: Memo | None,
    frames: list[list],
) -> list[int] | None:
    n = search.n
    present, nonroot, linked = search.present, search.nonroot, search.linked
    listed = vertex_order == "listed"
    descending = vertex_order == "most-roots"
    prefix: list[int] = []
    # A frame: [candidates, next position, pruned singletons, undo record of the running child].
    calls = max_depth = pruned_total = 0
    entering = True
    while True:
        if entering:
            calls += 1
            if len(prefix) > max_depth:
                max_depth = len(prefix)
            if deadline is not None and calls % _CHECK_EVERY == 0 and now() > deadline:
                stats.update(calls=calls, max_depth=max_depth, pruned_singletons=pruned_total)
                raise TimeLimitReached(time_limit, stats)  # type: ignore[arg-type]
            if memo is not None and memo.covers(prefix):
                stats["memo_hits"] = stats.get("memo_hits", 0) + 1
                entering = False
                continue
            live = search.live_count
            remaining = [x for x in range(n) if present[x]]
            # Base case 1: a vertex that is a root in no live CDG.
            for x in remaining:
                if nonroot[x] == live:
                    stats.update(calls=calls, max_depth=max_depth, pruned_singletons=pruned_total)
                    prefix.append(x)
                    return prefix
            # Base case 2: a live CDG with no edges left.
            if search.empty_live:
                entering = False
                continue
            pruned = [x for x in remaining if not linked[x]]
            if pruned:
                for x in pruned:
                    present[x] = False
                pruned_total += len(pruned)
                candidates = [x for x in remaining if linked[x]]
            else:
                candidates = remaining
            if not listed:
                # Most non-root CDGs = fewest root CDGs.  Python's sort stays stable
                # with reverse=True, so ties keep item order either way.
                candidates.sort(key=nonroot.__getitem__, reverse=not descending)
            frames.append([candidates, 0, pruned, None])
        # Continue the top frame: undo the child that just returned covered, try the next vertex.
        if not frames:
            stats.update(calls=calls, max_depth=max_depth, pruned_singletons=pruned_total)
            return None
        frame = frames[-1]
        if frame[3] is not None:
            search.undo(frame[3])
            frame[3] = None
            prefix.pop()
        candidates, pos = frame[0], frame[1]
        if pos < len(candidates):
            v = candidates[pos]
            frame[1] = pos + 1
            frame[3] = search.assign(v)
            prefix.append(v)
            entering = True
        else:
            for x in frame[2]:
                present[x] = True
            frames.pop()
            if memo is not None:
                memo.learn(prefix)
            entering = False
