"""Smallest counterexamples, exactly: the fewest must-precede pairs, the shortest dead prefix.

Both minimisers run once an engine has answered "not covered"; they prove
their answer optimal or raise :class:`~anyorder.errors.TimeLimitReached`.

:func:`min_precedences` (plain coverage, ``--minimize pairs``)
    The fewest pairs R, acyclic, such that R plus the edges of each CDG
    contains a directed cycle, i.e. every linear extension of R is uncovered.
    A direct encoding (``docs/encodings.md``): the pairs of R are variables
    ``("must", a, b)`` over every ordered pair of items; an order
    ``("before", a, b)`` with full transitivity extends them, so R is acyclic;
    for each CDG G a set ``("cycle", g, v)`` of items, non-empty, in which
    every item has a successor in the set along a path of G or a pair of R
    (``("step", g, v, w)``).  A finite digraph has a cycle iff such a set
    exists, so the models are exactly the counterexample sets R.  The count
    of R is minimised by SAT-UNSAT linear search (PySAT) or a CP-SAT objective.
:func:`shortest_dead_prefix_search` (``--minimize prefix`` with a buffer and/or classes)
    The shortest arrival prefix (a class string with classes) after which no
    plan can still be realised within the k-buffer, so every completion is
    uncovered.  Breadth-first over prefixes: a node is the set of plan states
    (:class:`~anyorder.certify.recursive_classes.ClassMachine`) still
    reachable; the first empty one is the answer.

Examples
--------
>>> from anyorder.model import CDG
>>> items = ("i1", "i2", "i3")
>>> edges = [[("i3", "i2")], [("i1", "i3")], [("i1", "i2"), ("i3", "i1")], [("i1", "i2"), ("i3", "i2")]]
>>> min_precedences(items, [CDG(items, e) for e in edges])[0]
(('i2', 'i3'), ('i3', 'i1'))
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

from pysat.formula import IDPool

from anyorder.certify.runner import SatRun, minimise_count, solve_cpsat
from anyorder.deadline import now
from anyorder.errors import InputError, TimeLimitReached
from anyorder.graphs import find_cycle, topological_order
from anyorder.model import CDG, Counterexample, CoverageInstance, Edge, ItemId
from anyorder.orders import shortest_dead_prefix

BACKENDS = ("sat", "cpsat")


def closes_every_cdg(items: Sequence[ItemId], cdgs: Sequence[CDG], precedences: Sequence[Edge]) -> bool:
    """True iff R plus each CDG's edges has a cycle (no linear extension of R is covered).

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g = CDG(items, [("a", "b"), ("b", "c")])
    >>> closes_every_cdg(items, [g], [("c", "a")]), closes_every_cdg(items, [g], [("a", "c")])
    (True, False)
    """
    pairs = list(precedences)
    return all(find_cycle(items, pairs + list(g.edges)) is not None for g in cdgs)


def shrink_precedences(items: Sequence[ItemId], cdgs: Sequence[CDG], precedences: Sequence[Edge]) -> tuple[Edge, ...]:
    """Drop pairs, one at a time in order, while R still closes a cycle with every CDG.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> shrink_precedences(items, [CDG(items, [("a", "b")])], [("b", "a"), ("c", "a")])
    (('b', 'a'),)
    """
    kept = list(precedences)
    for pair in list(kept):
        trial = [p for p in kept if p != pair]
        if closes_every_cdg(items, cdgs, trial):
            kept = trial
    return tuple(kept)


class PrecedenceFormula:
    """The CNF whose models are the acyclic must-precede sets R that close a cycle with every CDG.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        The dependency graphs (duplicates are encoded once).

    Attributes
    ----------
    clauses : list of list of int
        The formula.
    soft : list of int
        The ``("must", a, b)`` variables; their count is |R|.
    pool : IDPool
        Variable ids <-> ``("must", a, b)``, ``("before", a, b)``, ``("cycle", g, v)``,
        ``("step", g, v, w)``.

    Examples
    --------
    >>> items = ("a", "b")
    >>> f = PrecedenceFormula(items, [CDG(items, [("a", "b")])])
    >>> f.sizes["must_pairs"], f.pool.obj(2), f.decode([-1, 2])
    (2, ('must', 'b', 'a'), (('b', 'a'),))
    """

    def __init__(self, items: Sequence[ItemId], cdgs: Sequence[CDG]) -> None:
        self.items = tuple(items)
        self.cdgs = tuple(cdgs)
        pool = IDPool()
        n = len(self.items)
        must = {(a, b): pool.id(("must", a, b)) for a in self.items for b in self.items if a != b}
        index = {v: i for i, v in enumerate(self.items)}

        def before(a: ItemId, b: ItemId) -> int:
            if index[a] < index[b]:
                return pool.id(("before", a, b))
            return -pool.id(("before", b, a))

        for a, b in combinations(self.items, 2):
            before(a, b)
        clauses: list[list[int]] = []
        for (a, b), x in must.items():
            clauses.append([-x, before(a, b)])
        for a, b, c in combinations(self.items, 3):
            clauses.append([-before(a, b), -before(b, c), before(a, c)])
            clauses.append([before(a, b), before(b, c), -before(a, c)])
        distinct = list({g.edges: g for g in self.cdgs}.values())
        for g, graph in enumerate(distinct):
            edges = graph.edges
            # successors along G's transitive closure: R + G has a cycle iff R + closure(G) has
            # one, and closure pairs need no step variable
            succ: dict[ItemId, set[ItemId]] = {v: set() for v in self.items}
            for v, ancestors in graph.ancestors.items():
                for u in ancestors:
                    succ[u].add(v)
            # implied (every extension of R is uncovered), and it guides the search
            clauses.append([before(v, u) for u, v in edges])
            cycle = {v: pool.id(("cycle", g, v)) for v in self.items}
            clauses.append(list(cycle.values()))
            for v in self.items:
                clause = [-cycle[v]] + [cycle[w] for w in sorted(succ[v], key=index.__getitem__)]
                for w in self.items:
                    if w == v or w in succ[v]:
                        continue
                    step = pool.id(("step", g, v, w))
                    clauses.append([-step, cycle[w]])
                    clauses.append([-step, must[v, w]])
                    clause.append(step)
                clauses.append(clause)
        self.pool = pool
        self.clauses = clauses
        self.must = must
        self.soft = list(must.values())
        self.sizes = {
            "items": n,
            "distinct_cdgs": len(distinct),
            "must_pairs": len(must),
            "variables": pool.top,
            "clauses": len(clauses),
        }

    def decode(self, model: Sequence[int]) -> tuple[Edge, ...]:
        """The pairs R a model sets (``("must", a, b)`` true), in item order."""
        true = {lit for lit in model if lit > 0}
        return tuple(pair for pair, x in self.must.items() if x in true)


def min_precedences(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    backend: str = "sat",
    deadline: float | None = None,
    time_limit: float = 0.0,
) -> tuple[tuple[Edge, ...] | None, dict[str, Any]]:
    """The fewest must-precede pairs R such that every linear extension of R is uncovered.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        The dependency graphs.
    backend : {"sat", "cpsat"}
        PySAT (CaDiCaL, SAT-UNSAT linear search over a totalizer bound) or CP-SAT.
    deadline : float, optional
        An instant on the limit clock (:func:`anyorder.deadline.now`).
    time_limit : float
        The limit the deadline stands for (reported in :class:`TimeLimitReached`).

    Returns
    -------
    (tuple of (str, str) or None, dict)
        R (None when the CDGs cover every order) and statistics: ``cost``,
        ``rounds`` (bound-lowering calls), the formula sizes and solver counters.

    Raises
    ------
    TimeLimitReached
        When the deadline passes before R is proven smallest.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> chain, star = CDG(items, [("a", "b"), ("b", "c")]), CDG(items, [("a", "b"), ("a", "c")])
    >>> r, stats = min_precedences(items, [chain, star])
    >>> len(r), closes_every_cdg(items, [chain, star], r)
    (1, True)
    >>> min_precedences(items, [CDG(items, [("a", "b")]), CDG(items, [("b", "a")])], backend="cpsat")[0] is None
    True
    """
    if backend not in BACKENDS:
        raise InputError(f"unknown minimisation backend {backend!r} (choose from {', '.join(BACKENDS)})")
    items = tuple(items)
    cdgs = tuple(cdgs)
    if not cdgs:
        return (), {"cost": 0, "rounds": 0}
    formula = PrecedenceFormula(items, cdgs)
    stats: dict[str, Any] = {"minimizer": f"precedence-{backend}", **formula.sizes}
    if backend == "cpsat":
        best = _solve_cpsat(formula, deadline, stats)
    else:
        best = _solve_sat(formula, deadline, stats)
    if best == "timeout":
        raise TimeLimitReached(time_limit, stats)
    if best is None:
        return None, stats
    stats["cost"] = len(best)
    return best, stats


def _solve_sat(formula: PrecedenceFormula, deadline: float | None, stats: dict[str, Any]) -> Any:
    items, cdgs = formula.items, formula.cdgs

    def cost_of(model: list[int]) -> int:
        return len(shrink_precedences(items, cdgs, formula.decode(model)))

    with SatRun(formula.clauses) as run:
        answer = run.solve(deadline=deadline)
        if answer is None:
            stats.update(run.stats())
            return "timeout"
        if not answer:
            stats.update(run.stats())
            return None
        best = minimise_count(run, formula.soft, cost_of, top_id=formula.pool.top, deadline=deadline)
        stats.update(run.stats())
        stats["rounds"] = best.rounds
        if not best.optimal:
            stats["cost_found"] = best.cost
            return "timeout"
        return shrink_precedences(items, cdgs, formula.decode(best.model))


def _solve_cpsat(formula: PrecedenceFormula, deadline: float | None, stats: dict[str, Any]) -> Any:
    from anyorder.encodings.depset import CpsatFormula

    outcome = solve_cpsat(CpsatFormula.from_clauses(formula.clauses, formula.pool, formula.soft), deadline=deadline)
    stats.update(outcome.stats)
    stats["rounds"] = 1
    if outcome.status == "infeasible":
        return None
    if outcome.status != "optimal":
        return "timeout"
    assert outcome.model is not None
    return shrink_precedences(formula.items, formula.cdgs, formula.decode(outcome.model))


def shortest_dead_prefix_search(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
    deadline: float | None = None,
    time_limit: float = 0.0,
) -> tuple[tuple[str, ...] | None, dict[str, Any]]:
    """The shortest arrival prefix no plan survives (within a k-buffer; with classes, a class string).

    A plan survives a prefix when some assignment of it to items (with classes)
    packs every arrival at once or in the buffer without exceeding k items;
    one that survives can always be completed (the rest in a linear extension
    of its CDG), so a prefix no plan survives is exactly a prefix all of whose
    completions are uncovered.  Breadth-first search over prefixes finds the
    shortest; nodes with equal class counts and equal sets of plan states are
    merged, and a node with a state that covers every completion is dropped.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        The dependency graphs.
    buffer : int
        k (0: none).
    classes : dict, optional
        Item id -> class name; None: every item is its own class.
    deadline : float, optional
        An instant on the limit clock (:func:`anyorder.deadline.now`).
    time_limit : float
        The limit the deadline stands for (reported in :class:`TimeLimitReached`).

    Returns
    -------
    (tuple of str or None, dict)
        The prefix (item ids; class names with classes), None when covered, and
        ``nodes`` / ``depth`` statistics.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g = CDG(items, [("a", "b"), ("a", "c")])
    >>> shortest_dead_prefix_search(items, [g], buffer=1)[0]
    ('b', 'c')
    >>> cls = {"a": "x", "b": "y", "c": "y"}
    >>> shortest_dead_prefix_search(items, [g], classes=cls)[0]
    ('y',)
    """
    from anyorder.certify.recursive_classes import ClassMachine

    items = tuple(items)
    names = dict(classes) if classes is not None else {v: v for v in items}
    machine = ClassMachine(items, cdgs, names, buffer)
    stats: dict[str, Any] = {"minimizer": "prefix-bfs", "nodes": 1}
    if deadline is not None and now() > deadline:
        raise TimeLimitReached(time_limit, {**stats, "depth": 0})
    start = frozenset(machine.clean(s) for s in machine.start_states())
    if not start:
        return (), {**stats, "depth": 0}
    if any(machine.succeeds(s) for s in start):
        return None, {**stats, "depth": 0}
    layer: dict[tuple[tuple[int, ...], frozenset], tuple[int, ...]] = {(machine.start_counts(), start): ()}
    depth = 0
    while layer:
        if deadline is not None and now() > deadline:
            raise TimeLimitReached(time_limit, {**stats, "depth": depth})
        depth += 1
        nxt: dict[tuple[tuple[int, ...], frozenset], tuple[int, ...]] = {}
        for (counts, states), path in layer.items():
            for c, left in enumerate(counts):
                if not left:
                    continue
                child = frozenset(t for s in states for t in machine.step(s, c))
                if not child:
                    stats["depth"] = depth
                    return tuple(machine.class_names[x] for x in (*path, c)), stats
                if any(machine.succeeds(s) for s in child):
                    continue
                below = counts[:c] + (left - 1,) + counts[c + 1:]
                nxt.setdefault((below, child), (*path, c))
        stats["nodes"] += len(nxt)
        layer = nxt
    stats["depth"] = depth
    return None, stats


def minimal_counterexample(
    inst: CoverageInstance, minimize: str, backend: str, deadline: float | None, time_limit: float = 0.0
) -> tuple[Counterexample | None, dict[str, Any]]:
    """The smallest counterexample of an uncovered instance, validated.

    ``minimize="pairs"`` (plain coverage): the fewest must-precede pairs
    (:func:`min_precedences` on ``backend``), with the order that extends them
    stably in item order and that order's shortest dead prefix.
    ``minimize="prefix"``: the shortest dead prefix
    (:func:`shortest_dead_prefix_search`), completed with the remaining items
    (classes) in listed order; plain coverage also gets the R read off it.

    Returns
    -------
    (Counterexample or None, dict)
        None when the instance is covered after all; the statistics carry ``cost``.

    Examples
    --------
    >>> inst = CoverageInstance.build(["a", "b", "c"], [[("a", "b"), ("a", "c")]], buffer=1)
    >>> cx, stats = minimal_counterexample(inst, "prefix", "sat", None)
    >>> cx.prefix, stats["cost"]
    (('b', 'c'), 2)
    """
    from anyorder.certify.variants import (
        buffered_counterexample,
        class_counterexample,
        validate_buffered_counterexample,
        validate_class_counterexample,
    )
    from anyorder.orders import complete_prefix, counterexample_from_prefix, validate_counterexample

    plain = inst.buffer == 0 and inst.classes is None
    cx: Counterexample | None = None
    if minimize == "pairs":
        if not plain:
            raise InputError("--minimize pairs needs plain coverage (with a buffer or classes use --minimize prefix)")
        pairs, stats = min_precedences(inst.items, inst.cdgs, backend=backend, deadline=deadline,
                                       time_limit=time_limit)
        if pairs is not None:
            order = tuple(topological_order(inst.items, pairs))
            cx = Counterexample(order, shortest_dead_prefix(inst.cdgs, order), pairs)
            validate_counterexample(inst.items, inst.cdgs, cx)
        return cx, stats
    if minimize != "prefix":
        raise InputError(f"unknown minimisation {minimize!r}")
    prefix, stats = shortest_dead_prefix_search(inst.items, inst.cdgs, buffer=inst.buffer, classes=inst.classes,
                                                deadline=deadline, time_limit=time_limit)
    if prefix is None:
        return None, stats
    stats["cost"] = len(prefix)
    if plain:
        cx = counterexample_from_prefix(inst.items, inst.cdgs, prefix)
        validate_counterexample(inst.items, inst.cdgs, cx)
    elif inst.classes is None:
        cx = buffered_counterexample(inst.items, inst.cdgs, inst.buffer, complete_prefix(inst.items, prefix))
        validate_buffered_counterexample(inst.items, inst.cdgs, inst.buffer, cx)
    else:
        left: dict[str, int] = {}
        for v in inst.items:
            left[inst.classes[v]] = left.get(inst.classes[v], 0) + 1
        for c in prefix:
            left[c] -= 1
        tail = [inst.classes[v] for v in inst.items]
        rest: list[str] = []
        for c in tail:
            if left[c]:
                rest.append(c)
                left[c] -= 1
        cx = class_counterexample(inst.items, inst.cdgs, inst.classes, inst.buffer, (*prefix, *rest))
        validate_class_counterexample(inst.items, inst.cdgs, inst.classes, inst.buffer, cx)
    if len(cx.prefix) != len(prefix):
        raise AssertionError("the completed counterexample's dead prefix differs from the shortest one")
    return cx, stats
