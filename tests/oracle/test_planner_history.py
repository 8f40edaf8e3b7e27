"""A planner's answer for a set depends on the set, the container and its settings, never on what it planned before.

A batch worker keeps one planner for every set it runs, so a set's row must not depend on which sets the worker
planned first. The cases are real sets of ``docs/scale/datasets/5.jsonl`` whose items have orientations the
suction gripper cannot grasp (the fork, the scissors, the clamps, the toy airplane, the sponge), and the tests assert
that such orientations are met, so that they cannot pass without the case they are about.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from anyorder.model import Plan
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.catalogue import default_catalogue, find_container
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner

DATASET = Path(__file__).resolve().parents[2] / "docs" / "scale" / "datasets" / "5.jsonl"
# counters that say how much was computed again rather than what was found
_EFFORT = ("seconds", "cdg_seconds", "settles_reused")


@pytest.fixture(autouse=True)
def _quiet():
    logging.getLogger("anyorder").setLevel(logging.ERROR)  # meshes replaced by their hulls
    yield
    logging.getLogger("anyorder").setLevel(logging.NOTSET)


def _set(set_id: str):
    for line in DATASET.read_text().splitlines():
        record = json.loads(line)
        if record["id"] == set_id:
            return items_from_json(record["items"]).items
    raise KeyError(set_id)


def _box(name: str):
    return find_container(default_catalogue(), name)


def _answer(result: Plan | PlanFailure) -> tuple:
    """Everything a plan or failure says: order, poses, CDG and grasps; or the item and the reason."""
    if isinstance(result, Plan):
        return ("plan", result.order, tuple(result.poses[v] for v in result.order), result.cdg.edges,
                tuple(sorted(result.grasps.items())))
    return ("failure", result.item, result.reason)


def _found(stats: dict) -> dict:
    return {k: _found(v) if isinstance(v, dict) else v for k, v in stats.items() if k not in _EFFORT}


# (set, box, planner settings, the sets the warm planner plans first).  5-0031 in the large box with two tries per
# item is a plan whose candidates include orientations without a grasp (the fork's, the large clamp's); 5-0005 in
# the large box is a refutation (the hammer) after restarts, with the toy airplane's and the sponge's.
CASES = [
    ("5-0031", "large-box", {"max_tries": 2}, [("5-0031", "large-box"), ("5-0009", "mailer")]),
    ("5-0005", "large-box", {}, [("5-0005", "large-box")]),
]


@pytest.mark.parametrize(("set_id", "box", "settings", "before"), CASES, ids=[c[0] for c in CASES])
def test_a_planner_that_planned_other_sets_answers_as_a_fresh_one(set_id, box, settings, before) -> None:
    items, container = _set(set_id), _box(box)
    fresh = HeightmapPlanner(**settings)
    expected = fresh.plan(items, container)
    assert fresh.stats.get("ungraspable", 0) > 0  # candidates in orientations without a grasp were met
    warm = HeightmapPlanner(**settings)
    for other, other_box in before:
        warm.plan(_set(other), _box(other_box))
        assert warm.stats.get("ungraspable", 0) > 0
    found = warm.plan(items, container)
    assert _answer(found) == _answer(expected)
    assert warm.stats.get("placements_reused", 0) > 0  # it planned this set before: its searches are kept
    # without the kept placement searches, the same search step for step: candidates, verifications, rejections
    # by check, restarts, undone placements (the other kept answers change none of it)
    warm._placements.clear()
    found = warm.plan(items, container)
    assert _answer(found) == _answer(expected)
    assert _found(warm.stats) == _found(fresh.stats)


def test_a_reduced_effort_planner_shares_grasps_and_answers_as_a_fresh_one() -> None:
    """The speculative planner of QOP shares the full planner's kept grasps; both answer as fresh planners do."""
    items, container = _set("5-0031"), _box("large-box")
    planner = HeightmapPlanner(max_tries=2)
    planner.plan(_set("5-0009"), _box("mailer"))
    quick = planner.reduced_effort()
    assert quick._grasp_cache is planner._grasp_cache
    assert _answer(quick.plan(items, container)) == _answer(HeightmapPlanner(max_tries=2, backtracks=0).plan(
        items, container))
    assert _answer(planner.plan(items, container)) == _answer(HeightmapPlanner(max_tries=2).plan(items, container))


def test_a_kept_container_with_fixed_items_answers_as_a_fresh_build() -> None:
    """QOP asks for plans around the same fixed items again and again; the planner keeps the container with them
    in it (a copy each call), and every call answers as a fresh planner does, also after a call that packed
    around the kept pile (which must not change it)."""
    items, container = _set("5-0009"), _box("large-box")
    first = HeightmapPlanner().plan(items, container)
    assert isinstance(first, Plan)
    fixed = {v: first.poses[v] for v in first.order[:2]}
    planner = HeightmapPlanner()
    answers = [_answer(planner.plan(items, container, fixed=fixed)) for _ in range(3)]
    assert len(planner._fixed_piles) == 1  # built once, reused twice
    assert answers[0][0] == "plan" and answers == [_answer(HeightmapPlanner().plan(items, container, fixed=fixed))] * 3
    fewer = {v: fixed[v] for v in first.order[:1]}  # another prefix: another kept pile, the same answers as fresh
    assert _answer(planner.plan(items, container, fixed=fewer)) == _answer(
        HeightmapPlanner().plan(items, container, fixed=fewer))
    assert len(planner._fixed_piles) == 2
    # one item more than a kept prefix: its pile is the kept one's copy with that item placed
    more = {v: first.poses[v] for v in first.order[:3]}
    placed: list[str] = []
    accept = planner._accept
    planner._accept = lambda pile, v, *rest: placed.append(v) or accept(pile, v, *rest)
    assert _answer(planner.plan(items, container, fixed=more)) == _answer(
        HeightmapPlanner().plan(items, container, fixed=more))
    assert placed[0] == first.order[2] and first.order[0] not in placed and first.order[1] not in placed


def test_kept_placement_searches_answer_as_fresh_ones() -> None:
    """The planner keeps each item's placement search by the pile it met (the items in it, their poses, how each was
    put in) and gives it again only for the same pile: two orders with a common start share their first placements,
    an item fixed at a pose is another pile than the same item planned there, and every answer is a fresh planner's."""
    items, container = _set("5-0009"), _box("large-box")
    planner = HeightmapPlanner()
    first = planner.plan(items, container)
    assert isinstance(first, Plan)
    order = first.order
    again = [*order[:2], *reversed(order[2:])]  # the same start, then another order
    chain = list(zip(again, again[1:]))
    answer = planner.plan(items, container, precedences=chain)
    assert planner.stats.get("placements_reused", 0) >= 2  # the first two placements, at least (counted per call)
    assert _answer(answer) == _answer(HeightmapPlanner().plan(items, container, precedences=chain))
    fixed = {order[0]: first.poses[order[0]]}
    seen = len(planner._placements)
    answer = planner.plan(items, container, fixed=fixed, precedences=chain)
    assert len(planner._placements) > seen  # the fixed first item is a pile of its own: searched anew
    assert _answer(answer) == _answer(HeightmapPlanner().plan(items, container, fixed=fixed, precedences=chain))
    with_prior = planner.plan(items, container, prior=first, precedences=chain)
    assert _answer(with_prior) == _answer(HeightmapPlanner().plan(items, container, prior=first, precedences=chain))
