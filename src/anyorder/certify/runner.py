"""The one solver runner: PySAT with deadline, interruption, proof logging and count minimisation; CP-SAT.

Every engine that solves a formula runs it here (the coverage engines of
:mod:`anyorder.certify.solvers`, the buffered and class variants, the proof
generator), so a time limit, an interrupted call and a DRUP log behave the
same everywhere.  Nothing here knows what the variables mean: the pure
translations of :mod:`anyorder.encodings` build the formulas and decode models.

Examples
--------
>>> with SatRun([[1, 2], [-1, 2], [1, -2]]) as run:
...     run.solve(), run.model
(True, [1, 2])
>>> with SatRun([[1], [-1]], proof=True) as run:
...     run.solve(), "0" in run.proof()
(False, True)
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pysat.card import ITotalizer
from pysat.solvers import Solver

from anyorder.deadline import interrupt_at, now, remaining
from anyorder.errors import InputError

SAT_SOLVERS = ("cadical195", "cadical153", "glucose4", "glucose42", "lingeling", "maplechrono", "minisat22")
PROOF_SOLVERS = ("cadical195", "cadical153", "glucose4", "glucose42", "lingeling")
PROOF_FORMAT = "anyorder-drup/1"


class SatRun:
    """One incremental PySAT solver, with a deadline on every call.

    Parameters
    ----------
    clauses : iterable of list of int
        The formula (DIMACS literals).
    solver : str
        A PySAT solver name, see ``SAT_SOLVERS``.
    proof : bool
        Log a DRUP proof (solvers in ``PROOF_SOLVERS``).
    record : bool
        Keep a copy of every clause in ``clauses`` (False: the solver's copy
        only, for long incremental runs).

    Attributes
    ----------
    model : list of int or None
        The last model found.
    calls : int
        Number of ``solve`` calls.
    solve_seconds : float
        Time spent inside the solver.

    Examples
    --------
    >>> with SatRun([[1, 2]], solver="glucose4") as run:
    ...     run.solve(assumptions=[-1]), run.solve(assumptions=[-1, -2]), run.core()
    (True, False, [-2, -1])
    """

    def __init__(
        self, clauses: Iterable[Sequence[int]], *, solver: str = "cadical195", proof: bool = False, record: bool = True
    ) -> None:
        if solver not in SAT_SOLVERS:
            raise InputError(f"unknown SAT solver {solver!r} (choose from {', '.join(SAT_SOLVERS)})")
        if proof and solver not in PROOF_SOLVERS:
            raise InputError(f"SAT solver {solver!r} cannot log proofs (choose from {', '.join(PROOF_SOLVERS)})")
        self.name = solver
        self._solver = Solver(name=solver, with_proof=proof)
        self.record = record
        self.clauses: list[list[int]] = [list(c) for c in clauses]
        self._solver.append_formula(self.clauses)
        if not record:
            self.clauses = []
        self.model: list[int] | None = None
        self.calls = 0
        self.cuts = 0
        self.solve_seconds = 0.0

    def add_clauses(self, clauses: Iterable[Sequence[int]]) -> None:
        """Add clauses for the next calls (kept in ``clauses``, the formula as solved)."""
        new = [list(c) for c in clauses]
        if self.record:
            self.clauses.extend(new)
        self._solver.append_formula(new)

    def solve_refined(
        self,
        refine: Callable[[list[int]], list[list[int]]] | None,
        assumptions: Sequence[int] = (),
        deadline: float | None = None,
    ) -> bool | None:
        """:meth:`solve`, then while ``refine(model)`` returns clauses, add them and solve again.

        This is the lazy-cut loop: ``refine`` returns the constraints a model
        breaks (an empty list accepts it).  Cuts are counted in ``cuts``.
        """
        while True:
            answer = self.solve(assumptions, deadline)
            if not answer or refine is None:
                return answer
            cuts = refine(self.model)  # type: ignore[arg-type]
            if not cuts:
                return True
            self.cuts += len(cuts)
            self.add_clauses(cuts)

    def solve(self, assumptions: Sequence[int] = (), deadline: float | None = None) -> bool | None:
        """Solve under ``assumptions``; None when ``deadline`` passes first.

        Solvers that can be interrupted get a watcher thread that interrupts them
        at the deadline on the limit clock (:func:`~anyorder.deadline.interrupt_at`,
        ``solve_limited(expect_interrupt=True)``); CaDiCaL,
        which cannot, runs in conflict-budget slices with the clock checked
        between them (learnt clauses persist across slices).
        """
        left = remaining(deadline)
        if left is not None and left <= 0:
            return None
        self.calls += 1
        start = time.perf_counter()
        try:
            if left is None:
                answer: bool | None = self._solver.solve(assumptions=list(assumptions))
            elif self.name.startswith("cadical"):
                answer = self._solve_in_slices(assumptions, deadline)  # type: ignore[arg-type]
            else:
                try:
                    with interrupt_at(deadline, self._solver.interrupt):
                        answer = self._solver.solve_limited(assumptions=list(assumptions), expect_interrupt=True)
                finally:  # after the watcher has stopped, so no interrupt is left for the next call
                    self._solver.clear_interrupt()
        finally:
            self.solve_seconds += time.perf_counter() - start
        if answer:
            self.model = self._solver.get_model()
        return answer

    def _solve_in_slices(self, assumptions: Sequence[int], deadline: float) -> bool | None:
        budget = 1000
        while True:
            self._solver.conf_budget(budget)
            answer = self._solver.solve_limited(assumptions=list(assumptions))
            if answer is not None:
                return answer
            if now() >= deadline:
                return None
            budget = min(2 * budget, 64000)

    def core(self) -> list[int]:
        """The failed assumptions of the last unsatisfiable call."""
        return list(self._solver.get_core() or [])

    def proof(self) -> list[str]:
        """The DRUP proof lines logged so far (needs ``proof=True``)."""
        return list(self._solver.get_proof() or [])

    def stats(self) -> dict[str, Any]:
        """Solver counters (conflicts, decisions, propagations, restarts) plus calls and time."""
        out: dict[str, Any] = dict(self._solver.accum_stats() or {})
        out["solver"] = self.name
        out["solve_calls"] = self.calls
        if self.cuts:
            out["cuts"] = self.cuts
        out["solve_seconds"] = round(self.solve_seconds, 6)
        return out

    def close(self) -> None:
        """Free the solver."""
        self._solver.delete()

    def __enter__(self) -> SatRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class Minimum:
    """The outcome of :func:`minimise_count`.

    Attributes
    ----------
    model : list of int
        The best model found.
    cost : int
        Its cost.
    rounds : int
        Satisfiable calls that lowered the bound.
    optimal : bool
        True when a call with bound ``cost - 1`` came back unsatisfiable (or cost is 0).
    """

    model: list[int]
    cost: int
    rounds: int
    optimal: bool


def minimise_count(
    run: SatRun,
    soft: Sequence[int],
    cost_of: Callable[[list[int]], int],
    *,
    top_id: int,
    deadline: float | None = None,
    refine: Callable[[list[int]], list[list[int]]] | None = None,
) -> Minimum:
    """Fewest true ``soft`` literals: SAT-UNSAT linear search with an incremental totalizer.

    ``run`` must already hold a model.  ``cost_of(model)`` may report less than
    the number of true soft literals when the caller can read a cheaper
    solution off a model (it must then be a real solution of that cost); the
    next bound is below it.  ``refine`` is the lazy-cut callback of
    :meth:`SatRun.solve_refined`.  Stops early, with ``optimal=False``, at the
    deadline.

    Examples
    --------
    >>> with SatRun([[1, 2], [2, 3]]) as run:
    ...     run.solve([1, 3])
    ...     best = minimise_count(run, [1, 2, 3], lambda m: sum(m[v - 1] > 0 for v in (1, 2, 3)), top_id=3)
    True
    >>> best.cost, best.optimal
    (1, True)
    """
    if run.model is None:
        raise ValueError("minimise_count needs a satisfiable run with a model")
    model = run.model
    cost = cost_of(model)
    rounds = 0
    if cost == 0 or not soft:
        return Minimum(model, cost, rounds, True)
    totalizer = ITotalizer(lits=list(soft), ubound=cost, top_id=top_id)
    run.add_clauses(totalizer.cnf.clauses)
    try:
        while cost > 0:
            # rhs[k] is true when at least k + 1 soft literals are true.
            answer = run.solve_refined(refine, [-totalizer.rhs[cost - 1]], deadline)
            if answer is None:
                return Minimum(model, cost, rounds, False)
            if not answer:
                break
            rounds += 1
            model = run.model  # type: ignore[assignment]
            cost = cost_of(model)
    finally:
        totalizer.delete()
    return Minimum(model, cost, rounds, True)


@dataclass
class CpsatOutcome:
    """The outcome of :func:`solve_cpsat`.

    Attributes
    ----------
    status : {"infeasible", "optimal", "feasible", "unknown"}
        ``optimal`` also stands for a satisfiable model without objective;
        ``feasible`` means the time limit cut the optimisation short.
    model : list of int or None
        The assignment in PySAT form.
    stats : dict
        ``branches``, ``conflicts``, ``solve_seconds``, and with an objective
        ``objective_value`` and ``objective_bound``.
    """

    status: str
    model: list[int] | None
    stats: dict[str, Any] = field(default_factory=dict)


def run_cpsat(model: Any, *, deadline: float | None = None, workers: int = 1) -> tuple[str, Any]:
    """Solve a CP-SAT model with the one set-up every engine uses.

    ``workers`` search workers, stopped at ``deadline`` on the limit clock by
    :func:`~anyorder.deadline.interrupt_at` (CP-SAT's own time limit counts wall
    seconds, which would cut a CPU limit short on a busy machine).  Returns the status (``"optimal"`` also for a model
    without objective, ``"feasible"`` when time cut an optimisation short,
    ``"infeasible"``, ``"unknown"`` when time ran out first) and the solver to
    read values from (None when the deadline had passed before the call).

    Examples
    --------
    >>> from ortools.sat.python import cp_model
    >>> m = cp_model.CpModel(); x = m.NewBoolVar("x"); _ = m.Add(x == 1)
    >>> status, solver = run_cpsat(m)
    >>> status, solver.BooleanValue(x)
    ('optimal', True)
    """
    from ortools.sat.python import cp_model

    left = remaining(deadline)
    if left is not None and left <= 0:
        return "unknown", None
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = workers
    with interrupt_at(deadline, solver.StopSearch):
        code = solver.Solve(model)
    if code == cp_model.MODEL_INVALID:
        raise RuntimeError(f"CP-SAT rejected the model: {model.Validate()}")
    names = {cp_model.OPTIMAL: "optimal", cp_model.FEASIBLE: "feasible", cp_model.INFEASIBLE: "infeasible"}
    return names.get(code, "unknown"), solver


def solve_cpsat(formula: Any, *, deadline: float | None = None, workers: int = 1) -> CpsatOutcome:
    """Solve a :class:`~anyorder.encodings.depset.CpsatFormula` with OR-Tools CP-SAT.

    Examples
    --------
    >>> from anyorder.encodings.depset import encode_depset_cpsat
    >>> from anyorder.model import CDG
    >>> formula, _ = encode_depset_cpsat(("a", "b"), [CDG(("a", "b"), [("a", "b")])])
    >>> solve_cpsat(formula).status
    'optimal'
    """
    status, solver = run_cpsat(formula.model, deadline=deadline, workers=workers)
    if solver is None:
        return CpsatOutcome("unknown", None, {"branches": 0, "conflicts": 0, "solve_seconds": 0.0})
    stats: dict[str, Any] = {
        "solver": "cp-sat",
        "workers": workers,
        "branches": solver.NumBranches(),
        "conflicts": solver.NumConflicts(),
        "solve_seconds": round(solver.WallTime(), 6),
    }
    model = None
    if status in ("optimal", "feasible"):
        model = formula.signed_model(solver)
        if formula.model.HasObjective():
            stats["objective_value"] = int(round(solver.ObjectiveValue()))
            stats["objective_bound"] = int(round(solver.BestObjectiveBound()))
    return CpsatOutcome(status, model, stats)


def proof_side_files(path: str | Path) -> tuple[Path, Path]:
    """The plain DIMACS and DRUP files written beside a proof file: same name, ``.cnf`` and ``.drup``.

    Examples
    --------
    >>> [p.name for p in proof_side_files("out/proof.json")]
    ['proof.cnf', 'proof.drup']
    """
    target = Path(path)
    if target.suffix in (".cnf", ".drup"):
        target = target.with_name(target.name + ".proof")
    return target.with_suffix(".cnf"), target.with_suffix(".drup")


def write_proof_file(
    path: str | Path,
    cnf_text: str,
    proof_lines: Sequence[str],
    meta: dict[str, Any],
) -> Path:
    """Write a refutation as one JSON object (format ``anyorder-drup/1``), and as plain DIMACS and DRUP beside it.

    The object holds ``format``, the ``meta`` keys, ``cnf`` (the DIMACS text)
    and ``drup`` (the proof text, one lemma or ``d`` deletion a line, with the
    empty clause ``0``, added at the end when the solver left it implicit),
    one key a line.  The same CNF and proof are written as the files of
    :func:`proof_side_files`, which standard checkers read
    (``drat-trim proof.cnf proof.drup``).
    Each file is written to a temporary file beside it and renamed into place.
    """
    target = Path(path)
    lines = list(proof_lines)
    if not any(line.strip() == "0" for line in lines):
        lines.append("0")
    drup = "\n".join(lines) + "\n"
    body = {"format": PROOF_FORMAT, **meta, "cnf": cnf_text, "drup": drup}
    entries = (f" {json.dumps(k)}: {json.dumps(v)}" for k, v in body.items())
    cnf_path, drup_path = proof_side_files(target)
    for where, text in ((cnf_path, cnf_text), (drup_path, drup), (target, "{\n" + ",\n".join(entries) + "\n}\n")):
        _write_atomically(where, text)
    return target


def _write_atomically(target: Path, text: str) -> None:
    tmp: Path | None = None
    try:
        with tempfile.NamedTemporaryFile(
            "w", encoding="utf-8", dir=target.parent, prefix=f".{target.name}.", suffix=".tmp", delete=False
        ) as out:
            tmp = Path(out.name)
            out.write(text)
        tmp.replace(target)
    except OSError as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise InputError(f"cannot write the proof to {str(target)!r}: {exc.strerror or exc}") from None
