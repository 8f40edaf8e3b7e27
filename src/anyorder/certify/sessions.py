"""Coverage sessions: one engine kept alive across the rounds of NDOP-Solve.

NDOP-Solve asks the same question each round with one more CDG.  A fresh
:func:`~anyorder.certify.coverage.verify_instance` per round re-encodes every
plan, so a round costs as much as the plan set and the run its square.  A
session keeps what stays valid when a CDG is added:

``sat``, plain coverage (:class:`SatPlainSession`)
    One live CaDiCaL solver holding the canonical formula of
    :mod:`anyorder.proofs.canonical`: the transitivity clauses of every triple
    once, then one clause per added CDG (above 64 items: the pairs the CDGs
    use, with cycles cut lazily).  Learnt clauses survive between rounds.
    Up to 12 items, from the 1,000th plan on, a table of every arrival order
    instead (:mod:`anyorder.certify.order_table`): a CDG sets the bits of its
    linear extensions, and the answer is the first order left clear.
``sat``, buffer (:class:`SatBufferSession`)
    Up to 14 items, the exact search along the chain of arrival sets of
    :mod:`anyorder.certify.chain_search` (per set the plans whose overflow
    region holds it or a superset, and a memo of dead states kept across
    rounds); or a live CaDiCaL on the set formula of
    :mod:`anyorder.encodings.buffered_sets` (``encoding="sets"``), or on the
    time-indexed formula of :mod:`anyorder.encodings.buffered` (one block of
    variables per plan; the default above 14 items); each answer checked
    against every plan in one numpy pass (:mod:`anyorder.certify.overflow`).
``sat`` / ``cpsat``, classes (:class:`ClassStringSession`)
    The outer class-string solver and its blocked prefixes: a prefix covered by
    some plan stays covered when plans are added.
``cpsat``, plain (:class:`CpsatPlainSession`)
    One CP-SAT model (canonical variables, transitivity once, one clause per
    CDG), solved each round with the last counterexample as a hint.
``recursive``, plain (:class:`RecursivePlainSession`)
    Alg. 1's integer graphs grown a CDG at a time, and a memo of the prefixes
    its searches proved covered (adding plans keeps them covered).
everything else (:class:`CoverageSession`)
    Each call answers with a fresh :func:`verify_instance` (the recursive
    buffer and class engines rebuild their machines).

*Temporary* CDGs (the virtual ones NDOP adds to draw several counterexamples
per round) hold until :meth:`CoverageSession.clear_temporary`.

Every answer is the one a fresh ``verify_instance`` on the same CDGs gives:
"covered" exactly when it says covered, and otherwise a counterexample that
passes the same validation.  The witness of a plain ``sat`` session is read off
the solver's order: its shortest killing prefix and the must-precede set R of
that prefix while the CDGs hold at most ``scan_edges`` edges (reading them is
linear in the plan set), else the order itself (prefix: the whole order, R:
its chain), which every CDG fails and costs only the item count.

Examples
--------
>>> from anyorder.model import CDG
>>> items = ("a", "b")
>>> with open_session(items, "sat") as s:
...     first = s.counterexample()
...     s.add(CDG(items, [("a", "b")]))
...     second = s.counterexample()
...     s.add(CDG(items, [("b", "a")]))
...     first is not None, second.order, s.counterexample()
(True, ('b', 'a'), None)
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

from anyorder.certify.coverage import ENGINES, verify_instance
from anyorder.certify.runner import SatRun, run_cpsat
from anyorder.deadline import deadline_after, remaining
from anyorder.errors import InputError, TimeLimitReached
from anyorder.graphs import find_cycle, topological_order
from anyorder.model import CDG, Counterexample, CoverageInstance, ItemId
from anyorder.orders import InvalidCounterexample, precedences_for_prefix, shortest_dead_prefix

FULL_TRANSITIVITY_ITEMS = 64
SCAN_EDGES = 1_000
TABLE_AFTER_PLANS = 1_000
"""Up to 12 items, plain ``sat`` sessions answer from a table of every order once this many plans are in."""
BUFFER_ENCODINGS = ("search", "sets", "times")


class CoverageSession:
    """Coverage of a growing CDG list; this base class answers with a fresh engine run each call.

    Parameters
    ----------
    items : sequence of str
        The item ids (distinct, at least one).
    engine : {"recursive", "sat", "cpsat"}
        Which engine answers.
    buffer : int
        The k of a k-item buffer.
    classes : dict, optional
        Item id -> class name.

    Attributes
    ----------
    cdgs : list of CDG
        The CDGs added for good, in order.
    temporary : list of CDG
        The CDGs added until :meth:`clear_temporary`.
    stats : dict
        ``calls`` and ``seconds`` so far (engine-specific counters too).
    """

    def __init__(
        self,
        items: Sequence[ItemId],
        engine: str = "sat",
        *,
        buffer: int = 0,
        classes: Mapping[ItemId, str] | None = None,
    ) -> None:
        if engine not in ENGINES:
            raise InputError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
        self.items = tuple(items)
        if not self.items or len(set(self.items)) != len(self.items):
            raise InputError("a session needs distinct item ids, at least one")
        self._item_set = frozenset(self.items)
        self.engine = engine
        self.buffer = buffer
        self.classes = dict(classes) if classes is not None else None
        self.cdgs: list[CDG] = []
        self.temporary: list[CDG] = []
        self.stats: dict[str, Any] = {"calls": 0, "seconds": 0.0}

    def add(self, cdg: CDG, *, temporary: bool = False) -> None:
        """Add one CDG (over the session's items) for the next calls.

        ``temporary=True`` keeps it only until :meth:`clear_temporary`.
        """
        # a CDG's items are distinct: the same length and a subset is the same set
        if cdg.items is not self.items and (len(cdg.items) != len(self.items)
                                            or not self._item_set.issuperset(cdg.items)):
            raise InputError("a session's CDGs must be over its items")
        (self.temporary if temporary else self.cdgs).append(cdg)
        self._added(cdg, temporary)

    def clear_temporary(self) -> None:
        """Drop every temporary CDG."""
        if self.temporary:
            self.temporary.clear()
            self._cleared()

    def counterexample(self, time_limit: float | None = None) -> Counterexample | None:
        """An arrival order (with its witness) that no CDG covers, or None when they cover every order.

        Raises
        ------
        TimeLimitReached
            When ``time_limit`` seconds pass first.
        """
        if time_limit is not None and not time_limit > 0:
            raise TimeLimitReached(0.0, dict(self.stats))
        start = time.perf_counter()
        try:
            return self._solve(time_limit)
        finally:
            self.stats["calls"] += 1
            self.stats["seconds"] += time.perf_counter() - start

    def instance(self) -> CoverageInstance:
        """The question the next call answers, as a one-shot instance."""
        return CoverageInstance(self.items, tuple(self.cdgs + self.temporary), self.classes, self.buffer)

    # --- what subclasses override -------------------------------------------------

    def _added(self, cdg: CDG, temporary: bool) -> None:
        """Hook: a CDG was appended to ``cdgs`` or ``temporary``."""

    def _cleared(self) -> None:
        """Hook: the temporary CDGs were dropped."""

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        return verify_instance(self.instance(), self.engine, time_limit=time_limit).counterexample

    def close(self) -> None:
        """Free the solver (the session cannot answer afterwards)."""

    def __enter__(self) -> CoverageSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _pair(n: int, i: int, j: int) -> int:
    """``b(i, j)`` of the canonical numbering, ``i < j``; see :func:`anyorder.proofs.canonical.pair_variable`."""
    return i * n - i * (i + 1) // 2 + (j - i)


class SatPlainSession(CoverageSession):
    """Plain coverage on one live PySAT solver, then on a table of every order (module docstring).

    Up to :data:`~anyorder.certify.order_table.TABLE_ITEMS` items, once
    ``table_after`` plans are in, the solver is closed and the answers come
    from an :class:`~anyorder.certify.order_table.OrderTable` filled with every
    plan so far: a CDG sets the bits of its linear extensions and the answer
    is the lexicographically first order left clear.  The solver's rounds grow
    with the plan count (its formula gains a clause per plan) and the table's
    do not; below the switch a run is exactly the solver's.

    Parameters
    ----------
    items : sequence of str
    solver : str
        A PySAT solver name (default CaDiCaL 1.9.5).
    scan_edges : int
        Read the shortest prefix and R off the CDGs while they hold at most this many edges.
    table_after : int or None
        Switch to the table once this many plans are in (0: from the start; None: never).

    Examples
    --------
    >>> s = SatPlainSession(("a", "b"), table_after=0)
    >>> s.add(CDG(("a", "b"), [("a", "b")]))
    >>> s.counterexample().order, s.stats["table_from_plan"]
    (('b', 'a'), 0)
    """

    def __init__(
        self,
        items: Sequence[ItemId],
        *,
        solver: str = "cadical195",
        scan_edges: int | None = None,
        table_after: int | None = TABLE_AFTER_PLANS,
    ) -> None:
        super().__init__(items, "sat")
        from anyorder.certify.order_table import TABLE_ITEMS

        self.table_after = table_after if len(self.items) <= TABLE_ITEMS else None
        self._table: Any = None
        self._edge_bits: dict[tuple[ItemId, ItemId], tuple[int, int]] | None = None
        n = len(self.items)
        self._index = {v: i for i, v in enumerate(self.items)}
        self.full = n <= FULL_TRANSITIVITY_ITEMS
        self.scan_edges = SCAN_EDGES if scan_edges is None else scan_edges
        self._edges = 0
        self._fresh: list[tuple[CDG, bool]] = []  # added since the last answer: always checked against it
        self._guards: list[int] = []
        self._lazy: dict[tuple[int, int], int] = {}  # pair -> variable, lazy mode
        clauses: list[list[int]] = []
        if self.full:
            self._top = n * (n - 1) // 2
            for i, j, k in combinations(range(n), 3):
                ij, jk, ik = _pair(n, i, j), _pair(n, j, k), _pair(n, i, k)
                clauses.append([-ij, -jk, ik])
                clauses.append([ij, jk, -ik])
        else:
            self._top = 0
        self._run: SatRun | None = SatRun(clauses, solver=solver, record=False)
        self.stats["cuts"] = 0
        if self.table_after == 0:
            self._switch_to_table()

    def _switch_to_table(self) -> None:
        """Close the solver; fill a table with every CDG so far (the temporary ones in its second layer)."""
        from anyorder.certify.order_table import OrderTable

        self._table = OrderTable(len(self.items))
        for g in self.cdgs:
            self._table.add(self._predecessors(g))
        for g in self.temporary:
            self._table.add(self._predecessors(g), temporary=True)
        if self._run is not None:
            self._run.close()
            self._run = None
        self._guards.clear()
        self.stats["table_from_plan"] = len(self.cdgs)

    def answers_with_orders(self) -> bool:
        """True when the next answers come from the table, each with the order itself as its witness.

        That holds from then on (the edge count only grows) while no
        temporary CDG is present: the compact NDOP rounds
        (:mod:`anyorder.certify.compact`) take over the table from there.

        Examples
        --------
        >>> s = SatPlainSession(("a", "b"), scan_edges=0, table_after=0)
        >>> s.answers_with_orders(), s.add(CDG(("a", "b"), [("a", "b")])), s.answers_with_orders()
        (False, None, True)
        """
        return self._table is not None and self._edges > self.scan_edges and not self.temporary

    @property
    def table(self) -> Any:
        """The :class:`~anyorder.certify.order_table.OrderTable` that answers from now on; None while the solver does.

        The compact NDOP rounds (:mod:`anyorder.certify.compact`) mark their
        plans' orders in it directly, without :meth:`add`.

        Examples
        --------
        >>> s = SatPlainSession(("a", "b"), table_after=1)
        >>> s.table is None
        True
        >>> s.add(CDG(("a", "b"), [("a", "b")]))
        >>> s.table.covered, s.table.total
        (1, 2)
        """
        return self._table

    def take_fresh(self) -> list[CDG]:
        """The CDGs added since the last answer, which the next answer must fail; the session forgets them.

        Each answer of the session is checked against the CDGs added since
        the one before (a cheap guard against an encoding slip); whoever takes
        them answers next in its place and checks its answer against them.

        Examples
        --------
        >>> s = SatPlainSession(("a", "b"), table_after=0)
        >>> s.add(CDG(("a", "b"), [("a", "b")]))
        >>> [g.edges for g in s.take_fresh()], s.take_fresh()
        ([(('a', 'b'),)], [])
        """
        fresh = [g for g, _ in self._fresh]
        self._fresh = []
        return fresh

    def count_edges(self, count: int) -> None:
        """Count ``count`` edges of plans marked in :attr:`table` without :meth:`add`, as :meth:`add` counts a CDG's.

        The edge count decides the witness (:meth:`answers_with_orders`).

        Examples
        --------
        >>> s = SatPlainSession(("a", "b"), scan_edges=2, table_after=0)
        >>> s.count_edges(2); s.answers_with_orders()
        False
        >>> s.count_edges(1); s.answers_with_orders()
        True
        """
        self._edges += count

    def _predecessors(self, cdg: CDG) -> Any:
        """``pred[i]``: the bitmask of the items the CDG puts before item i (the table's input)."""
        import numpy as np

        bit = self._edge_bits
        if bit is None:  # each ordered pair of items: (index of the head, bit of the tail)
            index = self._index
            bit = self._edge_bits = {(u, v): (index[v], 1 << index[u]) for u in self.items for v in self.items}
        pred = [0] * len(self.items)
        for e in cdg.edges:
            j, b = bit[e]
            pred[j] |= b
        return np.array(pred, dtype=np.int64)

    def _var(self, i: int, j: int) -> int:
        if self.full:
            return _pair(len(self.items), i, j)
        var = self._lazy.get((i, j))
        if var is None:
            self._top += 1
            var = self._lazy[i, j] = self._top
        return var

    def _before(self, u: ItemId, v: ItemId) -> int:
        i, j = self._index[u], self._index[v]
        return self._var(i, j) if i < j else -self._var(j, i)

    def _added(self, cdg: CDG, temporary: bool) -> None:
        if not temporary:
            self._edges += len(cdg.edges)
        self._fresh.append((cdg, temporary))
        if self._table is not None:
            self._table.add(self._predecessors(cdg), temporary=temporary)
            return
        if self.table_after is not None and len(self.cdgs) >= self.table_after:
            self._switch_to_table()
            return
        clause = [self._before(v, u) for u, v in cdg.edges]
        if temporary:
            self._top += 1
            self._guards.append(self._top)
            clause.append(-self._top)
        self._run.add_clauses([clause])  # type: ignore[union-attr]

    def _cleared(self) -> None:
        if self._table is not None:
            self._table.clear_temporary()
        else:
            self._run.add_clauses([[-g] for g in self._guards])  # type: ignore[union-attr]
        self._guards.clear()
        self._fresh = [(g, temporary) for g, temporary in self._fresh if not temporary]

    def _order(self, model: Sequence[int]) -> tuple[ItemId, ...]:
        n = len(self.items)
        wins = [0] * n
        if self.full:  # the model lists variable k at index k - 1, and the pair variables come first
            size = len(model)  # variables in no clause yet may be missing: they count as false
            for k, (i, j) in enumerate(combinations(range(n), 2)):
                wins[i if k < size and model[k] > 0 else j] += 1
            order = sorted(range(n), key=lambda x: -wins[x])
            if sorted(wins) != list(range(n)):
                raise InvalidCounterexample("the solver's pair variables do not form a total order")
            return tuple(self.items[x] for x in order)
        value = {abs(x): x > 0 for x in model}
        edges = [(self.items[i], self.items[j]) if value.get(var, False) else (self.items[j], self.items[i])
                 for (i, j), var in self._lazy.items()]
        return tuple(topological_order(self.items, edges))

    def _cycle_cuts(self, model: list[int]) -> list[list[int]]:
        """Lazy mode: forbid directed cycles of the model's orientation of the used pairs."""
        value = {abs(x): x > 0 for x in model}
        edges = [(i, j) if value.get(var, False) else (j, i) for (i, j), var in self._lazy.items()]
        cuts: list[list[int]] = []
        vertices = list(range(len(self.items)))
        while len(cuts) < 64:
            cycle = find_cycle(vertices, edges)  # type: ignore[arg-type]
            if cycle is None:
                break
            pairs = list(zip(cycle, cycle[1:]))
            cuts.append([-self._before(self.items[a], self.items[b]) for a, b in pairs])
            edges.remove(pairs[0])
        self.stats["cuts"] += len(cuts)
        return cuts

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        if self._table is not None:
            found = self._table.first_clear_order()
            if found is None:
                return None
            items = self.items
            order = tuple([items[i] for i in found])
        else:
            run: SatRun = self._run  # type: ignore[assignment]
            refine = None if self.full else self._cycle_cuts
            answer = run.solve_refined(refine, assumptions=self._guards, deadline=deadline_after(time_limit))
            if answer is None:
                raise TimeLimitReached(float(time_limit or 0.0), dict(self.stats))
            if not answer:
                return None
            order = self._order(run.model)  # type: ignore[arg-type]
        fresh, self._fresh = self._fresh, []
        for g, _ in fresh:  # the CDGs just added must not allow it: a cheap guard against encoding slips
            if g.is_compatible(order):
                raise InvalidCounterexample("the session's order is compatible with a CDG just added")
        if self._edges <= self.scan_edges:
            cdgs = self.cdgs + self.temporary  # reading the prefix costs the plan set; the order alone, the items
            prefix = shortest_dead_prefix(cdgs, order)
            return Counterexample(order, prefix, precedences_for_prefix(cdgs, prefix))
        return Counterexample(order, order, tuple(zip(order, order[1:])))

    def close(self) -> None:
        if self._run is not None:
            self._run.close()
            self._run = None


class CpsatPlainSession(CoverageSession):
    """Plain coverage on one CP-SAT model kept across rounds, hinted with the last counterexample.

    Only the model is incremental: CP-SAT presolves and searches afresh at
    each call, the hint (the last order) steering it towards nearby orders.
    """

    def __init__(self, items: Sequence[ItemId]) -> None:
        super().__init__(items, "cpsat")
        from ortools.sat.python import cp_model

        n = len(self.items)
        self._index = {v: i for i, v in enumerate(self.items)}
        self.model = cp_model.CpModel()
        self._b = {(i, j): self.model.NewBoolVar(f"b{i}_{j}") for i, j in combinations(range(n), 2)}
        for i, j, k in combinations(range(n), 3):
            ij, jk, ik = self._b[i, j], self._b[j, k], self._b[i, k]
            self.model.AddBoolOr([ij.Not(), jk.Not(), ik])
            self.model.AddBoolOr([ij, jk, ik.Not()])
        self._guards: list[Any] = []
        self._fresh: list[CDG] = []

    def _before(self, u: ItemId, v: ItemId) -> Any:
        i, j = self._index[u], self._index[v]
        return self._b[i, j] if i < j else self._b[j, i].Not()

    def _added(self, cdg: CDG, temporary: bool) -> None:
        lits = [self._before(v, u) for u, v in cdg.edges]
        constraint = self.model.AddBoolOr(lits)
        if temporary:
            guard = self.model.NewBoolVar(f"tmp{len(self._guards)}")
            constraint.OnlyEnforceIf(guard)
            self._guards.append(guard)
        self._fresh.append(cdg)

    def _cleared(self) -> None:
        for guard in self._guards:
            self.model.Add(guard == 0)
        self._guards.clear()

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        self.model.ClearAssumptions()
        self.model.AddAssumptions(self._guards)
        status, solver = run_cpsat(self.model, deadline=deadline_after(time_limit))
        if status == "infeasible":
            return None
        if status not in ("optimal", "feasible"):
            raise TimeLimitReached(float(time_limit or 0.0), dict(self.stats))
        n = len(self.items)
        wins = [0] * n
        for (i, j), var in self._b.items():
            wins[i if solver.BooleanValue(var) else j] += 1
        order = tuple(self.items[x] for x in sorted(range(n), key=lambda x: -wins[x]))
        self.model.ClearHints()
        for (i, j), var in self._b.items():
            self.model.AddHint(var, solver.BooleanValue(var))
        self._fresh.clear()
        cdgs = self.cdgs + self.temporary
        prefix = shortest_dead_prefix(cdgs, order)
        return Counterexample(order, prefix, precedences_for_prefix(cdgs, prefix))


class RecursivePlainSession(CoverageSession):
    """Plain coverage with Alg. 1 (``recursive``): its integer graphs and its memo kept across rounds.

    The search state (:class:`~anyorder.certify.recursive._Search`) grows a
    CDG at a time instead of being rebuilt, and every prefix a search proved
    covered (:class:`~anyorder.certify.recursive.Memo`) is skipped by later
    searches: adding plans keeps it covered.  Temporary CDGs are appended and
    popped again; what is learnt while they are present is forgotten with them.
    """

    def __init__(self, items: Sequence[ItemId]) -> None:
        super().__init__(items, "recursive")
        from anyorder.certify.recursive import Memo, _Search

        self._search = _Search(self.items, [])
        self._memo = Memo()
        self._temporary = 0

    def _added(self, cdg: CDG, temporary: bool) -> None:
        if not temporary and self._temporary:  # keep the temporary CDGs last, so they can be popped
            for _ in range(self._temporary):
                self._search.pop()
            self._search.add(cdg)
            for g in self.temporary:
                self._search.add(g)
            self._memo.forget_temporary()  # learnt with the temporaries present; recomputed cheaply
            return
        self._search.add(cdg)
        self._temporary += temporary
        self._memo.learning_temporary = self._temporary > 0

    def _cleared(self) -> None:
        for _ in range(self._temporary):
            self._search.pop()
        self._temporary = 0
        self._memo.forget_temporary()
        self._memo.learning_temporary = False

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        from anyorder.certify.recursive import _run
        from anyorder.orders import counterexample_from_prefix

        deadline = deadline_after(time_limit)
        stats: dict[str, int] = {"calls": 0, "max_depth": 0, "pruned_singletons": 0}
        prefix = _run(self._search, stats, deadline, time_limit, "fewest-roots", self._memo)
        self.stats["memo_hits"] = self.stats.get("memo_hits", 0) + stats.get("memo_hits", 0)
        self.stats["memo_prefixes"] = len(self._memo.kept)
        if prefix is None:
            return None
        return counterexample_from_prefix(self.items, self.cdgs + self.temporary, [self.items[i] for i in prefix])


class SatBufferSession(CoverageSession):
    """k-buffered coverage (no classes): an exact search or one live CaDiCaL solver, kept across rounds.

    Three ways to answer (``encoding``): ``"search"`` (the default up to
    :data:`~anyorder.encodings.buffered_sets.MAX_SET_ITEMS` items), the
    depth-first search along the chain of arrival sets of
    :mod:`anyorder.certify.chain_search` with its memo of dead states;
    ``"sets"``, CaDiCaL on the chain of arrival sets of
    :mod:`anyorder.encodings.buffered_sets` with one clause per plan;
    ``"times"`` (the default above that), CaDiCaL on the time-indexed formula of
    :mod:`anyorder.encodings.buffered` with one block of variables per plan.
    Each answer is checked against every plan at once (all must overflow, the
    prefix is the latest first overflow: :class:`BlockedCountTable` from the
    same per-set counts with ``"search"`` and ``"sets"``, :class:`OverflowTable` with
    ``"times"``), so a round costs a few array operations beyond the answer, not
    a Python pass per plan; the plans added since the last answer are checked
    once more on their own with :func:`~anyorder.compat.buffer_compatible`.
    """

    def __init__(
        self, items: Sequence[ItemId], buffer: int, *, solver: str = "cadical195", encoding: str | None = None
    ) -> None:
        super().__init__(items, "sat", buffer=buffer)
        from anyorder.certify.chain_search import ChainSearch
        from anyorder.certify.overflow import MAX_ITEMS, BlockedCountTable, OverflowTable
        from anyorder.encodings.buffered import BufferedCnf
        from anyorder.encodings.buffered_sets import MAX_SET_ITEMS, SetChainCnf

        if encoding is None:
            encoding = "search" if len(self.items) <= MAX_SET_ITEMS else "times"
        if encoding not in BUFFER_ENCODINGS:
            raise InputError(f"unknown buffer encoding {encoding!r} (choose from {', '.join(BUFFER_ENCODINGS)})")
        if encoding in ("search", "sets") and len(self.items) > MAX_SET_ITEMS:
            raise InputError(f"the {encoding!r} buffer encoding holds at most {MAX_SET_ITEMS} items")
        self.encoding = encoding
        self._table: BlockedCountTable | OverflowTable | None
        self._search: ChainSearch | None = None
        self._run: SatRun | None = None
        if encoding == "search":
            self._search = ChainSearch(len(self.items), buffer)
            self._table = BlockedCountTable(self.items)
        elif encoding == "sets":
            self._cnf: SetChainCnf | BufferedCnf = SetChainCnf(self.items, buffer)
            self._table = BlockedCountTable(self.items)
        else:
            self._cnf = BufferedCnf(self.items, buffer)
            self._table = OverflowTable(self.items) if len(self.items) <= MAX_ITEMS else None
        if self._search is None:
            self._run = SatRun(self._cnf.base, solver=solver, record=False)
        self._temporary_bits: list[int] = []  # the search's bits of the temporary plans
        self._temporary_rows: list[Any] = []  # the table's rows of the temporary plans, which stay last
        self._fresh: list[tuple[CDG, bool]] = []  # added since the last answer: checked against it on their own
        self._guards: list[int] = []
        self._plans = 0

    def _row(self, cdg: CDG) -> tuple[list[list[int]], list[int], Any]:
        """The plan's clauses, its selectors and its row of the overflow table."""
        from anyorder.encodings.buffered_sets import SetChainCnf, ancestor_masks, blocked_counts

        if self._search is not None or isinstance(self._cnf, SetChainCnf):
            counts = blocked_counts(ancestor_masks(self.items, cdg), len(self.items))
            selectors = [] if self._search is not None else self._cnf.selectors(counts)  # the search has no CNF
            return [], selectors, counts
        clauses, selectors = self._cnf.plan_block(self._plans, cdg)
        return clauses, selectors, cdg

    def _added(self, cdg: CDG, temporary: bool) -> None:
        clauses, selectors, row = self._row(cdg)
        self._plans += 1
        self._fresh.append((cdg, temporary))
        if self._search is not None:
            bit = self._search.add(row)
            if temporary:
                self._temporary_bits.append(bit)
                self._temporary_rows.append(row)
        else:
            assert self._run is not None
            if temporary:
                guard = self._cnf.pool.id(("tmp", self._plans))
                self._guards.append(guard)
                selectors = [*selectors, -guard]
                self._temporary_rows.append(row)
            self._run.add_clauses([*clauses, selectors])
        if self._table is not None:
            if not temporary and self.temporary:  # the table keeps its rows in cdgs + temporary order
                self._table.truncate(len(self.cdgs) - 1)
                for r in [row, *self._temporary_rows]:
                    self._table.add(r)
            else:
                self._table.add(row)

    def _cleared(self) -> None:
        if self._search is not None:
            self._search.drop(self._temporary_bits)
            self._temporary_bits.clear()
        else:
            assert self._run is not None
            self._run.add_clauses([[-g] for g in self._guards])
        self._guards.clear()
        self._temporary_rows.clear()
        self._fresh = [(g, temporary) for g, temporary in self._fresh if not temporary]
        if self._table is not None:
            self._table.truncate(len(self.cdgs))

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        from anyorder.certify.chain_search import SearchInterrupted
        from anyorder.certify.variants import buffered_counterexample
        from anyorder.compat import buffer_compatible

        if self._search is not None:
            try:
                found = self._search.find(deadline_after(time_limit))
            except SearchInterrupted:
                raise TimeLimitReached(float(time_limit or 0.0), dict(self.stats)) from None
            if found is None:
                return None
            order = tuple(self.items[i] for i in found)
        else:
            assert self._run is not None
            answer = self._run.solve(self._guards, deadline_after(time_limit))
            if answer is None:
                raise TimeLimitReached(float(time_limit or 0.0), dict(self.stats))
            if not answer:
                return None
            try:
                order = self._cnf.decode(self._run.model)  # type: ignore[arg-type]
            except ValueError as exc:
                raise InvalidCounterexample(str(exc)) from None
        if len(order) != len(self.items) or set(order) != set(self.items):
            raise InvalidCounterexample("the solver's model does not form an arrival order")
        if self._table is None:
            return buffered_counterexample(self.items, self.cdgs + self.temporary, self.buffer, order)
        fresh, self._fresh = self._fresh, []
        for g, _ in fresh:  # a check independent of the table: the plans just added overflow
            if buffer_compatible(order, g, self.buffer).compatible:
                raise InvalidCounterexample("the solver's order is buffer-compatible with a CDG just added")
        times = self._table.overflow_times(order, self.buffer)
        if not times.all():
            raise InvalidCounterexample(f"order is buffer-compatible with CDG {int(times.argmin())}")
        return Counterexample(order, order[: int(times.max(initial=0))])

    def close(self) -> None:
        if self._run is not None:
            self._run.close()


class ClassStringSession(CoverageSession):
    """Classes (with or without a buffer), ``sat`` or ``cpsat``: the outer string solver kept, blocks kept.

    A prefix is blocked only when a permanent plan covers every string that
    starts with it, which stays true as plans are added.  The plan-state
    machine grows a plan at a time; a proposal is followed through the newest
    plans first and each further plan only as far as the shortest covering
    prefix found so far, and an uncovered proposal's witness prefix is the
    latest of the plans' failure times read off the same walk.  With temporary
    CDGs present a call answers through a fresh engine run (their blocks would
    not outlive them).
    """

    def __init__(self, items: Sequence[ItemId], engine: str, buffer: int, classes: Mapping[ItemId, str]) -> None:
        super().__init__(items, engine, buffer=buffer, classes=classes)
        from anyorder.certify.class_strings import CpsatClassStrings, PysatClassStrings
        from anyorder.certify.recursive_classes import ClassMachine

        self._machine = ClassMachine(self.items, [], self.classes, buffer)  # type: ignore[arg-type]
        counts = self._machine.start_counts()
        self._outer = PysatClassStrings(counts) if engine == "sat" else CpsatClassStrings(counts)
        self._covered = False  # some plan covers every string from the start
        self._fresh: list[CDG] = []
        self.stats["proposals"] = 0

    def _added(self, cdg: CDG, temporary: bool) -> None:
        if temporary:
            return
        machine = self._machine
        machine.add(cdg)
        self._fresh.append(cdg)
        start = machine.clean((len(machine.graphs) - 1, 0, 0))
        self._covered = self._covered or machine.succeeds(start)

    def _solve(self, time_limit: float | None) -> Counterexample | None:
        from anyorder.compat import class_compatible, realise_class_string

        if self.temporary:
            return super()._solve(time_limit)
        assert self.classes is not None
        if self._covered:
            return None
        machine = self._machine
        plans = range(len(machine.graphs) - 1, -1, -1)
        deadline = deadline_after(time_limit)
        while True:
            left = remaining(deadline)
            if left is not None and left <= 0:
                raise TimeLimitReached(float(time_limit or 0.0), dict(self.stats))
            string = self._outer.propose(left)
            if string is None:
                return None
            self.stats["proposals"] += 1
            shortest: int | None = None
            failed = 0
            for i in plans:
                covered, t = machine.trace(string, i, shortest)
                if covered:
                    shortest = t
                elif shortest is None:
                    failed = max(failed, t or 0)
            if shortest is not None:
                self._outer.block(string[:shortest])
                continue
            names = tuple(machine.class_names[c] for c in string)
            order = tuple(realise_class_string(names, self.items, self.classes))
            fresh, self._fresh = self._fresh, []
            for g in fresh:  # a cheap guard against slips: the plans added since the last answer fail it
                check = class_compatible(names, g, self.classes, buffer=self.buffer)
                if check.compatible or (check.failed_at or 0) > failed:
                    raise InvalidCounterexample("a plan just added realises the proposed class string")
            return Counterexample(order, order[:failed], (), names)

    def close(self) -> None:
        self._outer.close()


def open_session(
    items: Sequence[ItemId],
    engine: str = "sat",
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
) -> CoverageSession:
    """The best session for an engine and a variant (module docstring).

    Examples
    --------
    >>> open_session(("a", "b"), "sat").__class__.__name__
    'SatPlainSession'
    >>> open_session(("a", "b"), "recursive", buffer=1).__class__.__name__
    'CoverageSession'
    """
    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
    if classes is not None:
        if engine in ("sat", "cpsat"):
            return ClassStringSession(items, engine, buffer, classes)
        return CoverageSession(items, engine, buffer=buffer, classes=classes)
    if buffer:
        if engine == "sat":
            return SatBufferSession(items, buffer)
        return CoverageSession(items, engine, buffer=buffer)
    if engine == "sat":
        return SatPlainSession(items)
    if engine == "cpsat" and len(items) <= FULL_TRANSITIVITY_ITEMS:
        return CpsatPlainSession(items)
    if engine == "recursive":
        return RecursivePlainSession(items)
    return CoverageSession(items, engine)

