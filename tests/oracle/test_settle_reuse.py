"""Settling answers kept and given again: the same as settling afresh, wherever they are given."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import trimesh

from anyorder.model import Container, Item, Plan
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.geometry import make_pose, place
from anyorder.oracle.items import load_shape
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.settle import settle

YCB = [Item(n, f"ycb:{n}") for n in ("077_rubiks_cube", "061_foam_brick", "009_gelatin_box", "007_tuna_fish_can",
                                     "010_potted_meat_can")]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # open YCB scans are closed by their hulls
        yield


class _FreshSettling(HeightmapPlanner):
    """Settles every pose afresh, as the planner did before it kept answers."""

    def _settle(self, pile, shape, start, drop_limit):
        return settle(shape.mesh, start, [body.mesh for body in pile.bodies.values()], drop_limit=drop_limit)


def _answer(result: Plan | PlanFailure) -> str:
    if isinstance(result, PlanFailure):
        return f"failure {result.item}: {result.reason}"
    poses = {v: np.asarray(result.poses[v].matrix()).tolist() for v in result.order}
    return json.dumps([list(result.order), poses, sorted(map(list, result.cdg.edges)), result.grasps], default=str)


def _plank_on_blocks() -> tuple[trimesh.Trimesh, np.ndarray, list[trimesh.Trimesh]]:
    low = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.05, 0.1, 0.05]])
    high = trimesh.creation.box(bounds=[[0.15, 0.0, 0.0], [0.2, 0.1, 0.055]])
    plank = trimesh.creation.box((0.2, 0.08, 0.01))
    start = np.eye(4)
    start[:3, 3] = (0.1, 0.05, 0.0601)
    return plank, start, [low, high]


def test_settling_reports_the_supports_it_asked_about_and_the_box_it_swept() -> None:
    plank, start, (low, high) = _plank_on_blocks()
    far = trimesh.creation.box(bounds=[[0.25, 0.0, 0.0], [0.3, 0.1, 0.2]])  # beside the plank, never beneath it
    report: dict = {}
    rest = settle(plank, start, [far, low, high], 0.01, report=report)
    assert rest.reason is None and rest.turns == 1
    assert report["consulted"] == [1, 2]
    lo, hi = report["box"]
    assert lo[0] <= 0.0 + 1e-9 and hi[0] >= 0.2 - 1e-9 and np.all(lo <= hi)
    # the support it never asked about changes nothing: the same pose, float for float
    alone = settle(plank, start, [low, high], 0.01)
    assert np.array_equal(alone.transform, rest.transform) and alone.turns == rest.turns


def test_a_kept_answer_is_given_only_among_the_same_neighbours() -> None:
    planner = HeightmapPlanner(resolution=0.01)
    planner.stats = {}
    box = Container("c", 0.4, 0.3, 0.3)
    brick = load_shape(Item("brick", "box:0.1,0.05,0.02"))
    block = load_shape(Item("block", "box:0.1,0.1,0.05"))
    tall = load_shape(Item("tall", "box:0.1,0.1,0.058"))
    far = load_shape(Item("far", "box:0.05,0.05,0.05"))
    start = np.eye(4)
    start[:3, 3] = (0.14, 0.05, 0.062)  # 4 cm past the block's edge: it tips, nothing stops it
    pile = planner._start_pile(box, {"block": make_pose(np.eye(3), [0.05, 0.05, 0.025])}, {"block": block})
    first = planner._settle(pile, brick, start, 0.01)
    assert first.reason is not None and "settles_reused" not in planner.stats
    # a body far away, beyond what settling swept: the same answer, kept
    planner._accept(pile, "far", place(far, make_pose(np.eye(3), [0.35, 0.25, 0.025])),
                    make_pose(np.eye(3), [0.35, 0.25, 0.025]), None, None)
    assert planner._settle(pile, brick, start, 0.01) is first and planner.stats["settles_reused"] == 1
    # a body beneath the overhang: settled afresh, and now it rests on both
    planner._accept(pile, "tall", place(tall, make_pose(np.eye(3), [0.15, 0.05, 0.029])),
                    make_pose(np.eye(3), [0.15, 0.05, 0.029]), None, None)
    again = planner._settle(pile, brick, start, 0.01)
    assert again is not first and planner.stats["settles_reused"] == 1
    fresh = settle(brick.mesh, start, [b.mesh for b in pile.bodies.values()], drop_limit=0.01)
    assert again.reason == fresh.reason and np.array_equal(again.transform, fresh.transform)


def _same_calls(calls, **settings) -> int:
    """Plan each call on one planner that keeps settled poses and on one that settles afresh; the settles reused."""
    kept = HeightmapPlanner(**settings)
    fresh = _FreshSettling(**settings)
    reused = 0
    for items, box, precedences in calls:
        a = kept.plan(items, box, precedences=precedences)
        reused += kept.stats.get("settles_reused", 0)
        b = fresh.plan(items, box, precedences=precedences)
        assert _answer(a) == _answer(b)
        for counter in ("candidates", "verifications", "rejections", "backtracks"):
            assert kept.stats[counter] == fresh.stats[counter], counter
    return reused


def test_a_planner_keeping_settled_poses_plans_as_one_that_settles_afresh() -> None:
    """Calls on one planner, as container optimisation and NDOP make them: restarts, backtracking, a refutation."""
    snug = Container("snug", 0.16, 0.11, 0.16)  # packs after one restart
    low = Container("low", 0.17, 0.12, 0.12)  # refuted after three restarts and three placements undone
    roomy = Container("roomy", 0.25, 0.2, 0.16)
    calls = [
        (YCB, snug, ()),
        (YCB, low, ()),
        (YCB, roomy, ()),
        (YCB, roomy, (("010_potted_meat_can", "077_rubiks_cube"),)),
        (YCB, snug, (("007_tuna_fish_can", "061_foam_brick"),)),
    ]
    assert _same_calls(calls, resolution=0.01) > 0  # the answers were given again, not only computed


@pytest.mark.slow
def test_the_ndop_calls_of_a_real_set_in_the_mailer_are_the_same() -> None:
    """Set 5-0029 of docs/scale in the mailer: the offline plan and NDOP's two requests (the last refuted after
    restarts and four placements undone), then the medium box."""
    from anyorder.oracle.catalogue import default_catalogue

    boxes = {c.name: c for c in default_catalogue()}
    items = [Item(n, f"ycb:{s}") for n, s in (("scissors", "037_scissors"), ("strawberry", "012_strawberry"),
                                               ("extra_large_clamp", "052_extra_large_clamp"),
                                               ("cups", "065-d_cups"), ("fork", "030_fork"))]
    calls = [
        (items, boxes["mailer"], ()),
        (items, boxes["mailer"], (("scissors", "extra_large_clamp"),)),
        (items, boxes["mailer"], (("scissors", "extra_large_clamp"), ("extra_large_clamp", "fork"))),
        (items, boxes["medium-box"], ()),
    ]
    assert _same_calls(calls) > 100
