"""The ``sat`` and ``cpsat`` coverage engines: encode, solve, decode, minimise, prove.

Both build the formula of :mod:`anyorder.encodings.depset` (chordal sparse
transitivity by default) and run it with :mod:`anyorder.certify.runner`.
Unsatisfiable means covered; a model decodes to a counterexample.  With
``minimize`` the formula carries selectors and the engines look for the fewest
must-precede pairs or the fewest heads (the shortest killing prefix), proven
optimal: ``sat`` by SAT-UNSAT linear search over a totalizer bound, ``cpsat``
with an objective.  ``sat`` can also write the CNF and the solver's DRUP
refutation when the answer is "covered" (layout in ``docs/encodings.md``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from anyorder.certify.runner import PROOF_SOLVERS, SatRun, minimise_count, solve_cpsat, write_proof_file
from anyorder.deadline import deadline_after
from anyorder.encodings.depset import DepsetDecoder, encode_depset, encode_depset_cpsat
from anyorder.encodings.threesat import dimacs_text
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG, CoverageResult, ItemId

F = TypeVar("F")


def verify_sat(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    minimize: str = "none",
    proof: str | Path | None = None,
    time_limit: float | None = None,
    solver: str = "cadical195",
    encoding: str = "chordal",
) -> CoverageResult:
    """Decide coverage with a PySAT solver.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        The dependency graphs, each over ``items``.
    minimize : {"none", "pairs", "prefix"}
        Counterexample with the fewest must-precede pairs, or the fewest heads
        (the shortest killing prefix), proven minimal.
    proof : path, optional
        When covered, write the CNF and its DRUP refutation to this file (JSON,
        format ``anyorder-drup/1``), replacing it.
    time_limit : float, optional
        Seconds for encoding, solving and minimising together.
    solver : str
        A PySAT solver name (``anyorder.certify.runner.SAT_SOLVERS``).
    encoding : {"chordal", "full", "lazy"}
        See :mod:`anyorder.encodings.depset`.

    Raises
    ------
    TimeLimitReached
        When the time limit passes before the answer (or before the minimum is proven).

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> cdgs = (CDG(items, [("a", "b")]), CDG(items, [("b", "a")]))
    >>> verify_sat(items, cdgs).covered
    True
    >>> chain, star = CDG(items, [("a", "b"), ("b", "c")]), CDG(items, [("a", "b"), ("a", "c")])
    >>> r = verify_sat(items, (chain, star), minimize="pairs")
    >>> r.covered, r.counterexample.precedences, r.stats["cost"]
    (False, (('b', 'a'),), 1)
    """
    deadline = deadline_after(time_limit)
    if proof is not None and solver not in PROOF_SOLVERS:
        raise InputError(f"SAT solver {solver!r} cannot log proofs (choose from {', '.join(PROOF_SOLVERS)})")
    cnf, decoder, stats = _encoded(encode_depset, items, cdgs, encoding, minimize)
    refine = decoder.cycle_cuts if encoding == "lazy" else None
    with SatRun(cnf.clauses, solver=solver, proof=proof is not None) as run:
        answer = run.solve_refined(refine, deadline=deadline)
        stats.update(run.stats())
        if answer is None:
            raise TimeLimitReached(float(time_limit or 0.0), stats)
        if not answer:
            if proof is not None:
                stats["proof"] = str(_write_proof(proof, run, decoder))
            return CoverageResult(True, None, "sat", stats)
        model = run.model
        assert model is not None
        if minimize != "none":
            best = minimise_count(
                run, decoder.soft, decoder.cost, top_id=decoder.pool.top, deadline=deadline, refine=refine
            )
            stats.update(run.stats())
            stats["rounds"] = best.rounds
            stats["cost"] = best.cost
            if not best.optimal:
                raise TimeLimitReached(float(time_limit or 0.0), stats)
            model = best.model
    cx = decoder.counterexample(model)
    stats.setdefault("cost", decoder.cost(model) if minimize != "none" else len(cx.precedences))
    return CoverageResult(False, cx, "sat", stats)


def verify_cpsat(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    minimize: str = "none",
    time_limit: float | None = None,
    workers: int = 1,
    encoding: str = "chordal",
) -> CoverageResult:
    """Decide coverage with OR-Tools CP-SAT; ``minimize`` becomes the objective.

    Parameters
    ----------
    items, cdgs, minimize, time_limit
        As for :func:`verify_sat`.
    workers : int
        CP-SAT search workers.
    encoding : {"chordal", "full"}
        See :mod:`anyorder.encodings.depset`.

    Raises
    ------
    TimeLimitReached
        When the time limit passes before the answer (or before the optimum is proven).

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> r = verify_cpsat(items, (CDG(items, [("a", "c")]), CDG(items, [("b", "c")])), minimize="prefix")
    >>> r.covered, r.counterexample.prefix
    (False, ('c',))
    """
    import ortools.sat.python.cp_model  # noqa: F401  (the import is not encoding time)

    deadline = deadline_after(time_limit)
    formula, decoder, stats = _encoded(encode_depset_cpsat, items, cdgs, encoding, minimize)
    outcome = solve_cpsat(formula, deadline=deadline, workers=workers)
    stats.update(outcome.stats)
    if outcome.status == "infeasible":
        return CoverageResult(True, None, "cpsat", stats)
    if outcome.status != "optimal":
        raise TimeLimitReached(float(time_limit or 0.0), stats)
    assert outcome.model is not None
    cx = decoder.counterexample(outcome.model)
    stats["cost"] = decoder.cost(outcome.model) if minimize != "none" else len(cx.precedences)
    return CoverageResult(False, cx, "cpsat", stats)


def _encoded(
    encode: Callable[..., tuple[F, DepsetDecoder]],
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    encoding: str,
    minimize: str,
) -> tuple[F, DepsetDecoder, dict[str, Any]]:
    """``encode(items, cdgs)`` timed: the formula, its decoder and the statistics the engines start from."""
    start = time.perf_counter()
    formula, decoder = encode(items, cdgs, encoding=encoding, objective=minimize)
    stats: dict[str, Any] = {
        "encoding": encoding,
        "objective": minimize,
        **decoder.sizes,
        "encode_seconds": round(time.perf_counter() - start, 6),
    }
    return formula, decoder, stats


def _write_proof(path: str | Path, run: SatRun, decoder: DepsetDecoder) -> Path:
    """The CNF as solved (with any lazy cuts), variables named in comments, and the DRUP proof."""
    comments = [
        f"anyorder depset encoding={decoder.encoding} objective={decoder.objective}",
        "items " + json.dumps(list(decoder.items)),
    ]
    comments += [f"var {k} " + json.dumps(list(decoder.pool.obj(k))) for k in range(1, decoder.pool.top + 1)]
    text = dimacs_text(run.clauses, decoder.pool.top, comments)
    meta = {
        "encoding": decoder.encoding,
        "objective": decoder.objective,
        "items": list(decoder.items),
        "cdgs": [g.to_json() for g in decoder.cdgs],
    }
    return write_proof_file(path, text, run.proof(), meta)
