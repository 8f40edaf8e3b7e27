"""The planner's loading and non-overlap tests are at least as strict as the certificate checker's, on real items
near touching.

Whenever the checker (:mod:`anyorder.proofs.geometry_check`, its own shapes
shrunk by half the tolerance) finds an item in the top-down sweep of another
item and its gripper, the planner (:mod:`anyorder.oracle.loading`) must have
found it too, or the CDG the planner builds lets the checker reject the plan;
whenever the checker finds two items interpenetrating, the planner's collision
test (:mod:`anyorder.oracle.collision`) must have rejected the placement.

The corpus is every pair of items of the recorded piles of ``tests/data`` whose
bounding boxes come within 5 mm of each other, each item in turn the load (with
the gripper at its first grasp, and alone), the other moved from its recorded
pose along a few seeded directions (the first straight up): at 0 and +-2 mm
and, where the checker's verdict changes within 2 mm, bisected to within
2 mm / 2**6 of the change on the checker's rejecting side, where a looser
planner misses it.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import pytest

from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import DEFAULT_TOLERANCE, CollisionScene
from anyorder.oracle.gripper import Gripper, grasp_candidates, gripper_mesh
from anyorder.oracle.loading import loading_obstructions
from anyorder.proofs.geometry_check import _Shrunk, _Sweep
from anyorder.proofs.gripper_model import GripperModel, gripper_shape
from anyorder.proofs.shapes import Body, place, shrunk
from recorded_cases import placed_bodies, recorded_case

PILES = ("apple_over_soup.json", "apple_on_toy_airplane.json", "bleach_bottle_on_fork.json",
         "bowl_on_mustard_bottle.json", "clamp_on_fork.json")
TOL = DEFAULT_TOLERANCE
REACH = 0.002
BISECTIONS = 6
DIRECTIONS = 2
NEAR = 0.005


def _moved(body: PlacedBody, shift: np.ndarray) -> PlacedBody:
    matrix = np.asarray(body.transform, dtype=float).copy()
    matrix[:3, 3] += shift
    mesh = body.local_mesh.copy()
    mesh.apply_transform(matrix)
    return PlacedBody(body.id, mesh, body.mass, matrix[:3, 3].copy(), body.local_mesh, matrix)


def _checker_body(body: PlacedBody) -> Body:
    """The body as the checker builds it from a certificate: the local mesh data and the pose."""
    return place(body.id, np.asarray(body.local_mesh.vertices), np.asarray(body.local_mesh.faces), body.mass,
                 np.asarray(body.transform, dtype=float))


def _checker_sweep(load: PlacedBody, grasp: np.ndarray | None, rise: float):
    """The checker's test "does this obstacle reach into the load's sweep" (its shapes, its shrink, its sweep), as
    check_plan_geometry builds it, for a load with or without a gripper, lowered from ``rise`` above its pose."""
    body = _checker_body(load)
    parts = [_Shrunk(body.mesh, TOL).mesh]
    if grasp is not None:
        parts.append(shrunk(gripper_shape(GripperModel(), body, grasp), TOL / 2))
    sweep = _Sweep(parts, rise)
    return lambda obstacle: sweep.meets(_Shrunk(_checker_body(obstacle).mesh, TOL))


def _pairs() -> Iterator[tuple[str, PlacedBody, PlacedBody]]:
    for pile in PILES:
        _, items, order, poses = recorded_case(pile)
        bodies = placed_bodies(items, order, poses)
        for load, obstacle in itertools.permutations(bodies, 2):
            (a_lo, a_hi), (b_lo, b_hi) = load.mesh.bounds, obstacle.mesh.bounds
            if np.all(a_lo - NEAR <= b_hi) and np.all(b_lo - NEAR <= a_hi):
                yield f"{pile}:{load.id}<-{obstacle.id}", load, obstacle


def _directions(rng: np.random.Generator) -> list[np.ndarray]:
    out = [np.array([0.0, 0.0, 1.0])]  # raising what is in the way: supports turn into blockers
    for _ in range(DIRECTIONS - 1):
        d = rng.normal(size=3)
        out.append(d / np.linalg.norm(d))
    return out


def _cases(name: str, obstacle: PlacedBody, rejects, rng: np.random.Generator, reach: float = REACH,
           bisections: int = BISECTIONS) -> Iterator[tuple[str, PlacedBody, bool]]:
    """(name, obstacle moved, the checker's verdict): along each direction at 0 and +-reach, and bisected to the
    checker's edge where its verdict changes."""
    for d in _directions(rng):
        verdicts = {}
        for s in (-reach, 0.0, reach):
            moved = _moved(obstacle, s * d)
            verdicts[s] = rejects(moved)
            yield name, moved, verdicts[s]
        for a, b in ((0.0, -reach), (0.0, reach)):
            if verdicts[a] == verdicts[b]:
                continue
            free, hit = (a, b) if verdicts[b] else (b, a)
            for _ in range(bisections):
                mid = (free + hit) / 2
                if rejects(_moved(obstacle, mid * d)):
                    hit = mid
                else:
                    free = mid
            yield f"{name} at the checker's edge", _moved(obstacle, hit * d), True


def _loading_corpus() -> Iterator[tuple[str, PlacedBody, np.ndarray | None, PlacedBody, bool]]:
    """(name, load, grasp or None, obstacle moved, checker's verdict) for every loading case of the corpus."""
    rng = np.random.default_rng(12)
    for name, load, obstacle in _pairs():
        grasps = grasp_candidates(Gripper(), load)
        for grasp in ([None, grasps[0]] if grasps else [None]):
            lift = 0.5 + float(load.mesh.extents[2]) + (0.0 if grasp is None else GripperModel().length)
            for case, moved, verdict in _cases(name, obstacle, _checker_sweep(load, grasp, lift), rng):
                yield case, load, grasp, moved, verdict


def _overlap_corpus() -> Iterator[tuple[str, PlacedBody, PlacedBody, bool]]:
    """(name, item, other moved, checker's verdict) for every non-overlap case of the corpus (each item of a pair
    in turn moved, 3 mm either way, bisected to 3 mm / 2**7)."""
    rng = np.random.default_rng(5)
    for name, item, other in _pairs():
        inner = _Shrunk(_checker_body(item).mesh, TOL)
        for case, moved, verdict in _cases(name, other, lambda o: inner.overlaps(_Shrunk(_checker_body(o).mesh, TOL)),
                                           rng, 0.003, 7):
            yield case, item, moved, verdict


def _planner_blocks(load: PlacedBody, grasp: np.ndarray | None, obstacle: PlacedBody) -> bool:
    tool = None if grasp is None else gripper_mesh(Gripper(), load, grasp)
    return loading_obstructions(load, tool, [obstacle], None) == [obstacle.id]


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_whatever_the_checker_finds_in_a_load_s_way_the_planner_finds_first() -> None:
    missed, blocked, total = [], 0, 0
    for name, load, grasp, obstacle, checker in _loading_corpus():
        total += 1
        if checker:
            blocked += 1
            if not _planner_blocks(load, grasp, obstacle):
                missed.append(f"{name} ({'with' if grasp is not None else 'without'} gripper)")
    assert blocked >= 40 and total - blocked >= 40  # the corpus has both sides, and enough of each
    assert missed == [], f"{len(missed)} of {blocked} checker-blocked loads cleared by the planner: {missed[:5]}"


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_whatever_the_checker_finds_interpenetrating_the_planner_rejects_first() -> None:
    missed, rejected, total = [], 0, 0
    for name, item, other, checker in _overlap_corpus():
        total += 1
        if checker:
            rejected += 1
            scene = CollisionScene()
            scene.add(other)
            if not scene.penetrations(item, TOL):
                missed.append(name)
    assert rejected >= 20 and total - rejected >= 20  # the corpus has both sides, and enough of each
    assert missed == [], f"{len(missed)} of {rejected} checker-rejected overlaps accepted by the planner: {missed[:5]}"


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_planner_is_not_needlessly_strict_on_loads_the_checker_clears_by_far() -> None:
    # Raising the obstacle 0.1 mm above flush contact is still clear for both; the planner's own margin
    # (0.4 of the tolerance per shape) must not turn touching into blocking.
    _, items, order, poses = recorded_case("apple_on_toy_airplane.json")
    bodies = {b.id: b for b in placed_bodies(items, order, poses)}
    apple, plane = bodies["apple"], bodies["toy_airplane"]
    assert loading_obstructions(apple, None, [plane], None) == []
    assert loading_obstructions(apple, None, [_moved(plane, np.array([0.0, 0.0, 0.0001]))], None) == []
    assert loading_obstructions(apple, None, [_moved(plane, np.array([0.0, 0.0, 0.002]))], None) == ["toy_airplane"]
