"""k-buffered coverage -> CNF (PySAT) and -> CP-SAT.

The question encoded is the complement of coverage: *is there an arrival order
that overflows the greedy buffer of every plan?*  A model is such an order.

Variables (PySAT names are domain tuples in an :class:`~pysat.formula.IDPool`):

``("pos", v, j)``
    item v arrives at position j (0-based); exactly one per item and per position.
``("arr", v, t)``, 1 <= t <= n - 1
    v is among the first t arrivals: ``arr(v, 1) <-> pos(v, 0)``,
    ``arr(v, t + 1) <-> arr(v, t) or pos(v, t)``.
``("blk", i, v, t)``, k + 1 <= t <= n - 1, v with an ancestor in plan i
    v waits in plan i's buffer after t arrivals: ``blk -> arr(v, t)`` and
    ``blk -> OR_{u ancestor of v} not arr(u, t)`` (ancestors: the transitive
    closure of the CDG).  Only this direction is needed: the encoding asks for
    *at least* k + 1 waiting items.
``("sel", i, t)``
    plan i overflows after t arrivals: ``sel -> atleast_{k+1} blk(i, ., t)``
    (a sequential counter, each clause guarded by ``not sel``), and
    ``OR_t sel(i, t)`` for every plan.

Sizes (n items, m plans, k buffer, ``T = n - 1 - k`` overflow times, ``d_i``
items with an ancestor in plan i, ``a_i`` ancestor pairs): ``n^2`` position and
``n (n - 1)`` arrival variables, ``sum_i T d_i`` waiting and ``m T`` selector
variables, plus ``O(sum_i T d_i k)`` counter auxiliaries; clauses
``O(n^2)`` for the permutation (sequential counters), ``3 n (n - 2) + 2 n`` for
arrivals, ``2 sum_i T d_i`` for waiting (total width ``sum_i T (3 d_i + a_i)``),
``O(sum_i T d_i k)`` for the counters (see ``docs/encodings-variants.md``).
The CP-SAT model has the same Booleans with ``AddExactlyOne``, linear arrival
definitions and enforced linear ``>= k + 1`` constraints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pysat.card import CardEnc, EncType
from pysat.formula import CNF, IDPool

from anyorder.model import CDG, ItemId

def _overflow_candidates(cdg: CDG, items: Sequence[ItemId]) -> list[tuple[ItemId, list[ItemId]]]:
    """Items that can wait in the buffer, with their ancestors (in item order)."""
    return [(v, sorted(cdg.ancestors[v], key=items.index)) for v in items if cdg.ancestors[v]]


class BufferedCnf:
    """The formula of :func:`buffered_cnf` built a plan at a time (for a live solver).

    Parameters
    ----------
    items : sequence of str
        The item ids.
    k : int
        Buffer capacity.

    Attributes
    ----------
    pool : IDPool
        Variable names (module docstring).
    base : list of list of int
        The permutation and arrival clauses.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> cnf = BufferedCnf(items, 1)
    >>> clauses, selectors = cnf.plan_block(0, CDG(items, [("a", "b"), ("a", "c")]))
    >>> len(selectors)  # b and c can wait after 2 arrivals
    1
    """

    def __init__(self, items: Sequence[ItemId], k: int) -> None:
        self.items = tuple(items)
        self.k = k
        n = len(self.items)
        self.pool = pool = IDPool()
        base: list[list[int]] = []
        self.pos = pos = {(v, j): pool.id(("pos", v, j)) for v in self.items for j in range(n)}
        for v in self.items:
            base.extend(CardEnc.equals([pos[v, j] for j in range(n)], 1, vpool=pool, encoding=EncType.seqcounter).clauses)
        for j in range(n):
            base.extend(CardEnc.equals([pos[v, j] for v in self.items], 1, vpool=pool,
                                       encoding=EncType.seqcounter).clauses)
        self.arr = arr = {}
        for v in self.items:
            for t in range(1, n):
                arr[v, t] = pool.id(("arr", v, t))
            if n > 1:
                base.append([-arr[v, 1], pos[v, 0]])
                base.append([arr[v, 1], -pos[v, 0]])
            for t in range(1, n - 1):
                base.append([-arr[v, t + 1], arr[v, t], pos[v, t]])
                base.append([-arr[v, t], arr[v, t + 1]])
                base.append([-pos[v, t], arr[v, t + 1]])
        self.base = base

    def plan_block(self, i: int, g: CDG) -> tuple[list[list[int]], list[int]]:
        """Plan ``i``'s clauses and its selectors (the clause ``OR selectors``, empty if it never overflows)."""
        pool, arr, k = self.pool, self.arr, self.k
        candidates = _overflow_candidates(g, self.items)
        clauses: list[list[int]] = []
        selectors = []
        if len(candidates) > k:
            for t in range(k + 1, len(self.items)):
                sel = pool.id(("sel", i, t))
                selectors.append(sel)
                waiting = []
                for v, before in candidates:
                    b = pool.id(("blk", i, v, t))
                    waiting.append(b)
                    clauses.append([-b, arr[v, t]])
                    clauses.append([-b] + [-arr[u, t] for u in before])
                counter = CardEnc.atleast(waiting, k + 1, vpool=pool, encoding=EncType.seqcounter)
                for clause in counter.clauses:
                    clauses.append([-sel, *clause])
        return clauses, selectors

    def decode(self, model: Sequence[int]) -> tuple[ItemId, ...]:
        """The arrival order of a model."""
        true = {lit for lit in model if lit > 0}
        slots: list[ItemId | None] = [None] * len(self.items)
        for (v, j), var in self.pos.items():
            if var in true:
                slots[j] = v
        return tuple(v for v in slots if v is not None)


