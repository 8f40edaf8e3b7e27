"""The dependency graph (CDG) of a packing plan, made exact over all its down-sets.

:func:`build_cdg` is the paper's construction (Sec. V-C): for each item
``sigma_i`` in packing order and each earlier item ``u`` in reverse packing
order, skip ``u`` if it is already an ancestor of ``sigma_i``; add ``(u,
sigma_i)`` if ``sigma_i`` in the box would block loading ``u`` (so ``u`` must
come first); else add it if the pile ``sigma_1..sigma_i`` without ``u`` and
``u``'s descendants is not in equilibrium.

That construction removes one predecessor at a time, so a pile that stands
when any single item is missing but falls when two are missing (a see-saw with
two counterweights) slips through.  :func:`exact_down_set_repair` closes the
gap: it enumerates every down-set of the CDG (every set of items that is in the
box at some moment of some compatible order, :func:`down_sets`), checks each
pile, and where one fails adds the edge that removes it, until every down-set
passes.  Loading needs no enumeration: a swept volume hits a set of items iff
it hits one of them, so loading ``v`` is safe in every reachable state iff
every item that would block it is a descendant of ``v``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anyorder.deadline import check_planning_deadline, deadline_after, now
from anyorder.errors import Infeasible, InputError, TimeLimitReached
from anyorder.graphs import topological_order
from anyorder.model import CDG, Container, Edge, ItemId
from anyorder.oracle.base import PhysicsParams
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.contacts import Contact, find_contacts
from anyorder.oracle.stability import PileCheck

PileTest = Callable[[frozenset[ItemId]], "str | None"]
LoadingTest = Callable[[ItemId, ItemId], bool]


class _PileTest:
    """The memoised pile test of one plan, on item sets and on bit masks over the plan order.

    With the default equilibrium test a pile stands iff each of its groups of
    touching bodies does (:class:`~anyorder.oracle.stability.PileCheck`), so on a
    mask the groups are found by bit operations and each group is solved once
    for every down-set it appears in; the reason of a failing pile is the one
    :class:`PileCheck` gives for the whole set.
    """

    def __init__(
        self,
        bodies: Mapping[ItemId, PlacedBody],
        container: Container | None,
        params: PhysicsParams,
        contacts: Sequence[Contact] | None,
        feasible_set: PileTest | None,
        tilt_degrees: float = 0.0,
        touching: Sequence[Contact] | None = None,
    ) -> None:
        self.stats: dict[str, Any] = {"pile_checks": 0}
        self._memo: dict[frozenset[ItemId], str | None] = {}
        self._check: PileCheck | None = None
        self._base = feasible_set
        if feasible_set is None:
            if contacts is None:
                contacts = find_contacts(list(bodies.values()), container, params.contact_margin)
            self._check = PileCheck(bodies, contacts, params, tilt_degrees, touching)
        self._order: tuple[ItemId, ...] = ()
        self._adjacent: list[int] = []
        self._groups: dict[int, bool] = {}

    def __call__(self, ids: frozenset[ItemId]) -> str | None:
        if ids not in self._memo:
            self.stats["pile_checks"] += 1
            self._memo[ids] = self._solve(ids) if ids else None
        return self._memo[ids]

    def _solve(self, ids: frozenset[ItemId]) -> str | None:
        if self._check is None:
            assert self._base is not None
            return self._base(ids)
        result = self._check(ids)
        self.stats["equilibrium_solves"] = self._check.solved
        return None if result.stable else result.message

    def at_mask(self, mask: int, order: Sequence[ItemId]) -> str | None:
        """The test of the items ``order[k]`` for the bits ``k`` of ``mask``."""
        if self._check is None or not mask:
            return self(frozenset(order[k] for k in range(len(order)) if mask >> k & 1))
        if tuple(order) != self._order:
            self._order = tuple(order)
            index = {v: k for k, v in enumerate(order)}
            self._adjacent = [0] * len(order)
            for v, others in self._check.touching.items():
                if v in index:
                    for w in others:
                        if w in index:
                            self._adjacent[index[v]] |= 1 << index[w]
            self._groups = {}
        self.stats["pile_checks"] += 1
        rest = mask
        while rest:
            group = frontier = rest & -rest
            while frontier:
                low = frontier & -frontier
                frontier ^= low
                new = self._adjacent[low.bit_length() - 1] & mask & ~group
                group |= new
                frontier |= new
            rest &= ~group
            if group not in self._groups:
                ids = frozenset(order[k] for k in range(len(order)) if group >> k & 1)
                self._groups[group] = self._check(ids).stable
                self.stats["equilibrium_solves"] = self._check.solved
            if not self._groups[group]:
                # a pile with a falling group: the reason PileCheck gives for the whole pile
                ids = frozenset(order[k] for k in range(len(order)) if mask >> k & 1)
                self.stats["pile_checks"] -= 1
                return self(ids)
        return None


def _pile_test(
    bodies: Mapping[ItemId, PlacedBody],
    container: Container | None,
    params: PhysicsParams,
    contacts: Sequence[Contact] | None,
    feasible_set: PileTest | None,
) -> _PileTest:
    """The pile test to use (memoised, counting into its ``stats``); a shared one is passed through."""
    if isinstance(feasible_set, _PileTest):
        return feasible_set
    return _PileTest(bodies, container, params, contacts, feasible_set)


def _check_order(order: Sequence[ItemId], bodies: Mapping[ItemId, PlacedBody] | None) -> tuple[ItemId, ...]:
    """The order as a tuple, checked for repeats and (given ``bodies``) for items without a body."""
    order = tuple(order)
    if len(set(order)) != len(order):
        dup = next(v for v in order if order.count(v) > 1)
        raise InputError(f"item {dup!r} appears twice in the packing order")
    if bodies is not None:
        for v in order:
            if v not in bodies:
                raise InputError(f"no placed body for item {v!r}")
    return order


def build_cdg(
    order: Sequence[ItemId],
    bodies: Mapping[ItemId, PlacedBody],
    container: Container | None,
    *,
    blocks_loading: LoadingTest,
    params: PhysicsParams = PhysicsParams(),
    contacts: Sequence[Contact] | None = None,
    feasible_set: PileTest | None = None,
) -> CDG:
    """The CDG of a plan by the paper's pairwise construction (Sec. V-C).

    Parameters
    ----------
    order : sequence of str
        The plan's packing order.
    bodies : mapping of str to PlacedBody
        Every item at its planned pose.
    container : Container or None
        Needed for the default pile test (its contacts); unused with ``feasible_set``.
    blocks_loading : callable (str, str) -> bool
        ``blocks_loading(present, loaded)``: True iff item ``present``, already
        in the box, would obstruct loading item ``loaded`` top-down.  When it
        holds for ``(sigma_i, u)`` with ``u`` earlier, ``u`` must precede
        ``sigma_i``: edge ``(u, sigma_i)``.
    params : PhysicsParams
    contacts : sequence of Contact, optional
        The contacts of the whole pile, when already computed.
    feasible_set : callable frozenset -> str or None, optional
        Replaces the equilibrium test: None if the pile of these items is
        feasible, else a one-line reason.

    Returns
    -------
    CDG
        Transitively reduced, items in packing order.

    Examples
    --------
    A pile that needs everything below it (a chain), tested without geometry:

    >>> g = build_cdg(["a", "b", "c"], {}, None, blocks_loading=lambda p, l: False,
    ...               feasible_set=lambda s: None if s in ({"a"}, {"a", "b"}, {"a", "b", "c"}) else "falls")
    >>> g.edges
    (('a', 'b'), ('b', 'c'))
    """
    order = _check_order(order, None if feasible_set is not None else bodies)
    test = _pile_test(bodies, container, params, contacts, feasible_set)
    ancestors: dict[ItemId, set[ItemId]] = {}
    descendants: dict[ItemId, set[ItemId]] = {}
    edges: list[Edge] = []
    for i, item in enumerate(order):
        ancestors[item] = set()
        descendants[item] = set()
        prefix = set(order[: i + 1])
        for u in reversed(order[:i]):
            if u in ancestors[item]:
                continue
            check_planning_deadline()
            needed = blocks_loading(item, u)
            if not needed:
                needed = test(frozenset(prefix - {u} - descendants[u])) is not None
            if needed:
                edges.append((u, item))
                new_ancestors = {u} | ancestors[u]
                ancestors[item] |= new_ancestors
                for w in new_ancestors:
                    descendants[w].add(item)
    return CDG(order, edges).transitive_reduction()


def down_sets(cdg: CDG) -> Iterator[frozenset[ItemId]]:
    """Every down-set (order ideal) of a CDG, each once, the empty set first.

    A down-set is a set of items closed under ancestors: what is in the box at
    some moment of some compatible order.  Each is produced by adding items in
    increasing topological index, so the cost is O(n) per down-set.

    Examples
    --------
    >>> g = CDG(("a", "b", "c"), [("a", "b")])
    >>> sorted(sorted(d) for d in down_sets(g))
    [[], ['a'], ['a', 'b'], ['a', 'b', 'c'], ['a', 'c'], ['c']]
    """
    topo = topological_order(cdg.items, cdg.edges)
    for mask in _down_set_masks(cdg, topo):
        yield frozenset(topo[k] for k in range(len(topo)) if mask >> k & 1)


def _down_set_masks(cdg: CDG, topo: Sequence[ItemId]) -> Iterator[int]:
    """Down-sets as bit masks over ``topo`` (bit k is item ``topo[k]``)."""
    index = {v: k for k, v in enumerate(topo)}
    parent_mask = [0] * len(topo)
    for u, v in cdg.edges:
        parent_mask[index[v]] |= 1 << index[u]
    n = len(topo)
    stack = [(0, -1)]
    while stack:
        mask, last = stack.pop()
        yield mask
        for k in range(n - 1, last, -1):
            if parent_mask[k] & ~mask == 0:
                stack.append((mask | 1 << k, k))


@dataclass(frozen=True)
class RepairResult:
    """The outcome of :func:`exact_down_set_repair`.

    Attributes
    ----------
    cdg : CDG
        The repaired CDG (transitively reduced): every down-set passes.
    added : tuple of (str, str)
        The edges added: loading edges first, then the repairs of failing
        down-sets in the order they were chosen (none of them redundant).
    reasons : dict of frozenset to str
        Each down-set that failed (and was removed) and why.
    stats : dict
        ``down_sets`` (how many were enumerated), ``pile_checks`` (distinct
        piles tested), ``equilibrium_solves`` (problems solved, one per
        connected group of touching bodies, shared between piles; only with the
        default pile test) and ``seconds``.
    """

    cdg: CDG
    added: tuple[Edge, ...]
    reasons: dict[frozenset[ItemId], str] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)


def exact_down_set_repair(
    cdg: CDG,
    bodies: Mapping[ItemId, PlacedBody],
    container: Container | None,
    *,
    blocks_loading: LoadingTest,
    params: PhysicsParams = PhysicsParams(),
    order: Sequence[ItemId] | None = None,
    contacts: Sequence[Contact] | None = None,
    feasible_set: PileTest | None = None,
    time_limit: float | None = None,
) -> RepairResult:
    """Add edges to a plan's CDG until every one of its down-sets is a feasible moment.

    A down-set D is feasible when its pile passes the pile test (equilibrium by
    default) and every item that can come next can be loaded with D in the box.

    **Choice of edge.**  A failing D is removed by any edge ``(u, v)`` with
    ``v`` in D and ``u`` not; to keep the plan's own order compatible, ``u``
    must come before ``v`` in it.  Such an edge forbids exactly the down-sets
    containing ``v`` but not ``u``, so the repair takes, among those edges, the
    one that forbids the fewest down-sets of the current CDG (keeping as many
    arrival orders as it can).  Only ``v`` maximal in D and ``u`` minimal
    outside D need be tried: any other choice forbids a superset.  Ties go to
    the latest ``v`` and then the latest ``u`` in the plan.  A greedy choice
    can make an earlier edge redundant; such edges are dropped at the end.
    Every down-set of the repaired CDG is a down-set of the old one, so each
    is checked once.

    Parameters
    ----------
    cdg : CDG
        The plan's CDG (from :func:`build_cdg`).
    bodies : mapping of str to PlacedBody
    container : Container or None
        Needed for the default pile test (its contacts); unused with ``feasible_set``.
    blocks_loading : callable (str, str) -> bool
        ``blocks_loading(present, loaded)``, as for :func:`build_cdg`.
    params : PhysicsParams
    order : sequence of str, optional
        The plan's packing order; by default the CDG's first linear extension
        in item order (``build_cdg`` lists items in packing order).
    contacts : sequence of Contact, optional
        The whole pile's contacts, when already computed.
    feasible_set : callable frozenset -> str or None, optional
        Replaces the equilibrium test: None if the pile is feasible, else a reason.
    time_limit : float, optional
        Seconds; the enumeration is exponential in the worst case.

    Returns
    -------
    RepairResult

    Raises
    ------
    Infeasible
        If a prefix of the plan's own order fails (no edge can save the plan).
    TimeLimitReached
        If ``time_limit`` runs out, or the caller's
        :func:`~anyorder.deadline.planning_deadline` passes.

    Examples
    --------
    Three items where "a" and "c" without "b" fall over:

    >>> g = CDG(("a", "b", "c"), [])
    >>> r = exact_down_set_repair(g, {}, None, blocks_loading=lambda p, l: False,
    ...                           feasible_set=lambda s: "tips" if s == {"a", "c"} else None)
    >>> r.added, r.cdg.edges
    ((('b', 'c'),), (('b', 'c'),))
    """
    start = time.perf_counter()
    deadline = deadline_after(time_limit)
    order = _check_order(
        order if order is not None else topological_order(cdg.items, cdg.edges),
        None if feasible_set is not None else bodies,
    )
    if set(order) != set(cdg.items):
        raise InputError("the packing order and the CDG name different items")
    if not cdg.is_compatible(order):
        raise InputError(f"the packing order violates CDG edge {cdg.violated_edges(order)[0]}")
    test = _pile_test(bodies, container, params, contacts, feasible_set)
    stats = test.stats
    pos = {v: k for k, v in enumerate(order)}
    edges = set(cdg.edges)
    loading_added: list[Edge] = []
    repair_added: list[Edge] = []
    reasons: dict[frozenset[ItemId], str] = {}

    # Loading is pairwise: whoever blocks v must come after v.
    current = CDG(order, edges)
    for present in order:
        for loaded in order:
            if present == loaded or loaded in current.ancestors[present] or not blocks_loading(present, loaded):
                continue
            if pos[present] < pos[loaded]:
                raise Infeasible(f"the plan loads {loaded!r} after {present!r}, which blocks it")
            edges.add((loaded, present))
            loading_added.append((loaded, present))
            current = CDG(order, edges)

    # Down-sets as masks over the plan order, each ancestor-closed in the current CDG.
    n = len(order)
    family = list(_down_set_masks(current, order))
    stats["down_sets"] = len(family)
    masks = np.array(family, dtype=object if n > 62 else np.int64)
    failing = []
    for position, mask in enumerate(family):
        if deadline is not None and now() > deadline:
            raise TimeLimitReached(time_limit, {**stats, "seconds": time.perf_counter() - start})
        check_planning_deadline(stats)
        reason = test.at_mask(mask, order)
        if reason is not None:
            failing.append((position, frozenset(order[k] for k in range(n) if mask >> k & 1), reason))

    alive = np.ones(len(family), dtype=bool)
    for position, ids, reason in failing:
        if not alive[position]:
            continue  # an earlier edge already removed it
        reasons[ids] = reason
        inside = [v for v in order if v in ids]
        outside = [v for v in order if v not in ids]
        ancestors = CDG(order, edges).ancestors
        maximal = [v for v in inside if not any(v in ancestors[w] for w in inside)]
        minimal = [u for u in outside if ancestors[u] <= ids]
        candidates = [(u, v) for v in maximal for u in minimal if pos[u] < pos[v]]
        if not candidates:
            prefix = [v for v in order if v in ids]
            raise Infeasible(f"the plan's own prefix {prefix} fails: {reason}", counterexample=tuple(prefix))

        def cost(edge: Edge) -> tuple[int, int, int]:
            bu, bv = 1 << pos[edge[0]], 1 << pos[edge[1]]
            removed = int(np.count_nonzero(alive & ((masks & bv) != 0) & ((masks & bu) == 0)))
            return removed, -pos[edge[1]], -pos[edge[0]]

        u, v = min(candidates, key=cost)
        edges.add((u, v))
        repair_added.append((u, v))
        bu, bv = 1 << pos[u], 1 << pos[v]
        alive &= ~(((masks & bv) != 0) & ((masks & bu) == 0))
    # A later edge may also remove what an earlier one was added for.
    kept = _drop_redundant(repair_added, [family[k] for k, _, _ in failing], pos)
    edges -= set(repair_added) - set(kept)
    stats["seconds"] = time.perf_counter() - start
    return RepairResult(CDG(order, edges).transitive_reduction(), tuple(loading_added + kept), reasons, stats)


def _drop_redundant(repairs: list[Edge], failing: list[int], pos: Mapping[ItemId, int]) -> list[Edge]:
    """Remove repair edges, earliest first, while the others still exclude every failing down-set."""

    def excluded(mask: int, edges: list[Edge]) -> bool:
        return any(mask >> pos[v] & 1 and not mask >> pos[u] & 1 for u, v in edges)

    kept = list(repairs)
    for edge in repairs:
        others = [e for e in kept if e != edge]
        if all(excluded(mask, others) for mask in failing):
            kept = others
    return kept


def exact_cdg(
    order: Sequence[ItemId],
    bodies: Mapping[ItemId, PlacedBody],
    container: Container | None,
    *,
    blocks_loading: LoadingTest,
    params: PhysicsParams = PhysicsParams(),
    contacts: Sequence[Contact] | None = None,
    feasible_set: PileTest | None = None,
    time_limit: float | None = None,
    tilt_degrees: float = 0.0,
    touching: Sequence[Contact] | None = None,
) -> RepairResult:
    """:func:`build_cdg` then :func:`exact_down_set_repair`, sharing one contact computation.

    With the default pile test, every pile must also stand with gravity tilted ``tilt_degrees`` and, given
    ``touching`` (a second set of the pile's contacts: the planner's are its floor and wall contacts within 0.1 mm
    and the rest as found), balance upright on those alone: the planner passes the margins its placements are
    checked with, so that a down-set meets the same test as a prefix of the plan.

    Examples
    --------
    >>> r = exact_cdg(["a", "b"], {}, None, blocks_loading=lambda p, l: False,
    ...               feasible_set=lambda s: None)
    >>> r.cdg.edges, r.added
    ((), ())
    """
    if feasible_set is None and contacts is None:
        contacts = find_contacts([bodies[v] for v in order if v in bodies], container, params.contact_margin)
    _check_order(order, None if feasible_set is not None else bodies)
    # one memoised test for both steps: the pairwise construction's piles recur among the down-sets
    test = _PileTest(bodies, container, params, contacts, feasible_set, tilt_degrees, touching)
    graph = build_cdg(order, bodies, container, blocks_loading=blocks_loading, params=params, feasible_set=test)
    return exact_down_set_repair(
        graph, bodies, container, blocks_loading=blocks_loading, params=params, order=order,
        feasible_set=test, time_limit=time_limit,
    )
