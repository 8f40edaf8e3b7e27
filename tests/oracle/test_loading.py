"""Top-down loading of item + gripper, grasps, and the swept volume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.model import Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.geometry import surface_heights
from anyorder.oracle.gripper import Gripper, grasp_candidates, gripper_mesh
from anyorder.oracle.loading import blocks_loading, loading_blocked, loading_obstructions, sweep_height, swept_volume
from recorded_cases import placed_bodies, recorded_case

BOX = Container("box", 0.4, 0.3, 0.2)


def body(name, lo, hi):
    mesh = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    return PlacedBody(name, mesh, 1.0, np.asarray(mesh.center_mass))


# --- loading ---------------------------------------------------------------------


def test_item_under_an_overhang_is_not_loadable_until_the_overhang_goes():
    item = body("item", [0.1, 0.1, 0.0], [0.15, 0.15, 0.05])
    pillar = body("pillar", [0.2, 0.1, 0.0], [0.25, 0.15, 0.1])
    shelf = body("shelf", [0.05, 0.05, 0.1], [0.25, 0.2, 0.12])  # rests on the pillar, over the item
    assert loading_obstructions(item, None, [pillar, shelf], BOX) == ["shelf"]
    assert loading_obstructions(item, None, [pillar], BOX) == []
    assert blocks_loading(shelf, item) and not blocks_loading(pillar, item)


def test_support_below_does_not_block():
    support = body("support", [0.1, 0.1, 0.0], [0.2, 0.2, 0.05])
    item = body("item", [0.12, 0.12, 0.05], [0.18, 0.18, 0.09])
    cup = gripper_mesh(Gripper(), item, grasp_candidates(Gripper(), item)[0])
    assert loading_obstructions(item, cup, [support], BOX) == []
    assert not blocks_loading(support, item, cup)
    assert blocks_loading(item, support)  # the top item would be in the way of the lower one


def test_flush_neighbours_do_not_block_but_overlapping_footprints_do():
    item = body("item", [0.1, 0.1, 0.0], [0.15, 0.15, 0.05])
    tall = body("tall", [0.15, 0.1, 0.0], [0.2, 0.15, 0.15])  # touching the item's +x face
    assert loading_obstructions(item, None, [tall], BOX) == []
    intruding = body("intruding", [0.148, 0.1, 0.06], [0.2, 0.15, 0.15])  # 2 mm over the item
    assert loading_obstructions(item, None, [intruding], BOX) == ["intruding"]
    within = body("within", [0.1497, 0.1, 0.06], [0.2, 0.15, 0.15])  # 0.3 mm: within tolerance
    assert loading_obstructions(item, None, [within], BOX) == []


def test_suction_cup_overhanging_a_wall_is_blocked_only_below_the_rim():
    short = body("short", [0.0, 0.1, 0.0], [0.04, 0.14, 0.05])  # flush against wall x-
    grasp = np.array([0.02, 0.12, 0.05])
    narrow = gripper_mesh(Gripper(cup_radius=0.015), short, grasp)
    wide = gripper_mesh(Gripper(cup_radius=0.03), short, grasp)  # overhangs x < 0 by 1 cm
    assert loading_obstructions(short, None, [], BOX) == []
    assert loading_obstructions(short, narrow, [], BOX) == []
    assert loading_obstructions(short, wide, [], BOX) == ["wall x-"]
    shallow = Container("shallow", 0.4, 0.3, 0.04)  # the cup stays above this rim
    tall_enough = body("short", [0.0, 0.1, 0.0], [0.04, 0.14, 0.04])
    cup = gripper_mesh(Gripper(cup_radius=0.03), tall_enough, np.array([0.02, 0.12, 0.04]))
    assert loading_obstructions(tall_enough, cup, [], shallow) == []


def test_parallel_jaw_fingers_against_a_wall():
    item = body("item", [0.0, 0.1, 0.0], [0.04, 0.16, 0.05])  # flush against wall x-, 4 cm wide in x
    jaw = Gripper("parallel-jaw", max_opening=0.1)
    across_x = gripper_mesh(jaw, item, np.array([0.02, 0.13, 0.03, 0.0]))  # fingers at x < 0 and x > 0.04
    across_y = gripper_mesh(jaw, item, np.array([0.02, 0.13, 0.03, math.pi / 2]))
    assert loading_obstructions(item, across_x, [], BOX) == ["wall x-"]
    assert loading_obstructions(item, across_y, [], BOX) == []
    neighbour = body("neighbour", [0.0, 0.16, 0.0], [0.04, 0.2, 0.05])  # where a y finger goes
    assert loading_obstructions(item, across_y, [neighbour], BOX) == ["neighbour"]


def test_the_item_itself_is_never_an_obstruction():
    item = body("item", [0.1, 0.1, 0.0], [0.15, 0.15, 0.05])
    assert loading_obstructions(item, None, [item], BOX) == []


def test_blocking_respects_non_convex_shapes():
    # An arch: two legs and a roof; an item between the legs is blocked by the roof
    # but an item beside the arch, under nothing, is free.
    legs = [body("leg1", [0.1, 0.1, 0.0], [0.12, 0.2, 0.08]), body("leg2", [0.18, 0.1, 0.0], [0.2, 0.2, 0.08])]
    roof = trimesh.creation.box(bounds=[[0.1, 0.1, 0.08], [0.2, 0.2, 0.1]])
    arch_mesh = trimesh.util.concatenate([legs[0].mesh, legs[1].mesh, roof])
    arch = PlacedBody("arch", arch_mesh, 1.0, np.asarray(arch_mesh.centroid))
    inside = body("inside", [0.13, 0.12, 0.0], [0.17, 0.18, 0.05])
    beside = body("beside", [0.22, 0.12, 0.0], [0.26, 0.18, 0.05])
    assert loading_obstructions(inside, None, [arch], BOX) == ["arch"]
    assert loading_obstructions(beside, None, [arch], BOX) == []


LATTICE = st.tuples(*[st.integers(0, 6)] * 3, *[st.integers(1, 3)] * 3)


def _lattice(name, spec):
    x, y, z, dx, dy, dz = (v * 0.02 for v in spec)
    return body(name, [x, y, z], [x + dx, y + dy, z + dz])


@settings(max_examples=60, deadline=None)
@given(LATTICE, LATTICE)
def test_box_pairs_match_the_definition(spec_item, spec_other):
    item, other = _lattice("item", spec_item), _lattice("other", spec_other)
    (a_lo, a_hi), (b_lo, b_hi) = item.mesh.bounds, other.mesh.bounds
    footprints_overlap = all(min(a_hi[k], b_hi[k]) - max(a_lo[k], b_lo[k]) > 1e-9 for k in (0, 1))
    # some point of `other` strictly above some point of the item on a shared vertical line
    expected = footprints_overlap and b_hi[2] > a_lo[2] + 1e-9
    assert blocks_loading(other, item) == expected


@settings(max_examples=40, deadline=None)
@given(LATTICE, st.lists(LATTICE, min_size=0, max_size=4))
def test_loading_blocked_is_whether_any_obstruction_is_listed(spec_item, specs):
    item = _lattice("item", spec_item)
    others = [_lattice(f"o{k}", spec) for k, spec in enumerate(specs)]
    small = Container("small", 0.12, 0.12, 0.2)  # lattice items may stick out of it, so walls block too
    for container in (BOX, small, None):
        assert loading_blocked(item, None, others, container) == bool(loading_obstructions(item, None, others, container))


def test_sweep_height_and_swept_volume_of_a_box():
    mesh = trimesh.creation.box(bounds=[[0.1, 0.1, 0.0], [0.2, 0.15, 0.04]])
    h = sweep_height(BOX, mesh, margin=0.01)
    assert h == pytest.approx(0.25)
    sv = swept_volume(mesh, h)
    assert np.allclose(sv.bounds, [[0.1, 0.1, 0.0], [0.2, 0.15, 0.04 + h]])
    # the pieces (lifted box, prisms over the bottom face) are wound outward and add up
    assert sv.volume == pytest.approx(0.1 * 0.05 * (0.04 + h))


def test_swept_volume_of_a_convex_shape_is_its_volume_plus_shadow_prism():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.3, [1, 0, 0]))
    h = 0.1
    sv = swept_volume(mesh, h)
    down = mesh.face_normals[:, 2] < 0
    shadow = float(np.sum(np.abs(mesh.area_faces[down] * mesh.face_normals[down, 2])))
    # for a convex body the prisms and the lifted copy do not overlap
    assert sv.volume == pytest.approx(mesh.volume + shadow * h, rel=1e-9)
    assert np.allclose(sv.bounds[0], mesh.bounds[0]) and sv.bounds[1][2] == pytest.approx(mesh.bounds[1][2] + h)


# --- gripper ----------------------------------------------------------------------


def test_suction_grasps_on_a_box_top_start_at_the_centre():
    item = body("item", [0.1, 0.1, 0.0], [0.2, 0.16, 0.04])
    grasps = grasp_candidates(Gripper(cup_radius=0.01), item)
    assert np.allclose(grasps[0], [0.15, 0.13, 0.04])
    for g in grasps:
        assert g[2] == pytest.approx(0.04)
        assert 0.11 <= g[0] <= 0.19 and 0.11 <= g[1] <= 0.15


def test_suction_needs_a_flat_patch_wider_than_the_cup():
    item = body("item", [0.1, 0.1, 0.0], [0.12, 0.2, 0.04])  # 2 cm wide
    assert grasp_candidates(Gripper(cup_radius=0.015), item) == []
    assert grasp_candidates(Gripper(cup_radius=0.008), item) != []


def test_suction_on_a_sphere_takes_the_top():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.apply_translation([0.1, 0.1, 0.05])
    ball = PlacedBody("ball", mesh, 1.0, np.array([0.1, 0.1, 0.05]))
    grasps = grasp_candidates(Gripper(cup_radius=0.01, seal_tolerance=0.003, max_tilt_degrees=15), ball)
    assert grasps and np.allclose(grasps[0][:2], [0.1, 0.1], atol=0.006)
    assert grasps[0][2] == pytest.approx(0.1, abs=0.002)


def test_parallel_jaw_closes_across_the_narrowest_width():
    item = body("item", [0.1, 0.1, 0.0], [0.2, 0.14, 0.08])
    jaw = Gripper("parallel-jaw", max_opening=0.06, finger_length=0.06)
    grasps = grasp_candidates(jaw, item)
    assert len(grasps) == 1  # the 10 cm direction does not fit
    x, y, z, yaw = grasps[0]
    assert (x, y) == pytest.approx((0.15, 0.12))
    assert z == pytest.approx(0.05)
    assert abs(math.sin(yaw)) == pytest.approx(1.0)
    mesh = gripper_mesh(jaw, item, grasps[0])
    lo, hi = mesh.bounds
    assert lo[1] == pytest.approx(0.1 - jaw.finger_thickness) and hi[1] == pytest.approx(0.14 + jaw.finger_thickness)
    assert lo[2] == pytest.approx(0.05)
    assert grasp_candidates(Gripper("parallel-jaw", max_opening=0.03), item) == []
    with pytest.raises(InputError, match="wide"):
        gripper_mesh(Gripper("parallel-jaw", max_opening=0.03), item, grasps[0])


def test_gripper_validation_and_json_round_trip():
    with pytest.raises(InputError, match="kind"):
        Gripper("magnet")
    with pytest.raises(InputError, match="cup_radius"):
        Gripper(cup_radius=0.0)
    with pytest.raises(InputError, match="unknown gripper key"):
        Gripper.from_json({"kind": "suction", "radius": 1})
    g = Gripper("parallel-jaw", finger_length=0.04)
    assert Gripper.from_json(g.to_json()) == g
    item = body("item", [0.1, 0.1, 0.0], [0.2, 0.16, 0.04])
    with pytest.raises(InputError, match="suction grasp"):
        gripper_mesh(Gripper(), item, np.zeros(4))


def _tilted_box(name, centre, dims, angles):
    mesh = trimesh.creation.box(dims)
    mesh.apply_transform(trimesh.transformations.euler_matrix(*angles))
    mesh.apply_translation(centre)
    return PlacedBody(name, mesh, 1.0, np.asarray(centre, dtype=float))


_RING = 0.002 * np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)])


def _gaps(item, other, points):
    # surface_heights is checked against trimesh's ray casting in test_geometry
    return surface_heights(other.mesh, points, "top") - surface_heights(item.mesh, points, "bottom")


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(st.floats(0.05, 0.15), st.floats(0.05, 0.15), st.floats(0.02, 0.1)),
    st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0, 3.1)),
    st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0, 3.1)),
)
def test_tilted_boxes_agree_with_a_dense_definition(offset, angles_a, angles_b):
    item = _tilted_box("item", [0.1, 0.1, 0.05], (0.06, 0.04, 0.03), angles_a)
    other = _tilted_box("other", offset, (0.05, 0.03, 0.04), angles_b)
    lo = np.maximum(item.mesh.bounds[0][:2], other.mesh.bounds[0][:2]) - 0.002
    hi = np.minimum(item.mesh.bounds[1][:2], other.mesh.bounds[1][:2]) + 0.002
    strong, free = False, True
    if np.all(hi > lo):
        xs, ys = np.arange(lo[0], hi[0], 0.001), np.arange(lo[1], hi[1], 0.001)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        around = (grid[:, None, :] + np.vstack([[0.0, 0.0], _RING])[None]).reshape(-1, 2)
        gaps = _gaps(item, other, around).reshape(len(grid), -1)
        with np.errstate(invalid="ignore"):
            # blocked with margin: a 3 mm height overlap all over a 2 mm disc
            strong = bool(np.any(np.all(gaps > 0.003, axis=1)))
            # free with margin: nowhere within 2 mm of any point an overlap over -3 mm
            free = not np.any(np.nan_to_num(gaps, nan=-1.0) > -0.003)
    assume(strong or free)
    event("blocked" if strong else "free")
    assert blocks_loading(other, item) == strong


def _apple_beside_soup() -> tuple[PlacedBody, PlacedBody, Container]:
    """The recorded apple and tomato soup can of tests/data/apple_over_soup.json, placed."""
    container, items, order, poses = recorded_case("apple_over_soup.json")
    apple, soup = placed_bodies(items, order, poses)
    return apple, soup, container


def test_the_recorded_apple_is_in_the_soups_way_within_0_4_mm() -> None:
    apple, soup, box = _apple_beside_soup()
    assert loading_obstructions(soup, None, [apple], box, tolerance=0.0004) == ["apple"]


def test_the_recorded_apple_blocks_the_soup_at_the_planners_tolerance_as_the_checker_finds() -> None:
    # The checker (anyorder check) rejected the certificate this pair comes from: "item 'apple' blocks the
    # top-down load of 'tomato_soup_can'".  The planner, offsetting both by 0.4 of the tolerance where the
    # checker offsets by half of it, finds the apple first.
    apple, soup, box = _apple_beside_soup()
    assert loading_obstructions(soup, None, [apple], box) == ["apple"]
    assert loading_obstructions(soup, None, [], box) == []


def test_sweep_walls_rise_from_the_rim_that_unique_rows_find():
    """The rim of the downward faces (edges of exactly one of them), found from one integer per edge, is the one
    numpy's unique rows give, edge for edge, on scanned meshes turned as settling turns them."""
    import warnings

    from anyorder.model import Item
    from anyorder.oracle.items import load_shape
    from anyorder.oracle.loading import sweep_walls

    rng = np.random.default_rng(41)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        meshes = [load_shape(Item("m", src)).mesh for src in ("ycb:025_mug", "ycb:003_cracker_box", "ycb:051_large_clamp")]
    for mesh in meshes:
        for _ in range(4):
            turn = trimesh.transformations.rotation_matrix(rng.uniform(0, 0.2), rng.normal(size=3))[:3, :3]
            turned = trimesh.Trimesh(np.asarray(mesh.vertices) @ turn.T, mesh.faces, process=False)
            down = np.asarray(turned.faces)[np.asarray(turned.face_normals)[:, 2] < -1e-12]
            edges = np.concatenate([down[:, [0, 1]], down[:, [1, 2]], down[:, [2, 0]]])
            _, inverse, counts = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True, return_counts=True)
            rim = edges[counts[inverse.ravel()] == 1]
            walls = sweep_walls(turned, 0.3)
            n = len(turned.vertices)
            assert len(rim) > 0 and len(walls.faces) == len(down) + 2 * len(rim)
            assert np.array_equal(walls.faces[len(down): len(down) + len(rim)],
                                  np.c_[rim[:, 0], rim[:, 1], rim[:, 1] + n])
