"""The outer formulas of the SAT-backed class route: class strings as models.

An outer model proposes one class string, i.e. one multiset permutation of the
items' classes: Boolean ``("cls", j, c)`` says position j holds class c, with
exactly one class per position and exactly ``count(c)`` positions per class.
The caller checks the proposal against every plan and, when some plan covers
every string that starts with ``s[:t]``, blocks that whole prefix with the
clause ``OR_{j < t} not cls(j, s[j])``.  Only covered strings are ever blocked,
so the loop is exact: the formula becomes unsatisfiable iff every class string
is covered.

Two interchangeable back ends with the same methods: :class:`PysatClassStrings`
(incremental, clauses added to a live solver) and :class:`CpsatClassStrings`
(the CP-SAT model is re-solved after each new clause).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

from pysat.card import CardEnc, EncType
from pysat.formula import CNF, IDPool
from pysat.solvers import Solver

from anyorder.errors import TimeLimitReached


def class_string_cnf(counts: Sequence[int]) -> tuple[CNF, IDPool]:
    """The CNF whose models are the strings with ``counts[c]`` letters of class c.

    Examples
    --------
    >>> cnf, pool = class_string_cnf([2, 1])
    >>> from pysat.solvers import Solver
    >>> with Solver(name="g4", bootstrap_with=cnf.clauses) as s:
    ...     sum(1 for _ in s.enum_models())
    3
    """
    n = sum(counts)
    pool = IDPool()
    cnf = CNF()
    for j in range(n):
        lits = [pool.id(("cls", j, c)) for c in range(len(counts))]
        cnf.extend(CardEnc.equals(lits, 1, vpool=pool, encoding=EncType.seqcounter).clauses)
    for c, count in enumerate(counts):
        lits = [pool.id(("cls", j, c)) for j in range(n)]
        cnf.extend(CardEnc.equals(lits, count, vpool=pool, encoding=EncType.seqcounter).clauses)
    return cnf, pool


class PysatClassStrings:
    """Propose class strings with a PySAT solver; block covered prefixes.

    Parameters
    ----------
    counts : sequence of int
        Items per class (class indices 0 .. len(counts) - 1).
    solver : str
        A PySAT solver name (an interruptible one, for the time limit).

    Examples
    --------
    >>> outer = PysatClassStrings([1, 1])
    >>> s = outer.propose(None)
    >>> outer.block(s[:1]); outer.propose(None) != s
    True
    >>> outer.block(outer.propose(None)[:1]); outer.propose(None) is None
    True
    >>> outer.close()
    """

    def __init__(self, counts: Sequence[int], solver: str = "g4") -> None:
        self.counts = tuple(counts)
        self.n = sum(counts)
        cnf, self.pool = class_string_cnf(counts)
        self.solver = Solver(name=solver, bootstrap_with=cnf.clauses)
        self.size = {"variables": self.pool.top, "clauses": len(cnf.clauses)}
        self.blocked = 0

    def propose(self, time_limit: float | None) -> tuple[int, ...] | None:
        """A string not yet blocked, or None when every string is blocked."""
        if time_limit is None:
            sat = self.solver.solve()
        else:
            timer = threading.Timer(max(time_limit, 0.0), self.solver.interrupt)
            timer.start()
            try:
                sat = self.solver.solve_limited(expect_interrupt=True)
            finally:
                timer.cancel()
                self.solver.clear_interrupt()
            if sat is None:
                raise TimeLimitReached(time_limit, {"blocked": self.blocked})
        if not sat:
            return None
        true = {lit for lit in self.solver.get_model() if lit > 0}
        out = []
        for j in range(self.n):
            out.append(next(c for c in range(len(self.counts)) if self.pool.id(("cls", j, c)) in true))
        return tuple(out)

    def block(self, prefix: Sequence[int]) -> None:
        """Exclude every string that starts with ``prefix``."""
        self.blocked += 1
        self.solver.add_clause([-self.pool.id(("cls", j, c)) for j, c in enumerate(prefix)])

    def close(self) -> None:
        """Free the solver."""
        self.solver.delete()


class CpsatClassStrings:
    """Propose class strings with CP-SAT (one-hot Booleans, ``AddExactlyOne``, linear counts).

    Examples
    --------
    >>> outer = CpsatClassStrings([1, 1])
    >>> outer.block(outer.propose(None)[:1]); outer.block(outer.propose(None)[:1])
    >>> outer.propose(None) is None
    True
    """

    def __init__(self, counts: Sequence[int]) -> None:
        from ortools.sat.python import cp_model

        self._cp = cp_model
        self.counts = tuple(counts)
        self.n = sum(counts)
        self.model = cp_model.CpModel()
        self.x = {
            (j, c): self.model.NewBoolVar(f"cls[{j},{c}]") for j in range(self.n) for c in range(len(counts))
        }
        for j in range(self.n):
            self.model.AddExactlyOne(self.x[j, c] for c in range(len(counts)))
        for c, count in enumerate(counts):
            self.model.Add(sum(self.x[j, c] for j in range(self.n)) == count)
        self.size = {"variables": len(self.x), "constraints": self.n + len(counts)}
        self.blocked = 0

    def propose(self, time_limit: float | None) -> tuple[int, ...] | None:
        """A string not yet blocked, or None when every string is blocked."""
        solver = self._cp.CpSolver()
        solver.parameters.num_workers = 1
        if time_limit is not None:
            solver.parameters.max_time_in_seconds = max(time_limit, 0.001)
        status = solver.Solve(self.model)
        if status == self._cp.INFEASIBLE:
            return None
        if status not in (self._cp.OPTIMAL, self._cp.FEASIBLE):
            raise TimeLimitReached(time_limit or 0.0, {"blocked": self.blocked})
        return tuple(
            next(c for c in range(len(self.counts)) if solver.BooleanValue(self.x[j, c])) for j in range(self.n)
        )

    def block(self, prefix: Sequence[int]) -> None:
        """Exclude every string that starts with ``prefix``."""
        self.blocked += 1
        self.model.AddBoolOr([self.x[j, c].Not() for j, c in enumerate(prefix)])

    def close(self) -> None:
        """Nothing to free (kept for symmetry with :class:`PysatClassStrings`)."""
