"""The heightmap planner: every placement verified, CDG orders feasible, requests honoured."""

from __future__ import annotations

import warnings
from itertools import permutations

import numpy as np
import pytest

from anyorder.errors import InputError
from anyorder.model import Container, Item, Plan, Pose
from anyorder.oracle.base import Oracle, PhysicsParams, PlanFailure
from anyorder.oracle.planner import HeightmapPlanner, buffer_load, first_fitting_container, plan_to_json

PARAMS = PhysicsParams()
TOL = PARAMS.penetration_tolerance
BOXES = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05"), Item("c", "box:0.2,0.1,0.05")]
YCB = [Item(n, f"ycb:{n}") for n in ("077_rubiks_cube", "061_foam_brick", "009_gelatin_box", "007_tuna_fish_can")]
SNUG = Container("snug", 0.2, 0.1, 0.2)  # the three boxes must stack: c below, a and b on top


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # open YCB scans are closed by their hulls
        yield


def _planner(**kw) -> HeightmapPlanner:
    return HeightmapPlanner(resolution=kw.pop("resolution", 0.01), **kw)


def test_it_is_an_oracle():
    assert isinstance(_planner(), Oracle)


def test_three_boxes_every_placement_passes_every_check(plan_checker):
    plan = _planner().plan(BOXES, SNUG)
    assert isinstance(plan, Plan), plan
    assert sorted(plan.order) == ["a", "b", "c"]
    check = plan_checker(plan, BOXES, SNUG)
    assert check.pairwise_clear()
    assert check.order_feasible(plan.order)
    # a and b rest on c, nothing else fits
    assert plan.order[0] == "c"
    assert {tuple(e) for e in plan.cdg.edges} == {("c", "a"), ("c", "b")}
    for order in permutations("abc"):
        assert plan.cdg.is_compatible(order) == check.order_feasible(order)


def test_ycb_set_every_compatible_order_is_feasible(plan_checker):
    box = Container("small", 0.16, 0.12, 0.16)
    planner = _planner()
    plan = planner.plan(YCB, box)
    assert isinstance(plan, Plan), plan
    check = plan_checker(plan, YCB, box)
    assert check.pairwise_clear()
    for k in range(1, len(plan.order) + 1):
        assert check.stable(frozenset(plan.order[:k]))
    compatible = [o for o in permutations(plan.order) if plan.cdg.is_compatible(o)]
    assert plan.order in compatible
    for order in compatible:
        assert check.order_feasible(order), order
    assert planner.stats["verifications"] >= len(YCB)
    assert planner.stats["seconds"] > 0


def test_precedences_are_respected():
    plan = _planner().plan(BOXES, Container("wide", 0.4, 0.2, 0.1), precedences=[("b", "a"), ("a", "c")])
    assert isinstance(plan, Plan), plan
    assert plan.order == ("b", "a", "c")


def test_fixed_items_keep_their_poses_and_come_first(plan_checker):
    fixed = {"a": Pose(Pose.identity().rotation, (0.25, 0.05, 0.025))}
    plan = _planner().plan(BOXES, Container("wide", 0.4, 0.2, 0.1), fixed=fixed)
    assert isinstance(plan, Plan), plan
    assert plan.order[0] == "a" and plan.poses["a"] == fixed["a"]
    assert plan_checker(plan, BOXES, Container("wide", 0.4, 0.2, 0.1)).pairwise_clear()


def test_prior_poses_are_matched_first():
    wide = Container("wide", 0.4, 0.2, 0.1)
    planner = _planner()
    first = planner.plan(BOXES, wide)
    assert isinstance(first, Plan)
    head = first.order[0]
    again = planner.plan(BOXES, wide, fixed={head: first.poses[head]}, prior=first)
    assert isinstance(again, Plan)
    assert dict(again.poses) == dict(first.poses)


def test_a_prior_pose_that_no_longer_holds_is_replaced(plan_checker):
    # frictionless, and a little roomier than the boxes, so that no wall can wedge a box in mid-air
    # (upright balance only: without friction any tilt of gravity slides every item)
    roomy, frictionless = Container("roomy", 0.21, 0.11, 0.2), PhysicsParams(mu=0.0)
    first = _planner(params=frictionless, tilt_margin=0.0).plan(BOXES, roomy)  # c on the floor, a and b on it
    assert isinstance(first, Plan) and first.order[0] == "c"
    planner = _planner(params=frictionless, tilt_margin=0.0)
    again = planner.plan(BOXES, roomy, prior=first, precedences=[("a", "c")])  # now a must go first
    assert isinstance(again, Plan), again
    assert again.order[0] == "a"
    assert again.poses["a"] != first.poses["a"]  # the old pose would float
    rejected = planner.stats["rejections"]
    assert rejected.get("settling", 0) + rejected.get("equilibrium", 0) >= 1  # nothing under the old pose
    assert plan_checker(again, BOXES, roomy).order_feasible(again.order)


