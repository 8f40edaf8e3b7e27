"""Directed and undirected graph algorithms, each written once.

The package's graphs are small (tens of items) but some questions are asked in
hot loops: every CDG checks itself for a cycle when built, the lazy encoding
looks for a short cycle in every model, the equilibrium checks split every pile
into touching groups.  Those stay as adjacency lists and integer bitsets; a
linear extension is Kahn's algorithm with a heap of the free vertices' positions.

A cycle is an algorithmic result here, :class:`CycleError`; whoever reads user
input turns it into an :class:`~anyorder.errors.InputError`.
"""

from __future__ import annotations

import heapq
from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import TypeVar

V = TypeVar("V", bound=Hashable)


class CycleError(ValueError):
    """The edges contain a directed cycle (``cycle`` lists it, first vertex repeated at the end).

    Examples
    --------
    >>> str(CycleError(["a", "b", "a"]))
    'cycle a -> b -> a'
    """

    def __init__(self, cycle: Sequence[Hashable]) -> None:
        self.cycle = list(cycle)
        super().__init__("cycle " + " -> ".join(map(str, self.cycle)))


def _find_cycle(vertices: Sequence[V], succ: Mapping[V, Iterable[V]]) -> list[V] | None:
    """One directed cycle ``[a, b, ..., a]`` or ``None`` (iterative DFS)."""
    colour = {v: 0 for v in vertices}  # 0 new, 1 on stack, 2 done
    parent: dict[V, V] = {}
    for start in vertices:
        if colour[start]:
            continue
        stack = [(start, iter(succ.get(start, ())))]
        colour[start] = 1
        while stack:
            node, it = stack[-1]
            for nxt in it:
                if colour[nxt] == 0:
                    colour[nxt] = 1
                    parent[nxt] = node
                    stack.append((nxt, iter(succ.get(nxt, ()))))
                    break
                if colour[nxt] == 1:
                    cycle = [nxt]
                    cur = node
                    while cur != nxt:
                        cycle.append(cur)
                        cur = parent[cur]
                    cycle.append(nxt)
                    cycle.reverse()
                    return cycle
            else:
                colour[node] = 2
                stack.pop()
    return None


def successors(edges: Iterable[tuple[V, V]]) -> dict[V, list[V]]:
    """Adjacency lists of an edge list (only vertices with an out-edge appear).

    Examples
    --------
    >>> successors([("a", "b"), ("a", "c")])
    {'a': ['b', 'c']}
    """
    succ: dict[V, list[V]] = {}
    for u, v in edges:
        succ.setdefault(u, []).append(v)
    return succ


def find_cycle(vertices: Sequence[V], edges: Iterable[tuple[V, V]]) -> list[V] | None:
    """One directed cycle ``[a, b, ..., a]`` of ``edges`` over ``vertices``, or ``None`` if acyclic.

    Examples
    --------
    >>> find_cycle(["a", "b", "c"], [("a", "b"), ("b", "a")])
    ['a', 'b', 'a']
    >>> find_cycle(["a", "b"], [("a", "b")]) is None
    True
    """
    return _find_cycle(list(vertices), successors(edges))


def find_cycle_in(vertices: Sequence[V], succ: Mapping[V, Iterable[V]]) -> list[V] | None:
    """:func:`find_cycle` for a graph already given as adjacency lists."""
    return _find_cycle(list(vertices), succ)


def topological_order(vertices: Sequence[V], edges: Iterable[tuple[V, V]]) -> list[V]:
    """A linear extension of ``edges`` over ``vertices``, stable in the given vertex order.

    Among the vertices free to come next, the earliest listed comes first.

    Raises
    ------
    CycleError
        If the edges contain a cycle.

    Examples
    --------
    >>> topological_order(["c", "b", "a"], [("a", "b")])
    ['c', 'a', 'b']
    >>> topological_order(["a", "b"], [("a", "b"), ("b", "a")])
    Traceback (most recent call last):
    anyorder.graphs.CycleError: cycle a -> b -> a
    """
    vertices = list(vertices)
    edges = list(dict.fromkeys(edges))
    index = {v: i for i, v in enumerate(vertices)}
    succ: list[list[int]] = [[] for _ in vertices]
    indegree = [0] * len(vertices)
    for u, v in edges:
        succ[index[u]].append(index[v])
        indegree[index[v]] += 1
    ready = [i for i, d in enumerate(indegree) if not d]  # ascending: already a heap
    out: list[V] = []
    while ready:
        i = heapq.heappop(ready)
        out.append(vertices[i])
        for j in succ[i]:
            indegree[j] -= 1
            if not indegree[j]:
                heapq.heappush(ready, j)
    if len(out) < len(vertices):
        raise CycleError(find_cycle(vertices, edges) or [])
    return out


