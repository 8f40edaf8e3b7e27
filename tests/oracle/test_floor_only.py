"""The floor-only planner: every item on the container floor, its own kept placements.

* On random sets of boxes, a floor-only plan puts every item's lowest point on the floor, and its CDG has no
  support edges (no item rests on another).
* Where the floor is too small but stacking fits, the plain planner stacks and the floor-only planner refuses: at
  once when the items' smallest footprints cover more cells than the floor, else after its search.
* Asking the floor-only planner leaves the plain planner's answers as a fresh planner's (the two share settling
  and grasps, not placements).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.model import Container, Item, Plan
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.geometry import place
from anyorder.oracle.items import load_shape
from anyorder.oracle.planner import HeightmapPlanner

BOX = Container("tray", 0.30, 0.20, 0.12)


def _lowest_point(item: Item, plan: Plan) -> float:
    return float(place(load_shape(item), plan.poses[item.id]).mesh.vertices[:, 2].min())


@settings(max_examples=8, deadline=None)
@given(st.lists(st.tuples(st.integers(4, 10), st.integers(4, 10), st.integers(3, 8)), min_size=2, max_size=4))
def test_a_floor_only_plan_stands_every_item_on_the_floor(sizes: list[tuple[int, int, int]]) -> None:
    items = [Item(f"b{k}", f"box:{a / 100},{b / 100},{c / 100}") for k, (a, b, c) in enumerate(sizes)]
    flat = HeightmapPlanner(resolution=0.01).floor_only_planner()
    plan = flat.plan(items, BOX)
    if isinstance(plan, PlanFailure):
        assert "does not fit" in plan.reason or "container" in plan.reason
        return
    for item in items:
        assert abs(_lowest_point(item, plan)) <= 1e-6
    assert plan.cdg.edges == ()  # boxes neither roll nor overhang: nothing depends on anything


def test_the_floor_only_planner_refuses_what_only_stacking_packs() -> None:
    items = [Item(f"slab{k}", "box:0.11,0.11,0.03") for k in range(2)]
    box = Container("narrow", 0.12, 0.12, 0.10)
    stacked = HeightmapPlanner(resolution=0.01).plan(items, box)
    assert isinstance(stacked, Plan) and len(stacked.cdg.edges) == 1
    planner = HeightmapPlanner(resolution=0.01).floor_only_planner()
    flat = planner.plan(items, box)
    assert isinstance(flat, PlanFailure) and planner.stats["refuted_by"] == "floor area"  # 2 x 11 x 11 cells > 12 x 12
    one_more = [Item("slab", "box:0.11,0.11,0.03"), Item("cube", "box:0.02,0.02,0.02")]  # the cells suffice: searched
    searched = planner.plan(one_more, box)
    assert isinstance(searched, PlanFailure) and "refuted_by" not in planner.stats and "does not fit" in searched.reason


def test_asking_the_floor_only_planner_leaves_the_plain_answers_unchanged() -> None:
    items = [Item("a", "box:0.12,0.10,0.04"), Item("b", "box:0.12,0.10,0.04"), Item("c", "cylinder:0.03,0.06"),
             Item("d", "box:0.16,0.12,0.03")]
    box = Container("small", 0.20, 0.15, 0.15)
    planner = HeightmapPlanner(resolution=0.01)
    before = planner.plan(items, box)
    flat = planner.floor_only_planner()
    assert flat._settled is planner._settled and flat._placements is not planner._placements
    flat.plan(items, box)
    again = planner.plan(items, box)
    fresh = HeightmapPlanner(resolution=0.01).plan(items, box)
    for plan in (before, again):
        assert isinstance(plan, Plan) and plan.order == fresh.order and plan.cdg.edges == fresh.cdg.edges
        for v in fresh.order:
            assert np.allclose(plan.poses[v].matrix(), fresh.poses[v].matrix(), atol=1e-12)
    assert fresh.cdg.edges  # the plain planner stacks here: the two rules differ