def test_without_friction_the_tilt_margin_lets_nothing_stand_away_from_the_walls():
    roomy, frictionless = Container("roomy", 0.21, 0.11, 0.2), PhysicsParams(mu=0.0)
    planner = _planner(params=frictionless)  # the default 3-degree margin: a tilt slides a frictionless box
    assert isinstance(planner.plan(BOXES, roomy), PlanFailure)
    assert planner.stats["rejections"].get("equilibrium", 0) >= 1
    with pytest.raises(InputError, match="tilt_margin"):
        _planner(tilt_margin=-1.0)


def test_an_item_larger_than_the_container_fails_clearly():
    items = BOXES + [Item("plank", "box:0.5,0.05,0.05")]
    result = _planner().plan(items, Container("wide", 0.4, 0.2, 0.1))
    assert isinstance(result, PlanFailure)
    assert result.item == "plank"
    assert "item plank does not fit" in result.reason and "exceeds container wide" in result.reason
    assert "seconds" in result.stats


def test_no_room_fails_naming_the_item():
    result = _planner().plan(BOXES, Container("tiny", 0.2, 0.1, 0.06))
    assert isinstance(result, PlanFailure)
    assert result.item in {"a", "b"} and result.reason.startswith(f"item {result.item} does not fit")


def test_first_fitting_container_takes_the_cheapest_that_packs():
    small, snug, big = Container("small", 0.15, 0.1, 0.1), SNUG, Container("big", 0.5, 0.4, 0.3)
    container, plan, tried = first_fitting_container(_planner(), BOXES, [big, snug, small])
    assert container == snug and isinstance(plan, Plan)
    assert [t[0] for t in tried] == ["small", "snug"] and tried[-1][1] == "packed"
    doc = plan_to_json(plan, container)
    assert doc["order"] == list(plan.order) and len(doc["poses"]["a"]) == 4
    with pytest.raises(InputError, match="empty"):
        first_fitting_container(_planner(), BOXES, [])


def test_buffer_lets_a_later_larger_item_go_first(plan_checker):
    # c (largest) arrives last; with a buffer of 2 the planner holds a and b for it
    wide = Container("wide", 0.4, 0.2, 0.1)
    arrival = [("a", "b"), ("b", "c")]
    planner = _planner()
    plan = planner.plan(BOXES, wide, precedences=arrival, buffer=2)
    assert isinstance(plan, Plan), plan
    assert planner.stats["arrival"] == ["a", "b", "c"]
    assert plan.order[0] == "c"
    assert buffer_load(["a", "b", "c"], plan.order) <= 2
    assert plan_checker(plan, BOXES, wide).order_feasible(plan.order)
    unbuffered = planner.plan(BOXES, wide, precedences=arrival)
    assert unbuffered.order == ("a", "b", "c")


def test_buffer_holds_an_item_that_does_not_fit_yet(plan_checker):
    # f is already in the box; the plank a tips over f alone and fits only once c stands beside f.
    # Without friction no wall can wedge the plank in place.
    shelf = Container("shelf", 0.21, 0.11, 0.1)
    frictionless = PhysicsParams(mu=0.0)  # upright balance only: without friction any tilt slides every item
    items = [Item("f", "box:0.09,0.1,0.05"), Item("a", "box:0.2,0.1,0.03"), Item("c", "box:0.1,0.1,0.05")]
    fixed = {"f": Pose(Pose.identity().rotation, (0.045, 0.05, 0.025))}
    arrival = [("f", "a"), ("a", "c")]
    direct = _planner(params=frictionless, tilt_margin=0.0).plan(items, shelf, fixed=fixed, precedences=arrival)
    assert isinstance(direct, PlanFailure) and direct.item == "a"
    planner = _planner(params=frictionless, tilt_margin=0.0)
    plan = planner.plan(items, shelf, fixed=fixed, precedences=arrival, buffer=1)
    assert isinstance(plan, Plan), plan
    assert plan.order == ("f", "c", "a")
    assert planner.stats["arrival"] == ["f", "a", "c"]
    assert buffer_load(["f", "a", "c"], plan.order) == 1
    assert plan_checker(plan, items, shelf).order_feasible(plan.order)
    assert set(plan.grasps) == {"a", "c"}  # the fixed item is not loaded


