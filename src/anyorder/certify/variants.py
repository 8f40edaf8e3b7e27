"""Coverage with a k-item buffer and/or classes of identical items, whatever the engine.

:func:`verify_variant` is what :func:`anyorder.certify.coverage.verify_instance`
calls for an instance with ``buffer > 0`` or ``classes`` set:

============  ==================================  ======================================
engine        buffer only                         classes (with or without a buffer)
============  ==================================  ======================================
recursive     Alg. 7 (``recursive_buffer``)       Alg. 5, exact, memoised (``recursive_classes``)
sat           one CNF (``encodings.buffered``)    PySAT proposes class strings, each plan
                                                  checks them, covered prefixes are blocked
cpsat         one CP-SAT model (same encoding)    the same loop with a CP-SAT outer model
============  ==================================  ======================================

Every counterexample is checked exactly before it is returned
(:func:`validate_buffered_counterexample`, :func:`validate_class_counterexample`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from anyorder.certify.runner import SatRun, run_cpsat
from anyorder.compat import buffer_compatible, class_compatible, class_string_of, realise_class_string
from anyorder.deadline import deadline_after, remaining
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG, Counterexample, CoverageInstance, CoverageResult, ItemId
from anyorder.orders import InvalidCounterexample, complete_prefix


def buffered_counterexample(
    items: Sequence[ItemId], cdgs: Sequence[CDG], k: int, order: Sequence[ItemId]
) -> Counterexample:
    """The witness for an arrival order that overflows every plan's k-buffer.

    The prefix is the shortest one all of whose completions overflow every plan:
    up to the latest of the plans' overflow times (a plan that has not yet
    overflowed can always be completed without overflowing, by arriving the rest
    in a linear extension of its CDG).

    Raises
    ------
    InvalidCounterexample
        If some plan packs ``order`` within the buffer.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> g = CDG(items, [("a", "b"), ("a", "c")])
    >>> buffered_counterexample(items, [g], 1, ["b", "c", "a"]).prefix
    ('b', 'c')
    """
    length = 0
    for i, g in enumerate(cdgs):
        check = buffer_compatible(order, g, k)
        if check.compatible:
            raise InvalidCounterexample(f"order is buffer-compatible with CDG {i}")
        length = max(length, check.overflow_index or 0)
    return Counterexample(tuple(order), tuple(order[:length]))


def validate_buffered_counterexample(
    items: Sequence[ItemId], cdgs: Sequence[CDG], k: int, cx: Counterexample
) -> None:
    """Check a buffered witness exactly: every plan overflows, the prefix is the shortest dead one.

    Raises
    ------
    InvalidCounterexample
        Naming the first property that fails.
    """
    if len(cx.order) != len(items) or set(cx.order) != set(items):
        raise InvalidCounterexample("order is not a permutation of the items")
    if cx.precedences:
        raise InvalidCounterexample("a buffered counterexample has no precedence set")
    expected = buffered_counterexample(items, cdgs, k, cx.order)
    if tuple(cx.prefix) != expected.prefix:
        raise InvalidCounterexample("prefix is not the shortest prefix that overflows every plan")


def class_counterexample(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    classes: Mapping[ItemId, str],
    k: int,
    class_string: Sequence[str],
) -> Counterexample:
    """The witness for a class string that no plan realises (within the buffer).

    ``order`` realises the string with each class's items in listed order; the
    prefix is the shortest one no plan survives (then no completion is covered).

    Raises
    ------
    InvalidCounterexample
        If some plan realises the string.

    Examples
    --------
    >>> items = ("m1", "m2", "b")
    >>> cls = {"m1": "mug", "m2": "mug", "b": "box"}
    >>> cx = class_counterexample(items, [CDG(items, [("m1", "b")])], cls, 0, ["box", "mug", "mug"])
    >>> cx.order, cx.prefix
    (('b', 'm1', 'm2'), ('b',))
    """
    length = 0
    for i, g in enumerate(cdgs):
        check = class_compatible(class_string, g, classes, buffer=k)
        if check.compatible:
            raise InvalidCounterexample(f"class string is compatible with CDG {i}")
        length = max(length, check.failed_at or 0)
    order = realise_class_string(class_string, items, classes)
    return Counterexample(order, order[:length], (), tuple(class_string))


def validate_class_counterexample(
    items: Sequence[ItemId], cdgs: Sequence[CDG], classes: Mapping[ItemId, str], k: int, cx: Counterexample
) -> None:
    """Check a class witness exactly: no plan realises the string; order and prefix fit.

    Raises
    ------
    InvalidCounterexample
        Naming the first property that fails.
    """
    if cx.class_string is None:
        raise InvalidCounterexample("a class counterexample needs its class string")
    if len(cx.order) != len(items) or set(cx.order) != set(items):
        raise InvalidCounterexample("order is not a permutation of the items")
    if class_string_of(cx.order, classes) != tuple(cx.class_string):
        raise InvalidCounterexample("order does not realise the class string")
    if cx.precedences:
        raise InvalidCounterexample("a class counterexample has no precedence set")
    expected = class_counterexample(items, cdgs, classes, k, cx.class_string)
    if tuple(cx.prefix) != tuple(cx.order[: len(expected.prefix)]):
        raise InvalidCounterexample("prefix is not the shortest prefix no plan survives")


# --- engines -----------------------------------------------------------------------


def _buffer_recursive(inst: CoverageInstance, time_limit: float | None) -> tuple[tuple[ItemId, ...] | None, dict]:
    from anyorder.certify.recursive_buffer import buffered_killing_prefix

    prefix, stats = buffered_killing_prefix(inst.items, inst.cdgs, inst.buffer, time_limit=time_limit)
    return (None if prefix is None else complete_prefix(inst.items, prefix)), stats


def _buffer_sat(inst: CoverageInstance, time_limit: float | None) -> tuple[tuple[ItemId, ...] | None, dict]:
    from anyorder.encodings.buffered import buffered_cnf

    cnf, decode = buffered_cnf(inst.items, inst.cdgs, inst.buffer)
    stats: dict = {"variables": cnf.nv, "clauses": len(cnf.clauses)}
    with SatRun(cnf.clauses, solver="glucose4") as run:
        sat = run.solve(deadline=deadline_after(time_limit))
        if sat is None:
            raise TimeLimitReached(time_limit or 0.0, stats)
        stats.update({key: val for key, val in run.stats().items() if key in ("conflicts", "decisions")})
        return (decode(run.model) if sat else None), stats


def _buffer_cpsat(inst: CoverageInstance, time_limit: float | None) -> tuple[tuple[ItemId, ...] | None, dict]:
    from anyorder.encodings.buffered import buffered_cpsat

    model, decode = buffered_cpsat(inst.items, inst.cdgs, inst.buffer)
    proto = model.Proto()
    stats: dict = {"variables": len(proto.variables), "constraints": len(proto.constraints)}
    status, solver = run_cpsat(model, deadline=deadline_after(time_limit))
    stats["conflicts"] = solver.NumConflicts() if solver is not None else 0
    if status == "infeasible":
        return None, stats
    if status in ("optimal", "feasible"):
        return decode(solver), stats
    raise TimeLimitReached(time_limit or 0.0, stats)


def _classes_recursive(inst: CoverageInstance, time_limit: float | None) -> tuple[tuple[str, ...] | None, dict]:
    from anyorder.certify.recursive_classes import class_killing_string

    assert inst.classes is not None
    return class_killing_string(inst.items, inst.cdgs, inst.classes, inst.buffer, time_limit=time_limit)


def _classes_outer(
    inst: CoverageInstance, engine: str, time_limit: float | None
) -> tuple[tuple[str, ...] | None, dict]:
    """Outer solver proposes class strings; plans check them; covered prefixes are blocked."""
    from anyorder.certify.recursive_classes import ClassMachine
    from anyorder.certify.class_strings import CpsatClassStrings, PysatClassStrings

    assert inst.classes is not None
    machine = ClassMachine(inst.items, inst.cdgs, inst.classes, inst.buffer)
    deadline = deadline_after(time_limit)
    stats: dict = {"proposals": 0}
    if any(machine.succeeds(machine.clean(s)) for s in machine.start_states()):
        return None, stats
    outer = PysatClassStrings(machine.start_counts()) if engine == "sat" else CpsatClassStrings(machine.start_counts())
    stats.update(outer.size)
    try:
        while True:
            left = remaining(deadline)
            if left is not None and left <= 0:
                raise TimeLimitReached(time_limit or 0.0, stats)
            string = outer.propose(left)
            if string is None:
                return None, stats
            stats["proposals"] += 1
            covering = [machine.covering_prefix(string, i) for i in range(len(inst.cdgs))]
            lengths = [t for t in covering if t is not None]
            if not lengths:
                return tuple(machine.class_names[c] for c in string), stats
            outer.block(string[: min(lengths)])
    finally:
        stats["blocked"] = outer.blocked
        outer.close()


def verify_variant(
    inst: CoverageInstance,
    engine: str,
    *,
    proof: str | Path | None = None,
    time_limit: float | None = None,
) -> CoverageResult:
    """Decide buffered and/or class coverage of a validated instance.

    Parameters
    ----------
    inst : CoverageInstance
        With ``buffer > 0`` or ``classes`` set (plain instances work too).
    engine : {"recursive", "sat", "cpsat"}
        See the module table.
    proof : path, optional
        Not available for these variants: refused with :class:`InputError`.
    time_limit : float, optional
        Seconds before :class:`~anyorder.errors.TimeLimitReached`.

    Returns
    -------
    CoverageResult
        With a validated counterexample when not covered (``class_string`` set
        for class instances, ``precedences`` empty).

    Examples
    --------
    >>> inst = CoverageInstance.build(["a", "b"], [[("a", "b")]], buffer=1)
    >>> verify_variant(inst, "recursive").covered
    True
    >>> inst = CoverageInstance.build(["a", "b"], [[("a", "b")]], classes={"a": "x", "b": "x"})
    >>> verify_variant(inst, "sat").covered
    True
    """
    if proof is not None:
        raise InputError("--proof is available for plain coverage only (no buffer, no classes)")
    start = time.perf_counter()
    cx: Counterexample | None
    if inst.classes is None:
        run = {"recursive": _buffer_recursive, "sat": _buffer_sat, "cpsat": _buffer_cpsat}[engine]
        order, stats = run(inst, time_limit)
        cx = None
        if order is not None:
            cx = buffered_counterexample(inst.items, inst.cdgs, inst.buffer, order)
            validate_buffered_counterexample(inst.items, inst.cdgs, inst.buffer, cx)
        stats["variant"] = "buffer"
    else:
        if engine == "recursive":
            string, stats = _classes_recursive(inst, time_limit)
        else:
            string, stats = _classes_outer(inst, engine, time_limit)
        cx = None
        if string is not None:
            cx = class_counterexample(inst.items, inst.cdgs, inst.classes, inst.buffer, string)
            validate_class_counterexample(inst.items, inst.cdgs, inst.classes, inst.buffer, cx)
        stats["variant"] = "classes+buffer" if inst.buffer else "classes"
    stats["buffer"] = inst.buffer
    stats["seconds"] = round(time.perf_counter() - start, 6)
    return CoverageResult(cx is None, cx, engine, stats)
