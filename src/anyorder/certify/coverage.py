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

from anyorder.errors import InputError
from anyorder.model import CDG, CoverageInstance, CoverageResult, ItemId

ENGINES = ("recursive", "sat", "cpsat")
MINIMIZE = ("none", "pairs", "prefix")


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
    minimize : {"none", "pairs", "prefix"}
        Return a counterexample with the fewest must-precede pairs, or the
        shortest killing prefix (plain coverage; ``sat`` and ``cpsat`` engines).
    proof : path, optional
        ``sat`` engine: where to write the CNF and its DRUP refutation when covered.
    time_limit : float, optional
        Seconds; :class:`~anyorder.errors.TimeLimitReached` is raised past it.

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
    return verify_instance(inst, engine, minimize=minimize, proof=proof, time_limit=time_limit)


def verify_instance(
    inst: CoverageInstance,
    engine: str = "sat",
    *,
    minimize: str = "none",
    proof: str | Path | None = None,
    time_limit: float | None = None,
) -> CoverageResult:
    """:func:`verify_coverage` on an already validated instance."""
    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
    if minimize not in MINIMIZE:
        raise InputError(f"unknown --minimize {minimize!r} (choose from {', '.join(MINIMIZE)})")
    if time_limit is not None and not time_limit > 0:
        raise InputError(f"the time limit must be positive, got {time_limit!r}")
    plain = inst.buffer == 0 and inst.classes is None
    if minimize != "none" and (engine == "recursive" or not plain):
        raise InputError("--minimize needs the sat or cpsat engine and plain coverage (no buffer, no classes)")
    if proof is not None and engine != "sat":
        raise InputError("--proof needs the sat engine")
    start = time.perf_counter()
    if plain:
        result = _verify_plain(inst, engine, minimize, proof, time_limit)
    else:
        from anyorder.certify.variants import verify_variant

        result = verify_variant(inst, engine, proof=proof, time_limit=time_limit)
    result.stats.setdefault("seconds", round(time.perf_counter() - start, 6))
    result.stats.setdefault("items", len(inst.items))
    result.stats.setdefault("cdgs", len(inst.cdgs))
    return result


def _verify_plain(
    inst: CoverageInstance, engine: str, minimize: str, proof: str | Path | None, time_limit: float | None
) -> CoverageResult:
    from anyorder.orders import validate_counterexample

    if engine == "recursive":
        from anyorder.certify.recursive import verify_recursive

        result = verify_recursive(inst.items, inst.cdgs, time_limit=time_limit)
    elif engine == "sat":
        from anyorder.certify.solvers import verify_sat

        result = verify_sat(inst.items, inst.cdgs, minimize=minimize, proof=proof, time_limit=time_limit)
    else:
        from anyorder.certify.solvers import verify_cpsat

        result = verify_cpsat(inst.items, inst.cdgs, minimize=minimize, time_limit=time_limit)
    if result.counterexample is not None:
        validate_counterexample(inst.items, inst.cdgs, result.counterexample)
    return result