def test_buffer_load_brute_force():
    ids = ["a", "b", "c", "d"]
    for arrival in permutations(ids):
        for order in permutations(ids):
            held, packed, worst = set(), 0, 0
            for v in arrival:
                held.add(v)
                while packed < 4 and order[packed] in held:
                    held.discard(order[packed])
                    packed += 1
                worst = max(worst, len(held))
            assert buffer_load(arrival, order) == worst


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"precedences": [("a", "zz")]}, "unknown item 'zz'"),
        ({"precedences": [("a", "b"), ("b", "a")]}, "cycle"),
        ({"fixed": {"b": Pose.identity()}, "precedences": [("a", "b")]}, "before fixed item"),
        ({"buffer": -1}, "buffer"),
    ],
)
def test_bad_requests(kwargs, message):
    with pytest.raises(InputError, match=message):
        _planner().plan(BOXES, SNUG, **kwargs)


def test_bad_parameters():
    for kw in ({"resolution": 0.0}, {"yaw_steps": 0}, {"max_tries": 0}, {"score_pool": 0}):
        with pytest.raises(InputError):
            HeightmapPlanner(**kw)


def test_poses_are_rigid_and_inside():
    plan = _planner().plan(BOXES, SNUG)
    for pose in plan.poses.values():
        r = np.array(pose.rotation)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)


def test_an_item_the_gripper_cannot_hold_fails_with_a_reason():
    # The dice is too small for the suction cup in every orientation: a failure, not a crash.
    dice = [Item("dice", "ycb:062_dice"), Item("brick", "box:0.05,0.05,0.05")]
    planner = _planner()
    first = planner.plan(dice, Container("c", 0.3, 0.2, 0.1))
    passed_over = planner.stats["ungraspable"]
    again = planner.plan(dice, Container("c", 0.3, 0.2, 0.1))  # its placement search is kept: the same answer
    for answer in (first, again):
        assert isinstance(answer, PlanFailure) and answer.item == "dice" and "grasp" in answer.reason
    assert again.reason == first.reason and passed_over > 0 and planner.stats["placements_reused"] > 0


class _LidFirst(HeightmapPlanner):
    """The lid fits only on an empty floor (a stand-in for a large flat item)."""

    def _place_item(self, pile, shape, prior_pose):
        if shape.item.id == "lid" and pile.order:
            return "the lid fits only on the empty floor"
        return super()._place_item(pile, shape, prior_pose)


def test_an_item_that_fails_late_is_retried_first():
    items = [Item("cube", "box:0.06,0.06,0.06"), Item("lid", "box:0.1,0.1,0.01")]  # the cube is larger: first
    box = Container("c", 0.3, 0.2, 0.1)
    assert isinstance(_LidFirst(resolution=0.01, retries=0).plan(items, box), PlanFailure)
    planner = _LidFirst(resolution=0.01)
    plan = planner.plan(items, box)
    assert isinstance(plan, Plan) and plan.order[0] == "lid" and planner.stats["retries"] == 1
    # a required order is never broken to do so
    assert isinstance(_LidFirst(resolution=0.01).plan(items, box, precedences=[("cube", "lid")]), PlanFailure)


class _LidsFirst(HeightmapPlanner):
    """Each lid fits only while no cube is in the box (a stand-in for large flat items that need the floor)."""

    def _place_item(self, pile, shape, prior_pose):
        if shape.item.id.startswith("lid") and any(v.startswith("cube") for v in pile.order):
            return "the lid fits only beside other lids"
        return super()._place_item(pile, shape, prior_pose)


def test_restarts_with_every_failing_item_first_pack_what_one_restart_refutes():
    items = [Item("cube", "box:0.06,0.06,0.06"), Item("lid1", "box:0.1,0.1,0.01"), Item("lid2", "box:0.1,0.1,0.01")]
    box = Container("c", 0.3, 0.2, 0.1)
    one = _LidsFirst(resolution=0.01, retries=1, backtracks=0).plan(items, box)
    assert isinstance(one, PlanFailure) and one.item == "lid1"
    assert one.reason.endswith("(packed again 1 times: lid1 first; each failed)")  # the refutation says what was tried
    planner = _LidsFirst(resolution=0.01)
    plan = planner.plan(items, box)
    assert isinstance(plan, Plan) and set(plan.order[:2]) == {"lid1", "lid2"} and planner.stats["retries"] == 2


