"""Container optimisation (Sec. IV-C, VI-C): the cheapest box with a guarantee.

Two strategies over a catalogue sorted by cost:

``cheapest-first``
    Try containers in order of increasing cost; in each, first the offline
    planner (a box that cannot be packed offline cannot be packed in any order),
    then NDOP with a cap on plans; or QOP with a cap on tree nodes, whose first
    planner call is an offline plan itself (the offline check follows only a
    search that found no plan at all).  The first success wins.
``large-to-small``
    Spend a time budget from the largest box down: the largest is the most
    likely to succeed quickly, each success lowers the bar, and when the budget
    runs out the cheapest guarantee found so far is returned.

A container is only ever returned with its guarantee (plans or policy tree).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from anyorder.certify.caps import CapReached
from anyorder.certify.ndop import NdopResult, certify_ndop
from anyorder.certify.qop import QopResult, certify_qop
from anyorder.deadline import deadline_after, planning_deadline, remaining
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import Container, Item, ItemId, Plan
from anyorder.options import CertifyOptions, require_strategy_limit
from anyorder.oracle.base import Oracle, PlanFailure


@dataclass(frozen=True)
class Attempt:
    """One container tried: the outcome in a word, and how long it took."""

    container: str
    outcome: str  # "certified", "offline-failed", "not-certified", "capped" (a plan or node cap), "timeout"
    seconds: float
    detail: str = ""


@dataclass(frozen=True)
class ContainerChoice:
    """The outcome of :func:`optimise_container`.

    Attributes
    ----------
    container : Container or None
        The cheapest container with a guarantee, or None if none was found.
    result : Plan, NdopResult or QopResult or None
        The guarantee for it (an offline plan with ``offline_only``).
    attempts : tuple of Attempt
        Every container tried, in the order tried.
    stats : dict
        ``oracle_calls``, ``plans`` / ``nodes`` of the winner, ``seconds``.
    last_refuted : NdopResult or QopResult or None
        The last uncertified NDOP / QOP run (its counterexample explains the refusal).
    """

    container: Container | None
    result: Plan | NdopResult | QopResult | None
    attempts: tuple[Attempt, ...]
    stats: dict[str, Any] = field(default_factory=dict)
    last_refuted: NdopResult | QopResult | None = None


def optimise_container(
    items: Sequence[Item],
    catalogue: Sequence[Container],
    oracle: Oracle,
    options: CertifyOptions = CertifyOptions(),
    *,
    classes: Mapping[ItemId, str] | None = None,
    offline_only: bool = False,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> ContainerChoice:
    """Find the cheapest container of the catalogue with an offline / NDOP / QOP guarantee.

    Parameters
    ----------
    items : sequence of Item
    catalogue : sequence of Container
        Any order; sorted by cost here.
    oracle : Oracle
    options : CertifyOptions
        ``mode``, ``strategy`` (``large-to-small`` returns the best found within
        ``time_limit``), the caps per container (``max_plans``, ``max_nodes``), the
        time limit overall, and what the NDOP / QOP solvers use.
    classes : dict, optional
        Item id -> class name, as in :func:`~anyorder.certify.ndop.certify_ndop`.
    offline_only : bool
        Only the offline plan is asked for (``options.mode`` is not used).
    progress : callable, optional
        Receives ``{"stage", "container", ...}`` dicts.

    Returns
    -------
    ContainerChoice

    Examples
    --------
    >>> from anyorder.model import Item, Container
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]
    >>> boxes = [Container("big", 1, 1, 1), Container("small", 0.5, 0.5, 0.5)]
    >>> optimise_container(items, boxes, SyntheticOracle(keep_probability=0.5, seed=1)).container.name
    'small'
    """
    if not catalogue:
        raise InputError("the container catalogue is empty")
    require_strategy_limit(options)
    strategy, time_limit = options.strategy, options.time_limit
    start = time.perf_counter()
    deadline = deadline_after(time_limit)
    boxes = sorted(catalogue, key=lambda c: (c.cost, c.name))
    if strategy == "large-to-small":
        boxes = boxes[::-1]
    attempts: list[Attempt] = []
    best: tuple[Container, Any] | None = None
    refuted: NdopResult | QopResult | None = None
    oracle_calls = 0

    for box in boxes:
        if best is not None and strategy == "large-to-small" and box.cost >= best[0].cost:
            continue
        left = remaining(deadline)
        if left is not None and left <= 0:  # the limit came between two boxes: this one is the one it cut
            attempts.append(Attempt(box.name, "timeout", 0.0))
            break
        if progress:
            progress({"stage": "container", "container": box.name})
        t0 = time.perf_counter()
        qop = options.mode == "qop" and not offline_only
        outcome: Any = None
        offline: Plan | PlanFailure | None = None
        try:
            if qop:
                # QOP runs without an offline plan first: its first planner call is itself one (the first
                # arrival first), which is all an offline check would show.  Only a search that found no
                # plan at all is followed by the offline check, to tell an offline failure from a refutation.
                outcome = certify_qop(items, box, oracle, options.replace(time_limit=left), classes=classes,
                                      progress=progress)
                oracle_calls += outcome.stats.get("oracle_calls", 0)
            if outcome is None or not (outcome.certified or outcome.plans):
                oracle_calls += 1
                with planning_deadline(remaining(deadline)):
                    offline = oracle.plan(items, box)
        except TimeLimitReached as exc:
            attempts.append(Attempt(box.name, "timeout", time.perf_counter() - t0))
            oracle_calls += exc.stats.get("oracle_calls", 0)  # the search's calls spent before time ran out
            break
        if isinstance(offline, PlanFailure):
            attempts.append(Attempt(box.name, "offline-failed", time.perf_counter() - t0, offline.reason))
            continue
        if qop:
            ok = outcome.certified
        elif offline_only:
            outcome = offline
            ok = True
        else:
            left = remaining(deadline)  # the offline check took its share
            if left is not None and left <= 0:
                attempts.append(Attempt(box.name, "timeout", time.perf_counter() - t0))
                break
            in_box = options.replace(time_limit=left)
            try:
                outcome = certify_ndop(items, box, oracle, in_box, classes=classes, initial_plans=[offline],
                                       progress=progress)
            except TimeLimitReached as exc:
                attempts.append(Attempt(box.name, "timeout", time.perf_counter() - t0))
                oracle_calls += exc.stats.get("oracle_calls", 0)  # the calls spent before time ran out
                break
            oracle_calls += outcome.stats.get("oracle_calls", 0)
            ok = outcome.certified
        if not ok:
            refuted = outcome
        detail = "" if ok or outcome.failure is None else outcome.failure.reason
        word = "certified" if ok else "capped" if isinstance(getattr(outcome, "failure", None), CapReached) else "not-certified"
        attempts.append(Attempt(box.name, word, time.perf_counter() - t0, detail))
        if ok:
            best = (box, outcome)
            if strategy == "cheapest-first":
                break
    stats: dict[str, Any] = {"oracle_calls": oracle_calls, "seconds": round(time.perf_counter() - start, 6),
                             "containers_tried": len(attempts)}
    if best is None:
        return ContainerChoice(None, None, tuple(attempts), stats, refuted)
    box, outcome = best
    if isinstance(outcome, (NdopResult, QopResult)):
        stats.update({k: outcome.stats[k] for k in ("plans", "nodes", "leaves") if k in outcome.stats})
    return ContainerChoice(box, outcome, tuple(attempts), stats, refuted)
