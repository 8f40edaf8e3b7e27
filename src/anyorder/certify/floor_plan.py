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

from anyorder.deadline import planning_deadline
from anyorder.model import Container, Item, Plan
from anyorder.oracle.base import Oracle, PlanFailure


def order_free_plan(oracle: Oracle, items: Sequence[Item], container: Container,
                    seconds_left: float | None = None) -> tuple[Plan | None, bool, float]:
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
    (Plan or None, bool, float)
        The plan (None if the oracle has no floor-only planner, refuses, or its plan has an edge), whether
        the oracle was asked, and the seconds the call took.

    Raises
    ------
    TimeLimitReached
        When the deadline passes during the call.

    Examples
    --------
    >>> from anyorder.oracle.planner import HeightmapPlanner
    >>> items = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05")]
    >>> plan, asked, _ = order_free_plan(HeightmapPlanner(resolution=0.01), items, Container("c", 0.3, 0.2, 0.1))
    >>> asked, plan.cdg.edges
    (True, ())
    >>> order_free_plan(HeightmapPlanner(resolution=0.01), items, Container("c", 0.12, 0.12, 0.09))[0] is None
    True
    """
    make = getattr(oracle, "floor_only_planner", None)
    if make is None:
        return None, False, 0.0
    start = time.perf_counter()
    with planning_deadline(seconds_left):
        answer = make().plan(items, container)
    seconds = time.perf_counter() - start
    if isinstance(answer, PlanFailure) or answer.cdg.edges:
        return None, True, seconds
    return answer, True, seconds