def test_backtracking_packs_a_case_the_greedy_pass_refutes():
    """a must come first; its best position (the corner, lengthwise) leaves no full-length strip for b."""
    items = [Item("a", "box:0.1,0.12,0.05"), Item("b", "box:0.3,0.1,0.05")]
    strip = Container("strip", 0.3, 0.2, 0.06)
    greedy = HeightmapPlanner(resolution=0.01, backtracks=0)
    assert isinstance(greedy.plan(items, strip, precedences=[("a", "b")]), PlanFailure)
    planner = HeightmapPlanner(resolution=0.01)
    plan = planner.plan(items, strip, precedences=[("a", "b")])
    assert isinstance(plan, Plan) and plan.order == ("a", "b")
    assert planner.stats["backtracks"] == ["a"]
    # a was turned: it now spans 0.12 m along x and leaves the strip y in [0.1, 0.2] to b
    lo, hi = (np.asarray(plan.poses["a"].translation) + s * np.array([0.06, 0.05, 0.025]) for s in (-1, 1))
    assert lo == pytest.approx([0.0, 0.0, 0.0], abs=1e-6) and hi == pytest.approx([0.12, 0.1, 0.05], abs=1e-6)


def test_a_refutation_after_backtracking_says_what_was_undone():
    items = [Item("a", "box:0.1,0.12,0.05"), Item("b", "box:0.3,0.11,0.05")]  # b fits beside a in no orientation
    result = HeightmapPlanner(resolution=0.01).plan(items, Container("strip", 0.3, 0.2, 0.06), precedences=[("a", "b")])
    assert isinstance(result, PlanFailure) and result.item == "b"
    # a is the only placement to undo; each placement is revisited once.  No restart: b is free to go only
    # after a, so packing again with b first would repeat the attempt step for step
    assert result.reason.endswith("(1 placement undone and placed elsewhere (a); each failed)")
    with pytest.raises(InputError, match="backtracks"):
        HeightmapPlanner(backtracks=-1)


def _unskipped(kind, **kwargs):
    """A planner of class ``kind`` whose dead ends never skip the restart (as before it was skipped)."""
    planner = kind(**kwargs)
    planner.skip_repeated_restarts = False
    return planner


@pytest.mark.parametrize("case", ["strip refuted", "strip packed", "lid required late", "lids"])
def test_a_skipped_restart_gives_what_the_restart_gave(case):
    """A restart that would repeat its attempt is skipped: the same plan or failure, one attempt fewer."""
    strip = Container("strip", 0.3, 0.2, 0.06)
    box = Container("c", 0.3, 0.2, 0.1)
    kind, items, container, precedences = {
        "strip refuted": (HeightmapPlanner, [Item("a", "box:0.1,0.12,0.05"), Item("b", "box:0.3,0.11,0.05")],
                          strip, [("a", "b")]),
        "strip packed": (HeightmapPlanner, [Item("a", "box:0.1,0.12,0.05"), Item("b", "box:0.3,0.1,0.05")],
                         strip, [("a", "b")]),
        "lid required late": (_LidFirst, [Item("cube", "box:0.06,0.06,0.06"), Item("lid", "box:0.1,0.1,0.01")],
                              box, [("cube", "lid")]),
        "lids": (_LidsFirst, [Item("cube", "box:0.06,0.06,0.06"), Item("lid1", "box:0.1,0.1,0.01"),
                              Item("lid2", "box:0.1,0.1,0.01")], box, []),
    }[case]
    skipping, restarting = kind(resolution=0.01), _unskipped(kind, resolution=0.01)
    new = skipping.plan(items, container, precedences=precedences)
    old = restarting.plan(items, container, precedences=precedences)
    assert type(new) is type(old)
    if isinstance(old, Plan):
        assert new.order == old.order and new.poses == old.poses and new.cdg.edges == old.cdg.edges
    else:
        assert new.item == old.item and new.reason.split(" (")[0] == old.reason.split(" (")[0]
        assert skipping.stats["backtracks"] == restarting.stats["backtracks"]
    assert skipping.stats.get("retries", 0) <= restarting.stats.get("retries", 0)
    # "lids" restarts for real (lid1 was passed over for the cube): nothing is skipped there
    skipped = skipping.stats.get("retries", 0) < restarting.stats.get("retries", 0)
    assert skipped == (case != "lids")
