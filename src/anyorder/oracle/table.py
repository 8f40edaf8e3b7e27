"""An oracle that knows a finite list of feasible plans and nothing else.

It answers a request with the first listed plan that keeps the fixed items at
their poses and admits an order honouring the precedences — with a buffer of k,
one whose greedy buffer never overflows on such an arrival order (the plan's
own order breaks ties, which is optimal: after the forced part, arrivals in a
topological order of the plan never add to the buffer).  Over the list it is
complete, which makes it the right tool for worked examples (the paper's Fig. 5
and Fig. 8) and for replaying plans found elsewhere.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from anyorder.compat import buffer_compatible
from anyorder.errors import InputError
from anyorder.graphs import CycleError, topological_order
from anyorder.model import Container, Edge, Item, ItemId, Plan, Pose
from anyorder.oracle.base import PlanFailure


class TableOracle:
    """Offline-Pack over an explicit list of plans.

    Parameters
    ----------
    plans : sequence of Plan
        Feasible plans, tried in this order.
    pose_decimals : int
        Fixed poses match when equal after rounding to this many decimals.

    Examples
    --------
    >>> from anyorder.model import CDG, Container, Item, Plan, Pose
    >>> p = Plan(("a", "b"), {"a": Pose.identity(), "b": Pose.identity()}, CDG(("a", "b"), [("a", "b")]))
    >>> oracle = TableOracle([p])
    >>> items = [Item("a", "box:1,1,1"), Item("b", "box:1,1,1")]
    >>> oracle.plan(items, Container("c", 1, 1, 1), precedences=[("b", "a")]).reason
    'no listed plan serves the request'
    """

    def __init__(self, plans: Sequence[Plan], pose_decimals: int = 6) -> None:
        self.plans = list(plans)
        self.decimals = pose_decimals
        self.calls = 0

    def _same(self, a: Pose, b: Pose) -> bool:
        flat_a = [x for row in a.rotation for x in row] + list(a.translation)
        flat_b = [x for row in b.rotation for x in row] + list(b.translation)
        return all(round(x - y, self.decimals) == 0 for x, y in zip(flat_a, flat_b))

    def plan(
        self,
        items: Sequence[Item],
        container: Container,
        *,
        fixed: Mapping[ItemId, Pose] | None = None,
        prior: Plan | None = None,
        precedences: Sequence[Edge] = (),
        buffer: int = 0,
    ) -> Plan | PlanFailure:
        """The first listed plan serving the request, its order an extension of both."""
        self.calls += 1
        ids = [i.id for i in items]
        fixed = dict(fixed or {})
        for plan in self.plans:
            if sorted(plan.cdg.items) != sorted(ids):
                raise InputError("a listed plan is over other items than the request")
            if any(not self._same(plan.poses[v], pose) for v, pose in fixed.items()):
                continue
            if buffer:
                try:
                    arrival = topological_order(list(plan.order), precedences)
                except CycleError as exc:
                    raise InputError(f"the requested precedences contain a {exc}") from None
                if buffer_compatible(arrival, plan.cdg, buffer).compatible:
                    return plan
                continue
            try:
                order = topological_order(list(plan.order), list(plan.cdg.edges) + list(precedences))
            except CycleError:
                continue
            return Plan(tuple(order), dict(plan.poses), plan.cdg, dict(plan.grasps))
        return PlanFailure("no listed plan serves the request")