def shortest_cycle(vertices: Sequence[V], succ: Mapping[V, Iterable[V]]) -> list[V] | None:
    """A short directed cycle ``[a, b, ...]`` (no repeated end), or None when there is none.

    Breadth-first search from each vertex in turn finds the shortest cycle
    through it; the search stops at the first triangle (or 2-cycle).

    Examples
    --------
    >>> shortest_cycle("abc", {"a": ["b"], "b": ["c", "a"], "c": ["a"]})
    ['a', 'b']
    >>> shortest_cycle("ab", {"a": ["b"], "b": []}) is None
    True
    """
    if _find_cycle(list(vertices), succ) is None:
        return None
    best: list[V] | None = None
    for start in vertices:
        parent: dict[V, V] = {}
        frontier = [start]
        seen = {start}
        found = False
        while frontier and not found:
            nxt = []
            for a in frontier:
                for b in succ[a]:
                    if b == start:
                        cycle = [a]
                        while cycle[-1] != start:
                            cycle.append(parent[cycle[-1]])
                        cycle.reverse()
                        if best is None or len(cycle) < len(best):
                            best = cycle
                        found = True
                        break
                    if b not in seen:
                        seen.add(b)
                        parent[b] = a
                        nxt.append(b)
                if found:
                    break
            frontier = nxt
        if best is not None and len(best) <= 3:
            break
    return best


def transitive_reduction(n: int, edges: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
    """The edges of a DAG on ``0 .. n-1`` not implied by others (ancestor sets as integer bitmasks).

    Edge ``(u, v)`` is implied iff u is an ancestor of some parent of v.  The
    edges kept come in the order their heads are finished by a topological sweep.

    Examples
    --------
    >>> sorted(transitive_reduction(3, [(0, 1), (1, 2), (0, 2)]))
    [(0, 1), (1, 2)]
    """
    parents: list[list[int]] = [[] for _ in range(n)]
    children: list[list[int]] = [[] for _ in range(n)]
    for u, v in edges:
        parents[v].append(u)
        children[u].append(v)
    waiting = [len(p) for p in parents]
    ready = [x for x in range(n) if not waiting[x]]
    ancestors = [0] * n
    kept: list[tuple[int, int]] = []
    while ready:
        v = ready.pop()
        implied = 0
        for p in parents[v]:
            implied |= ancestors[p]
        ancestors[v] = implied
        for u in parents[v]:
            ancestors[v] |= 1 << u
            if not (implied >> u) & 1:
                kept.append((u, v))
        for w in children[v]:
            waiting[w] -= 1
            if not waiting[w]:
                ready.append(w)
    return kept


def connected_components(vertices: Iterable[V], neighbours: Mapping[V, Iterable[V]]) -> list[frozenset[V]]:
    """The connected groups of ``vertices`` in the undirected graph ``neighbours`` restricted to them.

    Examples
    --------
    >>> links = {"a": ["b"], "b": ["a"], "c": []}
    >>> sorted(sorted(g) for g in connected_components(["a", "b", "c"], links))
    [['a', 'b'], ['c']]
    """
    left = set(vertices)
    groups: list[frozenset[V]] = []
    while left:
        stack = [left.pop()]
        group = set(stack)
        while stack:
            for w in neighbours.get(stack.pop(), ()):
                if w in left:
                    left.discard(w)
                    group.add(w)
                    stack.append(w)
        groups.append(frozenset(group))
    return groups