def buffered_cnf(
    items: Sequence[ItemId], cdgs: Sequence[CDG], k: int
) -> tuple[CNF, Callable[[Sequence[int]], tuple[ItemId, ...]]]:
    """The CNF of "some arrival order overflows every plan's k-buffer".

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        One per plan.
    k : int
        Buffer capacity.

    Returns
    -------
    (CNF, decoder)
        The formula, satisfiable iff the plans do not cover every arrival order,
        and a function mapping a model (list of signed ints) to the arrival order.

    Examples
    --------
    >>> from pysat.solvers import Solver
    >>> items = ("a", "b", "c")
    >>> cnf, decode = buffered_cnf(items, [CDG(items, [("a", "b"), ("a", "c")])], 1)
    >>> with Solver(name="g4", bootstrap_with=cnf.clauses) as s:
    ...     s.solve(), decode(s.get_model())[0] != "a"
    (True, True)
    """
    builder = BufferedCnf(items, k)
    cnf = CNF()
    cnf.extend(builder.base)
    for i, g in enumerate(cdgs):
        clauses, selectors = builder.plan_block(i, g)
        cnf.extend(clauses)
        cnf.append(selectors)  # empty when plan i can never overflow: then unsatisfiable
    return cnf, builder.decode


def buffered_cpsat(items: Sequence[ItemId], cdgs: Sequence[CDG], k: int):  # type: ignore[no-untyped-def]
    """The CP-SAT model of "some arrival order overflows every plan's k-buffer".

    Returns
    -------
    (CpModel, decoder)
        The model (feasible iff not covered) and a function mapping a solved
        ``CpSolver`` to the arrival order.

    Examples
    --------
    >>> from ortools.sat.python import cp_model
    >>> items = ("a", "b", "c")
    >>> model, decode = buffered_cpsat(items, [CDG(items, [("a", "b"), ("a", "c")])], 2)
    >>> cp_model.CpSolver().Solve(model) == cp_model.INFEASIBLE
    True
    """
    from ortools.sat.python import cp_model

    items = tuple(items)
    n = len(items)
    model = cp_model.CpModel()
    pos = {(v, j): model.NewBoolVar(f"pos[{v},{j}]") for v in items for j in range(n)}
    for v in items:
        model.AddExactlyOne(pos[v, j] for j in range(n))
    for j in range(n):
        model.AddExactlyOne(pos[v, j] for v in items)
    arr = {}
    for v in items:
        for t in range(1, n):
            arr[v, t] = model.NewBoolVar(f"arr[{v},{t}]")
            model.Add(arr[v, t] == sum(pos[v, j] for j in range(t)))
    for i, g in enumerate(cdgs):
        candidates = _overflow_candidates(g, items)
        selectors = []
        if len(candidates) > k:
            for t in range(k + 1, n):
                sel = model.NewBoolVar(f"sel[{i},{t}]")
                selectors.append(sel)
                waiting = []
                for v, before in candidates:
                    b = model.NewBoolVar(f"blk[{i},{v},{t}]")
                    waiting.append(b)
                    model.AddImplication(b, arr[v, t])
                    model.AddBoolOr([arr[u, t].Not() for u in before]).OnlyEnforceIf(b)
                model.Add(sum(waiting) >= k + 1).OnlyEnforceIf(sel)
        model.AddBoolOr(selectors)  # empty when plan i can never overflow: then infeasible

    def decode(solver: object) -> tuple[ItemId, ...]:
        slots: list[ItemId | None] = [None] * n
        for (v, j), var in pos.items():
            if solver.BooleanValue(var):  # type: ignore[attr-defined]
                slots[j] = v
        return tuple(v for v in slots if v is not None)

    return model, decode
