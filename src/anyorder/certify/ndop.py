"""NDOP-Solve (Alg. 2): grow a set of offline plans until their CDGs cover every order.

Each round asks a coverage session (:mod:`anyorder.certify.sessions`: one
engine kept alive across rounds, each new plan's CDG added to it) for a
counterexample, hands its must-precede set (plain coverage) or its arrival
prefix (with a buffer or classes) to the oracle, and adds the plan that comes back.  The loop ends when the engine
answers "covered" (the plans are a certificate) or when the oracle cannot pack
a counterexample (the answer is "no guarantee found", with that witness).

With the synthetic oracle and a plain ``sat`` session that answers from its
table of every order, the rounds run on index arrays from then on
(:mod:`anyorder.certify.compact`): the same counterexamples and plans, the
plans made when the run ends.

When the oracle cannot pack a counterexample, its floor-only planner (when it has one) is asked for a plan
with every item on the floor before anything is refuted (:mod:`anyorder.certify.floor_plan`): if that plan's
CDG has no edges it covers every order alone, and it is the certificate (the plans before it are dropped).

Optionally several counterexamples are drawn per round and planned in
parallel on a process pool or a Dask cluster (:mod:`anyorder.certify.planners`): after the first, each further one is found by
adding a *virtual* CDG that covers every completion of the previous prefixes,
so they are pairwise different and each needs a plan of its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from anyorder.certify.compact import compact_rounds, compact_route
from anyorder.certify.floor_plan import FloorAnswer, order_free_plan
from anyorder.certify.planners import PlanPool
from anyorder.certify.sessions import open_session
from anyorder.deadline import deadline_after, planning_deadline, remaining as time_left
from anyorder.errors import InputError, OracleError, TimeLimitReached
from anyorder.graphs import find_cycle
from anyorder.model import CDG, Container, Counterexample, CoverageInstance, Edge, Item, ItemId, Plan, item_index
from anyorder.notices import plural
from anyorder.options import CertifyOptions
from anyorder.certify.caps import CapReached
from anyorder.oracle.base import Oracle, PlanFailure
from anyorder.orders import prefix_cover

Progress = Callable[[dict[str, Any]], None]


@dataclass(frozen=True)
class NdopResult:
    """The outcome of :func:`certify_ndop`.

    Attributes
    ----------
    certified : bool
        True iff the plans cover every arrival order (under the buffer / classes).
    plans : tuple of Plan
        The plans found, in the order they were added.
    container : Container
        Where they pack.
    buffer : int
        The k they were certified for.
    classes : dict or None
        The equivalence classes used.
    failure : PlanFailure or None
        Why the oracle could not pack ``counterexample``, when not certified.
    counterexample : Counterexample or None
        The arrival order (or prefix) no plan could be found for.
    stats : dict
        ``plans``, ``rounds``, ``oracle_calls``, ``verify_calls``, ``verify_seconds``,
        ``oracle_seconds``, ``seconds``; ``floor_plan`` (True) when the one plan is a floor-only plan
        that covers every order, found after the oracle refused a counterexample.
    """

    certified: bool
    plans: tuple[Plan, ...]
    container: Container
    buffer: int = 0
    classes: Mapping[ItemId, str] | None = None
    failure: PlanFailure | None = None
    counterexample: Counterexample | None = None
    stats: dict[str, Any] = field(default_factory=dict)


def request_for(
    items: Sequence[ItemId], cx: Counterexample, buffer: int, classes: Mapping[ItemId, str] | None
) -> tuple[Edge, ...]:
    """What the oracle is asked to honour for a counterexample.

    Plain coverage: the must-precede set R (any linear extension is uncovered).
    With a buffer or classes R does not apply: the arrival prefix comes first,
    in its order, then everything else (:func:`prefix_cover`).
    """
    if buffer == 0 and classes is None and cx.precedences:
        return cx.precedences
    return prefix_cover(items, cx.prefix).edges


def _plan_one(
    args: tuple[Oracle, tuple[Item, ...], Container, tuple[Edge, ...], int, float | None],
) -> tuple[Plan | PlanFailure, float]:
    oracle, items, container, precedences, buffer, seconds_left = args
    start = time.perf_counter()
    if seconds_left is None:  # no limit: the block would keep the caller's deadline as it is
        answer = oracle.plan(items, container, precedences=precedences, buffer=buffer)
    else:
        with planning_deadline(seconds_left):  # set here, too: a pool worker has its own context
            answer = oracle.plan(items, container, precedences=precedences, buffer=buffer)
    return answer, time.perf_counter() - start


def serves(plan: Plan, precedences: Sequence[Edge]) -> bool:
    """True iff some order compatible with the plan's CDG honours ``precedences``.

    The plan's own order is tried first (it is the usual witness, and checking
    it costs the edges); only when it fails are the two edge sets searched for a cycle.
    """
    try:  # distinct positions that every edge of both sets climbs: the union has no cycle
        pos = item_index(plan.order)
        if all(pos[u] < pos[v] for u, v in precedences) and all(pos[u] < pos[v] for u, v in plan.cdg.edges):
            return True
    except (KeyError, InputError):  # an item missing from the order, or one listed twice
        pass
    return find_cycle(plan.cdg.items, list(precedences) + list(plan.cdg.edges)) is None


def _floor_plan(oracle: Oracle, items: Sequence[Item], container: Container, stats: dict[str, Any],
                seconds_left: float | None, out_of_time: Callable[[], TimeLimitReached]) -> FloorAnswer:
    """The floor-only question (:mod:`anyorder.certify.floor_plan`), counted in ``stats``."""
    try:
        answer = order_free_plan(oracle, items, container, seconds_left)
    except TimeLimitReached:  # a call stopped at the deadline counts too
        stats["oracle_calls"] += 1
        raise out_of_time() from None
    stats["oracle_calls"] += answer.asked
    stats["oracle_seconds"] += answer.seconds
    if answer.plan is not None:
        stats["floor_plan"] = True
    return answer


def _smallest(
    ids: tuple[ItemId, ...], cdgs: Sequence[CDG], classes: Mapping[ItemId, str] | None, buffer: int,
    minimize: str, engine: str, time_limit: float | None,
) -> Counterexample:
    """The session found a counterexample: the smallest one instead (same CDGs)."""
    from anyorder.certify.coverage import verify_instance

    inst = CoverageInstance(ids, tuple(cdgs), classes, buffer)
    cx = verify_instance(inst, engine, minimize=minimize, time_limit=time_limit).counterexample
    if cx is None:
        raise AssertionError("the coverage engine finds covered what the session found uncovered")
    return cx


def certify_ndop(
    items: Sequence[Item],
    container: Container,
    oracle: Oracle,
    options: CertifyOptions = CertifyOptions(),
    *,
    classes: Mapping[ItemId, str] | None = None,
    initial_plans: Sequence[Plan] = (),
    progress: Progress | None = None,
    floor_fallback: bool = True,
) -> NdopResult:
    """NDOP-Solve: plans whose CDGs cover every arrival order, or the order that failed.

    Parameters
    ----------
    items : sequence of Item
        The items (ids must be distinct).
    container : Container
        The box to pack.
    oracle : Oracle
        The offline planner (heightmap planner, synthetic oracle, ...).
    options : CertifyOptions
        Uses ``engine``, ``buffer`` (the oracle is asked buffer-aware),
        ``max_plans`` (stop uncertified past it), ``time_limit`` (seconds overall;
        raises :class:`~anyorder.errors.TimeLimitReached`), ``counterexamples``
        (distinct counterexamples drawn per verification round), ``workers``
        (plan a round's counterexamples on a process pool of this size),
        ``dask`` (plan them on a Dask cluster instead, :mod:`anyorder.certify.planners`)
        and ``minimize`` (ask the oracle for smallest counterexamples,
        :mod:`anyorder.certify.minimal`; ``pairs`` and ``reversed-edges`` mean
        ``prefix`` with a buffer or classes).
        A round with one counterexample is planned in-process on every route.
    classes : dict, optional
        Item id -> class name for identical items.
    initial_plans : sequence of Plan
        Plans to start from (for example the offline plan of container optimisation).
    progress : callable, optional
        Called with a dict (``plans``, ``open``, ``container``, ``stage``) as it goes.
    floor_fallback : bool
        Before reporting that the oracle cannot pack a counterexample, ask its floor-only planner (when
        it has one) for a plan with every item on the floor; if that plan's CDG has no edges it covers
        every order alone and is the certificate (``stats["floor_plan"]``; the default).  False: never.

    Returns
    -------
    NdopResult

    Examples
    --------
    >>> from anyorder.model import Item, Container
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]
    >>> r = certify_ndop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=1.0, seed=0))
    >>> r.certified, len(r.plans)
    (True, 6)
    """
    ids = tuple(i.id for i in items)
    if len(set(ids)) != len(ids):
        raise InputError("item ids must be distinct")
    engine, buffer, max_plans, time_limit = options.engine, options.buffer, options.max_plans, options.time_limit
    start = time.perf_counter()
    deadline = deadline_after(time_limit)
    plans: list[Plan] = list(initial_plans)
    stats: dict[str, Any] = {"plans": 0, "rounds": 0, "oracle_calls": 0, "verify_calls": 0,
                             "verify_seconds": 0.0, "oracle_seconds": 0.0}
    pool = PlanPool(options.workers, options.dask) if options.workers > 1 or options.dask else None

    def out_of_time(more: int = 0) -> TimeLimitReached:  # this run's progress, not the last engine's or planner's
        stats["plans"] = len(plans) + more  # ``more``: plans of the compact rounds not made yet
        return TimeLimitReached(time_limit or 0.0, dict(stats))

    def remaining() -> float | None:
        left = time_left(deadline)
        if left is not None and left <= 0:
            raise out_of_time()
        return left

    session = open_session(ids, engine, buffer=buffer, classes=classes)
    route = compact_route(oracle, items, container, options, classes, session)
    for p in plans:
        session.add(p.cdg)
    minimize = options.minimize
    if (buffer or classes is not None) and minimize in ("pairs", "reversed-edges"):
        minimize = "prefix"
    virtual: list[CDG] = []  # the session's temporary CDGs, for the minimiser

    def verify() -> Counterexample | None:
        t0 = time.perf_counter()
        try:
            cx = session.counterexample(time_limit=remaining())
            if cx is not None and minimize != "none":
                cx = _smallest(ids, [p.cdg for p in plans] + virtual, classes, buffer, minimize, engine, remaining())
        except TimeLimitReached:
            stats["verify_seconds"] += time.perf_counter() - t0
            raise out_of_time() from None
        stats["verify_calls"] += 1
        stats["verify_seconds"] += time.perf_counter() - t0
        return cx

    def finish(certified: bool, failure: PlanFailure | None = None, cx: Counterexample | None = None) -> NdopResult:
        stats["plans"] = len(plans)
        stats["seconds"] = round(time.perf_counter() - start, 6)
        stats["verify_seconds"] = round(stats["verify_seconds"], 6)
        stats["oracle_seconds"] = round(stats["oracle_seconds"], 6)
        return NdopResult(certified, tuple(plans), container, buffer, classes, failure, cx, dict(stats))

    try:
        while True:
            if route is not None and session.answers_with_orders():  # type: ignore[attr-defined]
                certified, cx, more = compact_rounds(
                    session, route, stats, done=len(plans), max_plans=max_plans, deadline=deadline,  # type: ignore[arg-type]
                    progress=progress, container=container.name, out_of_time=out_of_time)
                plans.extend(more)
                if certified:
                    return finish(True)
                return finish(False, CapReached(f"plan cap of {max_plans} reached"), cx)
            cx = verify()
            if cx is None:
                return finish(True)
            batch = [cx]
            while len(batch) < options.counterexamples:
                virtual.append(prefix_cover(ids, batch[-1].prefix))
                session.add(virtual[-1], temporary=True)
                more = verify()
                if more is None:
                    break
                batch.append(more)
            session.clear_temporary()
            virtual.clear()
            stats["rounds"] += 1
            if progress:
                progress({"stage": "planning", "plans": len(plans), "planning": plural(len(batch), "counterexample"),
                          "container": container.name})
            if max_plans is not None and len(plans) + 1 > max_plans:
                return finish(False, CapReached(f"plan cap of {max_plans} reached"), cx)
            left = remaining()
            jobs = [(oracle, tuple(items), container, request_for(ids, c, buffer, classes), buffer, left)
                    for c in batch]
            stats["oracle_calls"] += len(jobs)
            try:
                answers = pool.map(_plan_one, jobs) if pool and len(jobs) > 1 else [_plan_one(j) for j in jobs]
            except TimeLimitReached:  # a planner call stopped at the deadline
                raise out_of_time() from None
            for (answer, seconds), c, job in zip(answers, batch, jobs):
                stats["oracle_seconds"] += seconds
                if isinstance(answer, PlanFailure):
                    if floor_fallback:
                        floor = _floor_plan(oracle, items, container, stats, remaining(), out_of_time)
                        if floor.plan is not None:
                            plans[:] = [floor.plan]
                            return finish(True)
                        answer = floor.noted(answer)
                    return finish(False, answer, c)
                if buffer == 0 and classes is None and not serves(answer, job[3]):
                    raise OracleError("the oracle returned a plan that does not honour the requested precedences")
                plans.append(answer)
                session.add(answer.cdg)
    finally:
        session.close()
        if pool:
            pool.close()
