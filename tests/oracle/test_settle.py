"""Settling: lowered, turned about the contact until three points or a face hold the item, or rejected."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.model import CDG, Container, Item, Plan
from anyorder.oracle.base import FRICTION_SAFETY, TILT_MARGIN_DEGREES, TOUCH_TOLERANCE, PhysicsParams
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import CollisionScene
from anyorder.oracle.contacts import ENVIRONMENT, Contact, environment_contacts, find_contacts
from anyorder.oracle.geometry import make_pose, place, support_margin
from anyorder.oracle.items import items_from_json, load_shape
from anyorder.oracle.load_margin import LOAD_MARGIN, load_supports
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.settle import MAX_TILT_DEGREES, settle
from anyorder.oracle.stability import pile_equilibrium
from recorded_cases import placed_bodies, recorded_case

TOL = PhysicsParams().penetration_tolerance
BOX = Container("c", 0.3, 0.2, 0.2)


def _uneven_slab(seed: int = 0, bump: float = 0.001) -> trimesh.Trimesh:
    """A 16 x 12 x 5 cm slab whose top (a 9 x 9 grid of vertices) is raised by up to ``bump`` at random."""
    slab = trimesh.creation.box(bounds=[[0.02, 0.02, 0.0], [0.18, 0.14, 0.05]])
    for _ in range(3):
        slab = slab.subdivide()
    vertices = np.array(slab.vertices)
    top = np.isclose(vertices[:, 2], 0.05)
    vertices[top, 2] += bump * np.random.default_rng(seed).random(int(top.sum()))
    return trimesh.Trimesh(vertices, slab.faces)


def _start(rotation: np.ndarray, position) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = position
    return transform


def _body(name: str, mesh: trimesh.Trimesh, transform: np.ndarray, mass: float = 1.0) -> PlacedBody:
    moved = mesh.copy()
    moved.apply_transform(transform)
    return PlacedBody(name, moved, mass, transform[:3, 3].copy(), mesh, transform)


def test_a_box_set_onto_an_uneven_top_is_turned_until_it_rests_on_three_points() -> None:
    slab = _uneven_slab()
    brick = trimesh.creation.box((0.1, 0.08, 0.03))
    start = _start(np.eye(3), (0.1, 0.08, 0.05 + 0.001 + 0.015 + 0.002))  # 2 mm above the highest bump
    rest = settle(brick, start, [slab], drop_limit=0.01)
    assert rest.reason is None and rest.turns >= 1 and 0.0 < rest.tilt_degrees < 1.0
    # at rest: at least three touching points, the centre of mass over their polygon
    assert len(rest.support) >= 3
    assert support_margin(rest.support[:, :2], rest.transform[:2, 3])[0] > 0.0
    body = _body("brick", brick, rest.transform)
    slab_body = PlacedBody("slab", slab, 5.0, slab.center_mass)
    contacts = find_contacts([slab_body, body], Container("c", 0.3, 0.3, 0.3))
    assert pile_equilibrium([slab_body, body], contacts, PhysicsParams(mu=0.4), fixed=("floor", "slab")).stable
    # merely lowered (no turn allowed), the same brick does not rest
    assert settle(brick, start, [slab], drop_limit=0.01, max_turns=0).reason is not None


def test_the_planner_records_the_settled_pose_on_a_scanned_box_top(plan_checker) -> None:
    items = list(items_from_json({"items": ["ycb:003_cracker_box", "ycb:009_gelatin_box"]}).items)
    box = Container("snug", 0.17, 0.22, 0.2)  # the cracker box lies flat: the gelatin box must go on top
    planner = HeightmapPlanner()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        plan = planner.plan(items, box)
    assert isinstance(plan, Plan), plan
    top = plan.order[-1]
    shape = load_shape(next(it for it in items if it.id == top))
    rotation = np.asarray(plan.poses[top].rotation)
    discrete = [r for r in shape.orientations(planner.yaw_steps)]
    assert not any(np.allclose(rotation, r, atol=1e-9) for r in discrete)  # turned about its contact
    check = plan_checker(plan, items, box)
    assert check.pairwise_clear() and check.order_feasible(plan.order)


def test_an_item_that_would_tilt_past_the_limit_is_rejected() -> None:
    low = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.05, 0.1, 0.02]])
    high = trimesh.creation.box(bounds=[[0.15, 0.0, 0.0], [0.2, 0.1, 0.055]])
    plank = trimesh.creation.box((0.2, 0.08, 0.01))
    start = _start(np.eye(3), (0.1, 0.05, 0.0601))
    rest = settle(plank, start, [low, high], drop_limit=0.01)
    assert rest.transform is None and f"{MAX_TILT_DEGREES:g} degrees" in rest.reason
    # allowed 15 degrees, the plank comes to rest on both blocks, its end turned down by asin(3.5 / 15)
    wider = settle(plank, start, [low, high], drop_limit=0.01, max_tilt_degrees=15.0)
    assert wider.reason is None and abs(wider.tilt_degrees - np.degrees(np.arcsin(0.035 / 0.15))) < 0.05


def test_the_planner_rejects_a_placement_that_would_tilt_past_the_limit() -> None:
    base = Item("base", "box:0.1,0.2,0.05")
    plank = Item("plank", "box:0.3,0.2,0.01")
    fixed = {"base": make_pose(np.eye(3), [0.05, 0.1, 0.025])}
    # the plank's only room is across the base and the bare floor: it would tip 10+ degrees
    planner = HeightmapPlanner(resolution=0.01)
    result = planner.plan([base, plank], Container("c", 0.3, 0.2, 0.06), fixed=fixed)
    assert not isinstance(result, Plan)
    assert planner.stats["rejections"].get("settling", 0) >= 1


@settings(max_examples=25, deadline=None)
@given(
    heights=st.lists(st.floats(0.01, 0.04), min_size=2, max_size=4),
    x=st.floats(0.06, 0.14),
    y=st.floats(0.05, 0.15),
    yaw=st.floats(0.0, np.pi),
    shape=st.sampled_from(["box", "cylinder"]),
)
def test_settling_never_leaves_an_interpenetration(heights, x, y, yaw, shape) -> None:
    # blocks of random heights side by side, an item dropped over them at a random place and yaw
    blocks = [
        trimesh.creation.box(bounds=[[0.05 * k, 0.0, 0.0], [0.05 * k + 0.05, 0.2, h]]) for k, h in enumerate(heights)
    ]
    if shape == "box":
        item = trimesh.creation.box((0.09, 0.05, 0.03))
    else:
        item = trimesh.creation.cylinder(radius=0.03, height=0.04, sections=24)
    item.apply_translation(-item.center_mass)
    rotation = trimesh.transformations.rotation_matrix(yaw, (0, 0, 1))[:3, :3]
    lowest = float((item.vertices @ rotation.T)[:, 2].min())
    start = _start(rotation, (x, y, max(heights) - lowest + 0.003))
    rest = settle(item, start, blocks, drop_limit=0.05)
    if rest.reason is not None:
        return
    body = _body("item", item, rest.transform)
    scene = CollisionScene()  # the blocks; the floor is checked below (walls are the containment check's)
    for k, block in enumerate(blocks):
        scene.add(block, f"block {k}")
    assert scene.penetrations(body, TOL) == []
    assert float(body.mesh.vertices[:, 2].min()) >= -TOL
    assert len(rest.support) >= 1 and float(np.min(rest.support[:, 2])) >= -TOL
    assert rest.tilt_degrees <= MAX_TILT_DEGREES + 1e-9


def test_the_toy_airplane_set_packs() -> None:
    line = json.loads((Path(__file__).resolve().parents[2] / "docs/scale/datasets/5.jsonl").read_text().splitlines()[2])
    assert line["id"] == "5-0002" and "ycb:072-c_toy_airplane" in line["items"]["items"]
    from anyorder.oracle.catalogue import default_catalogue

    container = next(c for c in default_catalogue() if c.name == line["offline_container"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        items = items_from_json(line["items"]).items
        plan = HeightmapPlanner().plan(items, container)
    assert isinstance(plan, Plan), plan.reason


def _apple_case():
    return recorded_case("apple_on_toy_airplane.json")


def test_the_apple_that_rolled_off_the_toy_airplane_is_not_accepted() -> None:
    container, items, order, poses = _apple_case()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        shapes = {v: load_shape(items[v]) for v in order}
    bodies = [place(shapes[v], poses[v]) for v in order]
    apple, airplane = bodies[-1], bodies[order.index("toy_airplane")]
    # why the old check accepted it: within 0.5 mm the apple's curved skin touches the airplane's curved back
    # over a patch about 1 cm across that holds the centre of mass, but the points that really touch do not
    contacts = find_contacts(bodies, container)
    assert pile_equilibrium(bodies, contacts, PhysicsParams(mu=0.4)).stable
    patch = np.array([c.point for c in contacts if {c.a, c.b} == {"apple", "toy_airplane"}])
    assert support_margin(patch[:, :2], apple.com[:2])[0] > 0.0
    start = np.asarray(poses["apple"].matrix())
    rest = settle(shapes["apple"].mesh, start, [b.mesh for b in bodies[:-1]], drop_limit=0.0)
    assert rest.reason is not None  # it rolls off: turned about its contact it finds nothing to stop it
    assert rest.turns >= 1
    assert airplane.id == "toy_airplane"


def test_the_planner_does_not_keep_the_rolling_apple_pose() -> None:
    container, items, order, poses = _apple_case()
    pile = order[:-1]
    prior = Plan(tuple(order), dict(poses), CDG(tuple(order)))
    planner = HeightmapPlanner()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        result = planner.plan(list(items.values()), container, fixed={v: poses[v] for v in pile}, prior=prior)
    assert planner.stats["rejections"].get("settling", 0) >= 1  # the prior pose, on the airplane's back
    if isinstance(result, Plan):
        moved = np.asarray(result.poses["apple"].translation) - np.asarray(poses["apple"].translation)
        assert np.linalg.norm(moved) > 0.005


def test_a_rest_on_another_item_needs_its_centre_of_mass_2_mm_inside_the_points_it_touches() -> None:
    block = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.1, 0.1, 0.05]])
    brick = trimesh.creation.box((0.1, 0.05, 0.01))
    start = _start(np.eye(3), (0.1 - 0.001, 0.05, 0.0556))  # centre of mass 1 mm inside the block's edge
    rest = settle(brick, start, [block], drop_limit=0.01)
    assert rest.reason is not None and "1.0 mm inside" in rest.reason
    start[0, 3] = 0.1 - 0.003  # 3 mm inside (the tilt margin: atan(3 / 5) is far above 3 degrees)
    assert settle(brick, start, [block], drop_limit=0.01).reason is None
    # on the bare floor no margin is asked beyond the resting face's own
    floor = _start(np.eye(3), (0.1, 0.05, 0.0051))
    assert settle(brick, floor, [], drop_limit=0.01).reason is None


def _recorded_pile(name: str):
    container, items, order, poses = recorded_case(name)
    bodies = placed_bodies(items, order, poses)
    return bodies, find_contacts(bodies, container)


def test_the_bowl_that_rolled_the_mustard_bottle_over_is_not_accepted() -> None:
    bodies, contacts = _recorded_pile("bowl_on_mustard_bottle.json")
    balanced = PhysicsParams(mu=0.5 / FRICTION_SAFETY)
    # why the check without a margin accepted it: upright, the pile balances
    assert pile_equilibrium(bodies, contacts, balanced).stable
    # the bottle's real contact with the floor (its hull's lowest facet) does not hold the bowl's load over it
    bottle, bowl = bodies
    floor = bottle.mesh.vertices[bottle.mesh.vertices[:, 2] <= 1e-5]
    load = (bottle.mass * bottle.com + bowl.mass * bowl.com) / (bottle.mass + bowl.mass)
    assert support_margin(floor[:, :2], load[:2])[0] < 0.0
    # with the planner's margin the bottle rolls
    tilted = pile_equilibrium(bodies, contacts, balanced, tilt_degrees=TILT_MARGIN_DEGREES)
    assert not tilted.stable and tilted.worst_body == "mustard_bottle"


def test_the_bleach_bottle_that_rocked_on_the_fork_is_not_accepted() -> None:
    bodies, contacts = _recorded_pile("bleach_bottle_on_fork.json")
    balanced = PhysicsParams(mu=0.5 / FRICTION_SAFETY)
    assert pile_equilibrium(bodies, contacts, balanced).stable  # why it was accepted
    tilted = pile_equilibrium(bodies, contacts, balanced, tilt_degrees=TILT_MARGIN_DEGREES)
    assert not tilted.stable and tilted.worst_body == "bleach_cleanser"


def _clamp_case():
    container, items, order, poses = recorded_case("clamp_on_fork.json")
    bodies = placed_bodies(items, order, poses)
    return container, items, order, poses, bodies


def test_the_fork_that_rocked_under_the_clamp_does_not_balance_on_the_points_that_touch() -> None:
    container, _, _, _, bodies = _clamp_case()
    balanced = PhysicsParams(mu=0.5 / FRICTION_SAFETY)
    loose = find_contacts(bodies, container)
    # why it was accepted: within 0.5 mm the fork touches the floor over a strip that holds the clamp's load
    assert pile_equilibrium(bodies, loose, balanced).stable
    assert pile_equilibrium(bodies, loose, balanced, tilt_degrees=TILT_MARGIN_DEGREES).stable
    # the planner's balance on the points that touch: the floor and walls within 0.1 mm, the rest as found
    touching = [c for c in loose if c.b not in ENVIRONMENT] + [
        c for b in bodies for c in environment_contacts(b, container, TOUCH_TOLERANCE)]
    assert pile_equilibrium(bodies[:2], touching, balanced).stable  # fork and cups alone stand on what touches
    result = pile_equilibrium(bodies, touching, balanced)
    assert not result.stable and result.worst_body == "fork"
    fork_floor = [c for c in touching if c.a == "fork" and c.b == "floor"]
    assert 3 <= len(fork_floor) < len([c for c in loose if c.a == "fork" and c.b == "floor"])


def test_the_planner_does_not_keep_the_clamp_on_the_rocking_fork() -> None:
    container, items, order, poses, _ = _clamp_case()
    prior = Plan(tuple(order), dict(poses), CDG(tuple(order)))
    fixed = {v: poses[v] for v in order[:-1]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        loose = HeightmapPlanner(touching_balance=False)
        kept = loose.plan([items[v] for v in order], container, fixed=fixed, prior=prior)
        planner = HeightmapPlanner()
        result = planner.plan([items[v] for v in order], container, fixed=fixed, prior=prior)
    assert isinstance(kept, Plan) and np.allclose(kept.poses["extra_large_clamp"].matrix(),
                                                  poses["extra_large_clamp"].matrix(), atol=1e-9)
    assert planner.stats["rejections"].get("touching", 0) >= 1  # the prior pose, laid over the fork
    if isinstance(result, Plan):
        moved = np.asarray(result.poses["extra_large_clamp"].translation) - np.asarray(
            poses["extra_large_clamp"].translation)
        assert np.linalg.norm(moved) > 0.005


def _touching_pile(name: str):
    """A recorded pile and its contacts as the planner's balance on the points that touch takes them."""
    container, items, order, poses = recorded_case(name)
    bodies = placed_bodies(items, order, poses)
    touching = [c for c in find_contacts(bodies, container) if c.b not in ENVIRONMENT] + [
        c for b in bodies for c in environment_contacts(b, container, TOUCH_TOLERANCE)]
    return container, items, order, poses, bodies, touching


