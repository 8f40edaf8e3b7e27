"""The outer loop of the solver-backed class route: propose class strings, block covered prefixes.

:mod:`anyorder.encodings.classes` translates "a class string not yet blocked"
into a CNF and a CP-SAT model; the two proposers here run them with the one
solver runner (:mod:`anyorder.certify.runner`) and have the same methods:
:class:`PysatClassStrings` (incremental, clauses added to a live solver) and
:class:`CpsatClassStrings` (the CP-SAT model is re-solved after each new clause).
"""

from __future__ import annotations

from collections.abc import Sequence

from anyorder.certify.runner import SatRun, run_cpsat
from anyorder.deadline import deadline_after
from anyorder.encodings.classes import block_prefix_clause, class_string_cnf, class_string_cpsat, decode_class_string
from anyorder.errors import TimeLimitReached


class PysatClassStrings:
    """Propose class strings with a PySAT solver; block covered prefixes.

    Parameters
    ----------
    counts : sequence of int
        Items per class (class indices 0 .. len(counts) - 1).
    solver : str
        A PySAT solver name (``anyorder.certify.runner.SAT_SOLVERS``).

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

    def __init__(self, counts: Sequence[int], solver: str = "glucose4") -> None:
        self.counts = tuple(counts)
        cnf, self.pool = class_string_cnf(counts)
        self.run = SatRun(cnf.clauses, solver=solver)
        self.size = {"variables": self.pool.top, "clauses": len(cnf.clauses)}
        self.blocked = 0

    def propose(self, time_limit: float | None) -> tuple[int, ...] | None:
        """A string not yet blocked, or None when every string is blocked."""
        sat = self.run.solve(deadline=deadline_after(time_limit))
        if sat is None:
            raise TimeLimitReached(time_limit or 0.0, {"blocked": self.blocked})
        if not sat:
            return None
        return decode_class_string({lit for lit in self.run.model or () if lit > 0}, self.pool, self.counts)

    def block(self, prefix: Sequence[int]) -> None:
        """Exclude every string that starts with ``prefix``."""
        self.blocked += 1
        self.run.add_clauses([block_prefix_clause(self.pool, prefix)])

    def close(self) -> None:
        """Free the solver."""
        self.run.close()


class CpsatClassStrings:
    """Propose class strings with CP-SAT.

    Examples
    --------
    >>> outer = CpsatClassStrings([1, 1])
    >>> outer.block(outer.propose(None)[:1]); outer.block(outer.propose(None)[:1])
    >>> outer.propose(None) is None
    True
    """

    def __init__(self, counts: Sequence[int]) -> None:
        self.counts = tuple(counts)
        self.n = sum(counts)
        self.model, self.x = class_string_cpsat(counts)
        self.size = {"variables": len(self.x), "constraints": self.n + len(counts)}
        self.blocked = 0

    def propose(self, time_limit: float | None) -> tuple[int, ...] | None:
        """A string not yet blocked, or None when every string is blocked."""
        status, solver = run_cpsat(self.model, deadline=deadline_after(time_limit))
        if status == "infeasible":
            return None
        if status not in ("optimal", "feasible"):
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
