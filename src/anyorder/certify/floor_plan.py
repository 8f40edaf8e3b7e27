"""A plan that packs in every arrival order: every item on the container floor and no CDG edge.

With no item resting on another, only a rolling item stopped by a neighbour, or a neighbour in the way of a
load, depends on anything; a floor plan whose CDG has no edges at all packs in every arrival order at the same
poses, so it is a certificate on its own (NDOP: one plan covers every order; QOP: the policy tree is one leaf).
QOP asks for it before its search, NDOP before it reports a refutation.  Only an oracle with a
``floor_only_planner()`` (the heightmap planner) is asked.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

from anyorder.deadline import planning_deadline
from anyorder.model import Container, Item, Plan
from anyorder.oracle.base import Oracle, PlanFailure


@dataclass(frozen=True)
class FloorAnswer:
    """What the floor-only question found.

    Attributes
    ----------
    plan : Plan or None
        A floor-only plan with no CDG edge, if one was found.
    asked : bool
        Whether the oracle was asked (it offers ``floor_only_planner()``).
    seconds : float
        How long the call took.
    why : str
        When asked and no plan came back: the planner's refusal, or how many edges its plan had.
    """

    plan: Plan | None
    asked: bool
    seconds: float = 0.0
    why: str = ""

    def noted(self, failure: PlanFailure) -> PlanFailure:
        """``failure`` with its reason saying what the question found (unchanged when it was not asked)."""
        if not (self.asked and self.why):
            return failure
        return replace(failure, reason=f"{failure.reason} (a plan with every item on the floor was tried as well: "
                                       f"{self.why})")


def order_free_plan(oracle: Oracle, items: Sequence[Item], container: Container,
                    seconds_left: float | None = None) -> FloorAnswer:
    """The oracle's floor-only plan when its CDG has no edges.

    Parameters
    ----------
    oracle : Oracle
        Asked only if it offers ``floor_only_planner()``.
    items : sequence of Item
    container : Container
    seconds_left : float, optional
        The planning deadline of the call (None: the caller's, if any).

    Returns
    -------
    FloorAnswer
        Its ``plan`` is None if the oracle has no floor-only planner, refuses, or plans an edge.

    Raises
    ------
    TimeLimitReached
        When the deadline passes during the call.

    Examples
    --------
    >>> from anyorder.oracle.planner import HeightmapPlanner
    >>> items = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05")]
    >>> answer = order_free_plan(HeightmapPlanner(resolution=0.01), items, Container("c", 0.3, 0.2, 0.1))
    >>> answer.asked, answer.plan.cdg.edges
    (True, ())
    >>> refused = order_free_plan(HeightmapPlanner(resolution=0.01), items, Container("c", 0.12, 0.12, 0.09))
    >>> refused.noted(PlanFailure("item b does not fit")).reason
    "item b does not fit (a plan with every item on the floor was tried as well: the items' smallest footprints need more floor than the container has)"
    """
    make = getattr(oracle, "floor_only_planner", None)
    if make is None:
        return FloorAnswer(None, False)
    start = time.perf_counter()
    with planning_deadline(seconds_left):
        answer = make().plan(items, container)
    seconds = time.perf_counter() - start
    if isinstance(answer, PlanFailure):
        return FloorAnswer(None, True, seconds, answer.reason)
    if answer.cdg.edges:
        n = len(answer.cdg.edges)
        return FloorAnswer(None, True, seconds, f"its CDG has {n} edge{'s' if n > 1 else ''}")
    return FloorAnswer(answer, True, seconds)