def test_the_load_margin_rejects_both_clamp_poses_that_rocked_the_fork() -> None:
    balanced = PhysicsParams(mu=0.5 / FRICTION_SAFETY)
    for name in ("clamp_on_fork.json", "clamp_on_fork_replanned.json"):
        _, _, order, _, bodies, touching = _touching_pile(name)
        supports = load_supports(order, touching, LOAD_MARGIN)
        assert supports.carriers == ("fork",) and supports.narrow == ()  # the fork carries; its triangle is 5 mm wide
        result = pile_equilibrium(bodies, supports.contacts, balanced)
        assert not result.stable and result.worst_body in ("fork", "extra_large_clamp")
        assert pile_equilibrium(bodies[:2], load_supports(order[:2], touching).contacts, balanced).stable
    # why the re-planned pose was accepted: it balances on the fork's floor contacts within 0.1 mm
    _, _, order, _, bodies, touching = _touching_pile("clamp_on_fork_replanned.json")
    assert pile_equilibrium(bodies, touching, balanced).stable
    fork = bodies[0]
    floor = np.array([c.point for c in touching if c.a == "fork" and c.b == "floor"])
    assert 0.0 < support_margin(floor[:, :2], fork.com[:2])[0] < LOAD_MARGIN


def test_the_planner_lays_the_clamp_where_the_fork_does_not_carry_it() -> None:
    _, items, order, poses, _, _ = _touching_pile("clamp_on_fork_replanned.json")
    # fork and cups where they were, in the next larger box (in the mailer nothing else beside them holds the clamp)
    container = Container("medium-box", 0.3, 0.22, 0.15)
    prior = Plan(tuple(order), dict(poses), CDG(tuple(order)))
    fixed = {v: poses[v] for v in order[:-1]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        without = HeightmapPlanner(load_margin=0.0)
        kept = without.plan([items[v] for v in order], container, fixed=fixed, prior=prior)
        planner = HeightmapPlanner()
        result = planner.plan([items[v] for v in order], container, fixed=fixed, prior=prior)
    clamp = poses["extra_large_clamp"].matrix()
    assert isinstance(kept, Plan) and np.allclose(kept.poses["extra_large_clamp"].matrix(), clamp, atol=1e-9)
    assert planner.stats["rejections"].get("load", 0) >= 1  # the prior pose, over the fork
    assert isinstance(result, Plan)
    assert not np.allclose(result.poses["extra_large_clamp"].matrix(), clamp, atol=1e-3)
    bodies = placed_bodies(items, order, result.poses)
    touching = [c for c in find_contacts(bodies, container) if c.b not in ENVIRONMENT] + [
        c for b in bodies for c in environment_contacts(b, container, TOUCH_TOLERANCE)]
    supports = load_supports(order, touching, LOAD_MARGIN)
    assert not supports.narrow
    assert pile_equilibrium(bodies, supports.contacts, PhysicsParams(mu=0.5 / FRICTION_SAFETY)).stable


def test_a_load_well_inside_its_carrier_on_the_floor_is_accepted_and_a_thin_carrier_carries_nothing() -> None:
    container = Container("c", 0.3, 0.2, 0.1)
    slab = Item("slab", "box:0.2,0.1,0.01")
    brick = Item("brick", "box:0.1,0.08,0.04")
    at = {"slab": make_pose(np.eye(3), (0.15, 0.1, 0.005)), "brick": make_pose(np.eye(3), (0.15, 0.1, 0.03))}
    planner = HeightmapPlanner(resolution=0.01)
    result = planner.plan([slab, brick], container, fixed={"slab": at["slab"]},
                          prior=Plan(("slab", "brick"), at, CDG(("slab", "brick"))))
    assert isinstance(result, Plan) and planner.stats["rejections"].get("load", 0) == 0
    assert np.allclose(result.poses["brick"].matrix(), at["brick"].matrix(), atol=1e-9)
    # the same brick on a rod 3 mm wide: its floor contacts have no point 2 mm inside them
    up = np.array([0.0, 0.0, 1.0])
    rod = [Contact("rod", "floor", np.array([x, y, 0.0]), up) for x in (0.05, 0.25) for y in (0.1, 0.103)]
    held = rod + [Contact("brick", "rod", np.array([0.15, 0.1015, 0.003]), up)]
    assert load_supports(["rod", "brick"], held).narrow == ("rod",)
    assert load_supports(["rod"], rod).carriers == ()  # unloaded, it is not asked


def test_an_item_starting_sunk_into_the_surfaces_below_is_rejected_not_an_error() -> None:
    # A planner call with a prior pose inside an item already placed (a QOP revision asked for one): every sample
    # lies deeper than the band below the surfaces over it, so no gap is left to settle on.
    from anyorder.oracle.settle import _settle

    def no_gaps(transform):
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=bool)

    settled = _settle(no_gaps, np.eye(4), 0.01, MAX_TILT_DEGREES, 8, 3.0, 0.002, 1e-4, 5e-5)
    assert settled.transform is None and "inside" in settled.reason
