"""What a placement must satisfy: real contacts (0.5 mm), a friction margin, resting poses from the real hull."""

from __future__ import annotations

import numpy as np
import trimesh

from anyorder.model import CDG, Container, Item, Plan
from anyorder.oracle.base import CONTACT_TOLERANCE, FRICTION_SAFETY, PhysicsParams
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.contacts import find_contacts
from anyorder.oracle.geometry import RESTING_MARGIN, make_pose, resting_rotations
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.stability import pile_equilibrium

BOX = Container("c", 0.3, 0.2, 0.2)


def test_the_contact_tolerance_is_half_a_millimetre() -> None:
    assert CONTACT_TOLERANCE == 0.0005 and PhysicsParams().contact_margin == CONTACT_TOLERANCE
    brick = trimesh.creation.box((0.1, 0.1, 0.05))
    brick.apply_translation((0.1, 0.1, 0.025 + 0.002))  # 2 mm above the floor
    body = PlacedBody("b", brick, 1.0, brick.center_mass)
    assert find_contacts([body], BOX) == []
    assert not pile_equilibrium([body], find_contacts([body], BOX)).stable


def test_a_placement_2_mm_above_its_support_is_rejected_by_the_planner() -> None:
    base, top = Item("base", "box:0.2,0.2,0.05"), Item("top", "box:0.1,0.1,0.05")
    fixed = {"base": make_pose(np.eye(3), [0.1, 0.1, 0.025])}
    floating = make_pose(np.eye(3), [0.1, 0.1, 0.075 + 0.002])
    # a pile in which the top box is held 2 mm above the base is refuted: nothing holds it up
    refused = HeightmapPlanner(resolution=0.01).plan([base, top], BOX, fixed={**fixed, "top": floating})
    assert not isinstance(refused, Plan) and "rests on nothing below it" in refused.reason
    # offered as a prior pose, it is settled onto the base before it is checked: the plan records the pose
    # resting on the real surface, not the one 2 mm above it
    prior = Plan(("base", "top"), {"base": fixed["base"], "top": floating}, CDG(("base", "top")))
    plan = HeightmapPlanner(resolution=0.01).plan([base, top], BOX, fixed=fixed, prior=prior)
    assert isinstance(plan, Plan)
    z = plan.poses["top"].translation[2]
    assert abs(z - 0.075) < 1e-4  # on the base (within the 0.05 mm settling clearance)


def test_the_planner_balances_with_reduced_friction() -> None:
    planner = HeightmapPlanner(resolution=0.01)
    assert FRICTION_SAFETY > 1.0
    assert abs(planner._balance_params.mu - planner.params.mu / FRICTION_SAFETY) < 1e-12
    # a brick on a 30-degree slope holds with mu = 0.6 (tan 30 = 0.577) but not with 0.6 / 1.25
    slope = np.radians(30.0)
    ramp = trimesh.creation.box((0.3, 0.2, 0.01))
    brick = trimesh.creation.box((0.05, 0.05, 0.05))
    brick.apply_translation((0.0, 0.0, 0.005 + 0.025))
    turn = trimesh.transformations.rotation_matrix(slope, (0, 1, 0))
    for mesh in (ramp, brick):
        mesh.apply_transform(turn)
        mesh.apply_translation((0.15, 0.1, 0.1))
    bodies = [PlacedBody("brick", brick, 0.5, brick.center_mass)]
    ramp_body = PlacedBody("ramp", ramp, 1.0, ramp.center_mass)
    contacts = find_contacts([ramp_body, *bodies], Container("big", 0.3, 0.2, 0.3))
    params = PhysicsParams(mu=0.6)
    kwargs = {"fixed": ("floor", "ramp")}
    assert pile_equilibrium([ramp_body, *bodies], contacts, params, **kwargs).stable
    reduced = PhysicsParams(mu=0.6 / FRICTION_SAFETY)
    assert not pile_equilibrium([ramp_body, *bodies], contacts, reduced, **kwargs).stable


def test_resting_poses_of_a_ball_come_from_its_exact_hull() -> None:
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    rotations, _ = resting_rotations(ball)
    hull = ball.convex_hull
    for rotation in rotations:
        turned = hull.vertices @ rotation.T
        lowest = turned[turned[:, 2] <= turned[:, 2].min() + 1e-9]
        # the centre of mass (the origin) is over the facet the ball stands on
        centroid = lowest[:, :2].mean(axis=0)
        assert np.linalg.norm(centroid) < 0.006
    box_rotations, _ = resting_rotations(trimesh.creation.box((0.3, 0.2, 0.1)))
    assert len(box_rotations) == 3 and RESTING_MARGIN > 0
