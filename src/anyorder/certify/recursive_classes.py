"""Coverage with classes of identical items (Alg. 5), with or without a k-item buffer.

Arrivals are classes, not items: the ``t``-th arrival of class c may be matched
to any unarrived item of class c.  A search node is a multiset of remaining
class counts together with the *set* of plan-states still reachable, a
plan-state being ``(plan, packed, buffer)`` bitmasks (with ``k = 0`` the buffer
stays empty and ``packed`` is a down-set of the plan's CDG).  One call:

1. cleans every buffer (only with ``k > 0``; states are kept cleaned);
2. fails if some class with items left has no child state (Alg. 5 line 1, with
   the buffered item as a second way to survive, as in Alg. 7);
3. succeeds if some state's non-roots plus buffer fit in k slots (Alg. 5 line 2
   for ``k = 0``: its remaining graph has no edges);
4. removes a class c from consideration while *every* unarrived item of class c
   is a singleton in *every* state (Alg. 5 lines 3-6, made exact: removing
   one singleton of class c per state when the class also has non-singleton
   items is unsound; the counterexample is in ``docs/encodings-variants.md``);
5. branches on the class of the next arrival (lines 7-18): the child holds,
   for every state and every unarrived item v of that class, the state with v
   packed (v a root) or buffered (room left).

Covered nodes are memoised on ``(class counts, frozenset of plan-states)``, so
repeated states are not re-explored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from anyorder.certify.recursive_buffer import PlanState, clean_buffer
from anyorder.compat import BitGraph, bits
from anyorder.deadline import deadline_after, now
from anyorder.errors import TimeLimitReached
from anyorder.model import CDG, ItemId

_MEMO_LIMIT = 2_000_000


class ClassMachine:
    """The plan-state transitions of the class (and class + buffer) search.

    Parameters
    ----------
    items : sequence of str
        The item ids; bit ``i`` is ``items[i]``.
    cdgs : sequence of CDG
        One per plan.
    classes : dict of str to str
        Item id -> class name (validated by the caller).
    k : int
        Buffer capacity.

    Examples
    --------
    >>> items = ("m1", "m2", "b")
    >>> mach = ClassMachine(items, [CDG(items, [("m1", "b")])], {"m1": "mug", "m2": "mug", "b": "box"}, 0)
    >>> mach.class_names, mach.start_counts()
    (('mug', 'box'), (2, 1))
    >>> sorted(mach.step((0, 0, 0), 0))  # a mug arrives: it is m1 or m2
    [(0, 1, 0), (0, 2, 0)]
    """

    def __init__(self, items: Sequence[ItemId], cdgs: Sequence[CDG], classes: Mapping[ItemId, str], k: int) -> None:
        self.items = tuple(items)
        self.graphs = [BitGraph.of(g, self.items) for g in cdgs]  # a list: sessions add plans
        self.k = k
        names: dict[str, int] = {}
        for v in self.items:
            names.setdefault(classes[v], len(names))
        self.class_names = tuple(names)
        self.class_of = tuple(names[classes[v]] for v in self.items)
        masks = [0] * len(names)
        for i, c in enumerate(self.class_of):
            masks[c] |= 1 << i
        self.class_masks = tuple(masks)
        self.full = (1 << len(self.items)) - 1

    def start_counts(self) -> tuple[int, ...]:
        """How many items each class has."""
        return tuple(m.bit_count() for m in self.class_masks)

    def start_states(self) -> list[PlanState]:
        """Every plan with nothing arrived."""
        return [(i, 0, 0) for i in range(len(self.graphs))]

    def clean(self, state: PlanState) -> PlanState:
        """The state with its buffer cleaned."""
        i, packed, buffer = state
        if not buffer:
            return state
        packed, buffer = clean_buffer(self.graphs[i], packed, buffer)
        return (i, packed, buffer)

    def step(self, state: PlanState, c: int) -> list[PlanState]:
        """The cleaned states after one arrival of class ``c`` (every choice of item)."""
        i, packed, buffer = state
        g = self.graphs[i]
        out = []
        room = buffer.bit_count() < self.k
        for v in bits(self.class_masks[c] & ~(packed | buffer)):
            bit = 1 << v
            if not g.ancestors[v] & ~packed:
                out.append(self.clean((i, packed | bit, buffer)))
            elif room:
                out.append((i, packed, buffer | bit))
        return out

    def succeeds(self, state: PlanState) -> bool:
        """True iff every completion is buffer-compatible with this (cleaned) state.

        The items that can ever wait again are the buffered ones and the
        unarrived items with an unpacked ancestor; if they fit in k slots no
        arrival order can overflow (for ``k = 0``: no edges remain).
        """
        i, packed, buffer = state
        g = self.graphs[i]
        waiting = buffer.bit_count()
        for u in bits(self.full & ~(packed | buffer)):
            if g.ancestors[u] & ~packed:
                waiting += 1
                if waiting > self.k:
                    return False
        return waiting <= self.k

    def free_class_item(self, state: PlanState, c: int) -> int | None:
        """The lowest unarrived class-``c`` item if all of them are singletons, else None.

        A singleton has no unpacked ancestor and no unpacked descendant in the
        state's remaining graph.
        """
        i, packed, buffer = state
        g = self.graphs[i]
        unpacked = ~packed
        rest = bits(self.class_masks[c] & ~(packed | buffer))
        if not rest:
            return None
        if all(not (g.ancestors[v] | g.descendants[v]) & unpacked for v in rest):
            return rest[0]
        return None

    def add(self, cdg: CDG) -> None:
        """Append one plan (numbered after the others)."""
        self.graphs.append(BitGraph.of(cdg, self.items))

    def covering_prefix(self, string: Sequence[int], plan: int) -> int | None:
        """Shortest t such that the plan covers every string starting with ``string[:t]``.

        The states reachable after ``t`` arrivals are tracked; the first ``t`` at
        which one of them :meth:`succeeds` is returned, None if the plan cannot
        realise the string at all.

        Examples
        --------
        >>> items = ("m1", "m2", "b")
        >>> mach = ClassMachine(items, [CDG(items, [("m1", "b")])], {"m1": "mug", "m2": "mug", "b": "box"}, 0)
        >>> mach.covering_prefix((0, 1, 0), 0), mach.covering_prefix((1, 0, 0), 0)
        (1, None)
        """
        covered, t = self.trace(string, plan)
        return t if covered else None

    def trace(self, string: Sequence[int], plan: int, limit: int | None = None) -> tuple[bool, int | None]:
        """Follow the plan along ``string``: ``(True, t)`` at the first t where it covers every completion,
        ``(False, t)`` when no assignment survives ``t`` arrivals (the string's failure time for that plan),
        ``(False, None)`` when neither happens before ``limit`` arrivals.

        Examples
        --------
        >>> items = ("m1", "m2", "b")
        >>> mach = ClassMachine(items, [CDG(items, [("m1", "b")])], {"m1": "mug", "m2": "mug", "b": "box"}, 0)
        >>> mach.trace((0, 1, 0), 0), mach.trace((1, 0, 0), 0), mach.trace((0, 1, 0), 0, limit=1)
        ((True, 1), (False, 1), (False, None))
        """
        states = {(plan, 0, 0)}
        end = len(string) if limit is None else min(limit, len(string) + 1)
        for t in range(len(string) + 1):
            if t >= end and limit is not None:
                return False, None
            if any(self.succeeds(s) for s in states):
                return True, t
            if t == len(string):
                return False, None
            states = {nxt for s in states for nxt in self.step(s, string[t])}
            if not states:
                return False, t + 1
        return False, None


class _ClassSearch:
    def __init__(self, machine: ClassMachine, time_limit: float | None) -> None:
        self.m = machine
        self.deadline = deadline_after(time_limit)
        self.time_limit = time_limit
        self.calls = 0
        self.memo_hits = 0
        self.covered: set[tuple[tuple[int, ...], frozenset[PlanState]]] = set()

    def stats(self) -> dict[str, int]:
        return {"calls": self.calls, "memo_hits": self.memo_hits, "memo_states": len(self.covered)}

    def search(self, counts: tuple[int, ...], states: frozenset[PlanState]) -> list[int] | None:
        """A killing class prefix (class indices) from this node, or None if covered."""
        self.calls += 1
        if self.deadline is not None and self.calls % 512 == 0 and now() > self.deadline:
            raise TimeLimitReached(self.time_limit or 0.0, self.stats())
        m = self.m
        # step 4 first when it applies: it only shrinks the node and keeps its answer
        counts_l = list(counts)
        current = set(states)
        removed = True
        while removed and current:
            removed = False
            for c, left in enumerate(counts_l):
                if not left:
                    continue
                picks = [m.free_class_item(s, c) for s in current]
                if all(p is not None for p in picks):
                    counts_l[c] = 0
                    bulk = {}
                    for s in current:
                        i, packed, buffer = s
                        bulk[s] = (i, packed | (m.class_masks[c] & ~(packed | buffer)), buffer)
                    current = {bulk[s] for s in current}
                    removed = True
        counts = tuple(counts_l)
        if not any(counts):
            return None
        key = (counts, frozenset(current))
        if key in self.covered:
            self.memo_hits += 1
            return None
        # a succeeding state leaves every class a child, so testing it first is safe
        if any(m.succeeds(s) for s in current):
            return None
        children = []
        for c, left in enumerate(counts):
            if not left:
                continue
            child = frozenset(nxt for s in current for nxt in m.step(s, c))
            if not child:
                return [c]
            children.append((len(child), c, child))
        children.sort(key=lambda b: (b[0], b[1]))
        for _, c, child in children:
            below = list(counts)
            below[c] -= 1
            found = self.search(tuple(below), child)
            if found is not None:
                return [c, *found]
        if len(self.covered) < _MEMO_LIMIT:
            self.covered.add(key)
        return None


def class_killing_string(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    classes: Mapping[ItemId, str],
    k: int = 0,
    *,
    time_limit: float | None = None,
) -> tuple[tuple[str, ...] | None, dict[str, int]]:
    """Run the class search: a class string no plan realises, or None if covered.

    Returns the full string (the search's killing prefix, completed with the
    remaining classes in item order) and the search statistics.

    Examples
    --------
    >>> items = ("m1", "m2", "b")
    >>> cls = {"m1": "mug", "m2": "mug", "b": "box"}
    >>> class_killing_string(items, [CDG(items, [("m1", "b")])], cls)[0]
    ('box', 'mug', 'mug')
    >>> class_killing_string(items, [CDG(items, [("m1", "b")])], cls, 1)[0] is None
    True
    """
    machine = ClassMachine(items, cdgs, classes, k)
    search = _ClassSearch(machine, time_limit)
    counts = machine.start_counts()
    start = frozenset(machine.clean(s) for s in machine.start_states())
    found = search.search(counts, start)
    if found is None:
        return None, search.stats()
    left = list(counts)
    for c in found:
        left[c] -= 1
    tail = []
    for c in machine.class_of:
        if left[c]:
            tail.append(c)
            left[c] -= 1
    return tuple(machine.class_names[c] for c in [*found, *tail]), search.stats()
