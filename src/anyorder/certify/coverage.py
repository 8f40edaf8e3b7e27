"""One entry point for coverage verification, whatever the engine.

``verify_coverage`` answers DEPSET-COMPAT's complement: do the CDGs cover every
arrival order?  The engines:

``recursive``
    The paper's search (Alg. 1; Alg. 7 with a buffer, Alg. 5 with classes).
``sat``
    A CNF solved by PySAT (see ``docs/encodings.md``); can minimise the
    counterexample and write a DRUP proof of coverage.
``cpsat``
    An OR-Tools CP-SAT model of the same question.

Every counterexample is validated before it is returned.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG, CoverageInstance, CoverageResult, ItemId
from anyorder.options import ENGINES, MINIMIZE, check_choice

__all__ = ["ENGINES", "MINIMIZE", "verify_coverage", "verify_instance"]

_OBJECTIVE = {"none": "none", "reversed-edges": "pairs", "prefix": "prefix"}  # the depset formula's objectives


def verify_coverage(
    items: Sequence[ItemId],
    cdgs: Iterable[Iterable[Sequence[ItemId]] | CDG],
    engine: str = "sat",
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
    minimize: str = "none",
    proof: str | Path | None = None,
    time_limit: float | None = None,
    solver: str | None = None,
    workers: int = 1,
) -> CoverageResult:
    """Decide whether every arrival order is compatible with at least one CDG.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : iterable of edge lists or CDG
        One dependency graph per plan; edge ``(u, v)`` means u before v.
    engine : {"recursive", "sat", "cpsat"}
        Which exact engine answers.
    buffer : int
        Size k of the item buffer (0: none).
    classes : dict, optional
        Item id -> class name, for identical items.
    minimize : {"none", "pairs", "reversed-edges", "prefix"}
        Return a provably smallest counterexample: ``"pairs"``, the fewest
        must-precede pairs R such that every linear extension of R is uncovered
        (plain coverage); ``"reversed-edges"``, the fewest pairs among sets R
        made of one reversed edge per CDG (faster, can be larger; ``sat`` and
        ``cpsat``); ``"prefix"``, the shortest arrival prefix all of whose
        completions are uncovered (every variant; with classes a class string).
        See :mod:`anyorder.certify.minimal`.
    proof : path, optional
        ``sat`` engine: where to write the CNF and its DRUP refutation when covered.
    time_limit : float, optional
        Seconds; :class:`~anyorder.errors.TimeLimitReached` is raised past it.
    solver : str, optional
        ``sat`` engine, plain coverage: the PySAT solver
        (``anyorder.certify.runner.SAT_SOLVERS``; default cadical195).
    workers : int
        ``cpsat`` engine, plain coverage: CP-SAT search workers (default 1).

    Returns
    -------
    CoverageResult
        ``covered``, a validated ``counterexample`` when not, and ``stats``.

    Examples
    --------
    >>> r = verify_coverage(["a", "b", "c"], [[("a", "b")]], engine="recursive")
    >>> r.covered, r.counterexample.prefix
    (False, ('b',))
    """
    inst = CoverageInstance.build(items, cdgs, classes, buffer)
    return verify_instance(inst, engine, minimize=minimize, proof=proof, time_limit=time_limit, solver=solver,
                           workers=workers)


def verify_instance(
    inst: CoverageInstance,
    engine: str = "sat",
    *,
    minimize: str = "none",
    proof: str | Path | None = None,
    time_limit: float | None = None,
    solver: str | None = None,
    workers: int = 1,
) -> CoverageResult:
    """:func:`verify_coverage` on an already validated instance."""
    check_choice("engine", engine, ENGINES)
    check_choice("--minimize", minimize, MINIMIZE)
    if time_limit is not None and not time_limit > 0:
        raise InputError(f"the time limit must be positive, got {time_limit!r}")
    plain = inst.buffer == 0 and inst.classes is None
    if minimize in ("pairs", "reversed-edges") and not plain:
        raise InputError(f"--minimize {minimize} needs plain coverage (with a buffer or classes use --minimize prefix)")
    if minimize == "reversed-edges" and engine == "recursive":
        raise InputError("--minimize reversed-edges needs the sat or cpsat engine")
    if proof is not None and engine != "sat":
        raise InputError("--proof needs the sat engine")
    if solver is not None and (engine != "sat" or not plain):
        raise InputError("--solver needs the sat engine and plain coverage (no buffer, no classes)")
    if workers != 1 and (engine != "cpsat" or not plain):
        raise InputError("--workers needs the cpsat engine and plain coverage (no buffer, no classes)")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"the CP-SAT workers must be a positive integer, got {workers!r}")
    start = time.perf_counter()
    # The formula engines minimise prefixes and reversed edges inside their own formula;
    # everything else is decided first and minimised by anyorder.certify.minimal.
    inline = plain and engine != "recursive" and minimize in ("reversed-edges", "prefix")
    if plain:
        result = _verify_plain(inst, engine, minimize if inline else "none", proof, time_limit, solver, workers)
    else:
        from anyorder.certify.variants import verify_variant

        result = verify_variant(inst, engine, proof=proof, time_limit=time_limit)
    if minimize != "none" and not inline and result.counterexample is not None:
        result = _minimise(inst, result, minimize, engine, start, time_limit)
    if minimize != "none":
        result.stats["minimize"] = minimize
    result.stats.setdefault("seconds", round(time.perf_counter() - start, 6))
    result.stats.setdefault("items", len(inst.items))
    result.stats.setdefault("cdgs", len(inst.cdgs))
    return result


def _minimise(
    inst: CoverageInstance, result: CoverageResult, minimize: str, engine: str, start: float, time_limit: float | None
) -> CoverageResult:
    from anyorder.certify.minimal import minimal_counterexample

    deadline = None if time_limit is None else start + time_limit
    t0 = time.perf_counter()
    try:
        cx, stats = minimal_counterexample(inst, minimize, "cpsat" if engine == "cpsat" else "sat", deadline,
                                           time_limit or 0.0)
    except TimeLimitReached as exc:
        raise TimeLimitReached(exc.seconds, {**result.stats, "minimizer": exc.stats}) from None
    if cx is None:
        raise AssertionError("the minimiser found no counterexample where the engine found one")
    stats["seconds"] = round(time.perf_counter() - t0, 6)
    merged = {**result.stats, "cost": stats["cost"], "minimizer": stats}
    merged.pop("seconds", None)  # the caller times decision and minimisation together
    return CoverageResult(False, cx, result.engine, merged)


def _verify_plain(
    inst: CoverageInstance, engine: str, minimize: str, proof: str | Path | None, time_limit: float | None,
    solver: str | None = None, workers: int = 1,
) -> CoverageResult:
    from anyorder.orders import validate_counterexample

    if engine == "recursive":
        from anyorder.certify.recursive import verify_recursive

        result = verify_recursive(inst.items, inst.cdgs, time_limit=time_limit)
    elif engine == "sat":
        from anyorder.certify.solvers import verify_sat

        result = verify_sat(inst.items, inst.cdgs, minimize=_OBJECTIVE[minimize], proof=proof, time_limit=time_limit,
                            **({"solver": solver} if solver else {}))
    else:
        from anyorder.certify.solvers import verify_cpsat

        result = verify_cpsat(inst.items, inst.cdgs, minimize=_OBJECTIVE[minimize], time_limit=time_limit,
                              workers=workers)
    if result.counterexample is not None:
        validate_counterexample(inst.items, inst.cdgs, result.counterexample)
    return result
