"""Item solids: mesh preparation, mass and centre of mass, resting poses, placement, envelopes."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.model import Item, Pose
from anyorder.oracle.geometry import (
    make_pose,
    place,
    pose_matrix,
    prepare_mesh,
    resting_pose,
    resting_rotations,
    shape_from_mesh,
    surface_heights,
    yaw_matrix,
)

MESHES = Path(__file__).resolve().parents[1] / "data" / "meshes"


def _box_shape(dims, **kw):
    return shape_from_mesh(Item("b", "box:" + ",".join(map(str, dims)), **kw), trimesh.creation.box(dims))


def _vertical_extent(shape, rotation):
    return float(np.ptp((shape.mesh.vertices @ np.asarray(rotation).T)[:, 2]))


def _footprint(shape, rotation):
    turned = shape.mesh.vertices @ np.asarray(rotation).T
    return tuple(sorted(np.round(np.ptp(turned[:, :2], axis=0), 9)))


def test_box_mass_from_density_and_com_at_origin():
    shape = _box_shape((0.1, 0.2, 0.3), density=800.0)
    assert shape.mass == pytest.approx(0.006 * 800.0)
    assert np.allclose(shape.mesh.center_mass, 0.0, atol=1e-12)
    assert shape.mesh.is_watertight


def test_given_mass_overrides_density():
    shape = _box_shape((0.1, 0.1, 0.1), mass=2.5, density=10.0)
    assert shape.mass == 2.5


def test_off_centre_mesh_is_recentred_on_its_centre_of_mass():
    mesh = trimesh.creation.box(bounds=[[0.2, 0.3, 0.4], [0.3, 0.35, 0.5]])
    shape = shape_from_mesh(Item("b", "box:0.1,0.05,0.1"), mesh)
    assert np.allclose(shape.mesh.bounds, [[-0.05, -0.025, -0.05], [0.05, 0.025, 0.05]])


def test_cube_has_one_resting_pose_and_one_orientation():
    shape = _box_shape((0.1, 0.1, 0.1))
    assert len(shape.resting) == 1
    assert len(shape.orientations(4)) == 1
    assert sum(shape.resting_probabilities) == pytest.approx(1.0)


def test_box_six_faces_deduplicate_to_distinct_heights():
    shape = _box_shape((0.1, 0.06, 0.04))
    heights = sorted(round(_vertical_extent(shape, r), 9) for r in shape.resting)
    assert heights == [0.04, 0.06, 0.1]
    probs = shape.resting_probabilities
    assert list(probs) == sorted(probs, reverse=True)
    assert sum(probs) == pytest.approx(1.0)
    # the most probable pose lies on the largest face
    assert _vertical_extent(shape, shape.resting[0]) == pytest.approx(0.04)


def test_resting_rotations_are_proper_rotations_with_a_face_down():
    shape = _box_shape((0.1, 0.06, 0.04))
    for r in shape.orientations(8):
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(r) == pytest.approx(1.0)
        turned = shape.mesh.vertices @ r.T
        bottom = np.isclose(turned[:, 2], turned[:, 2].min(), atol=1e-9)
        assert bottom.sum() == 4  # a whole face on the plane


def _brute_orientation_classes(shape, yaw_steps):
    keys = set()
    for transform in trimesh.poses.compute_stable_poses(shape.mesh, center_mass=np.zeros(3))[0]:
        for k in range(yaw_steps):
            r = yaw_matrix(2 * math.pi * k / yaw_steps) @ transform[:3, :3]
            keys.add(np.unique(np.round(shape.mesh.vertices @ r.T, 6) + 0.0, axis=0).tobytes())
    return keys


@settings(max_examples=12, deadline=None)
@given(st.tuples(*[st.sampled_from([0.02, 0.03, 0.05])] * 3))
def test_box_poses_match_brute_force(dims):
    shape = _box_shape(dims)
    assert len(shape.resting) == len(set(dims))
    got = {np.unique(np.round(shape.mesh.vertices @ r.T, 6) + 0.0, axis=0).tobytes() for r in shape.orientations(4)}
    assert len(got) == len(shape.orientations(4))  # no duplicates
    assert got == _brute_orientation_classes(shape, 4)


def test_cylinder_rests_upright_or_on_its_side():
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    shape = shape_from_mesh(Item("c", "cylinder:0.03,0.1", density=1000.0), mesh)
    n = 32
    assert shape.mass == pytest.approx(0.5 * n * 0.03**2 * math.sin(2 * math.pi / n) * 0.1 * 1000.0)
    heights = sorted(round(_vertical_extent(shape, r), 4) for r in shape.resting)
    assert heights[-1] == pytest.approx(0.1)
    assert heights[0] == pytest.approx(0.06, abs=1e-3)
    assert len(shape.resting) == 2


def test_orientations_rejects_zero_steps():
    with pytest.raises(InputError):
        _box_shape((0.1, 0.1, 0.1)).orientations(0)


def test_place_moves_centre_of_mass_and_mesh():
    shape = _box_shape((0.1, 0.06, 0.04), mass=1.5)
    rotation = yaw_matrix(math.pi / 2)
    body = place(shape, make_pose(rotation, [0.2, 0.1, 0.02]))
    assert body.id == "b" and body.mass == 1.5
    assert np.allclose(body.com, [0.2, 0.1, 0.02])
    assert np.allclose(body.mesh.bounds, [[0.17, 0.05, 0.0], [0.23, 0.15, 0.04]])
    assert np.allclose(shape.mesh.bounds, [[-0.05, -0.03, -0.02], [0.05, 0.03, 0.02]])  # shared mesh untouched


def test_place_accepts_arrays_and_poses_alike():
    shape = _box_shape((0.1, 0.1, 0.1))
    m = np.eye(4)
    m[:3, 3] = [1.0, 2.0, 3.0]
    assert np.allclose(place(shape, m).mesh.vertices, place(shape, Pose.from_matrix(m)).mesh.vertices)
    with pytest.raises(InputError):
        pose_matrix(np.eye(3))


def test_resting_pose_sets_lowest_point_on_the_floor():
    shape = _box_shape((0.1, 0.06, 0.04))
    for r in shape.orientations(4):
        body = place(shape, resting_pose(shape, r, 0.1, 0.1, floor=0.03))
        assert body.mesh.bounds[0][2] == pytest.approx(0.03)
        assert np.allclose(body.com[:2], [0.1, 0.1])


def test_yaw_matrix_turns_counter_clockwise():
    assert np.allclose(yaw_matrix(math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(yaw_matrix(0.3) @ yaw_matrix(-0.3), np.eye(3))


def test_surface_heights_of_a_box():
    box = trimesh.creation.box(bounds=[[0, 0, 0.1], [0.2, 0.1, 0.3]])
    pts = np.array([[0.1, 0.05], [0.0, 0.0], [0.3, 0.05]])
    top = surface_heights(box, pts, side="top")
    bottom, faces = surface_heights(box, pts, side="bottom", return_faces=True)
    assert np.allclose(top[:2], 0.3) and np.isnan(top[2])
    assert np.allclose(bottom[:2], 0.1) and faces[2] == -1 and faces[0] >= 0
    with pytest.raises(ValueError):
        surface_heights(box, pts, side="left")


def _ray_heights(mesh, points, side):
    z0 = mesh.bounds[1][2] + 1 if side == "top" else mesh.bounds[0][2] - 1
    direction = [0, 0, -1] if side == "top" else [0, 0, 1]
    origins = np.c_[points, np.full(len(points), z0)]
    locs, idx, _ = mesh.ray.intersects_location(origins, np.tile(direction, (len(points), 1)))
    out = np.full(len(points), np.nan)
    for k in range(len(points)):
        z = locs[idx == k][:, 2]
        if len(z):
            out[k] = z.max() if side == "top" else z.min()
    return out


@pytest.mark.parametrize("side", ["top", "bottom"])
def test_surface_heights_match_ray_casting(side):
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.03, sections=24)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 0.5, 0]))
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.06, 0.06, size=(400, 2))
    got = surface_heights(mesh, pts, side=side)
    want = _ray_heights(mesh, pts, side)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got[~np.isnan(got)], want[~np.isnan(want)], atol=1e-9)


def test_missing_triangle_is_repaired_with_a_warning():
    mesh = trimesh.load(MESHES / "box_missing_triangle.stl", force="mesh")
    with pytest.warns(UserWarning, match="holey.*repaired"):
        solid = prepare_mesh(mesh, "holey")
    assert solid.is_watertight and solid.volume == pytest.approx(0.06**3)


def test_open_cup_becomes_its_convex_hull_with_a_warning():
    mesh = trimesh.load(MESHES / "open_cup.stl", force="mesh")
    with pytest.warns(UserWarning, match="cup.*convex hull"):
        solid = prepare_mesh(mesh, "cup")
    assert solid.is_watertight
    assert solid.volume == pytest.approx(mesh.convex_hull.volume)


@pytest.mark.parametrize("name", ["flat_square.stl", "empty.stl"])
def test_degenerate_meshes_are_input_errors(name):
    mesh = trimesh.load(MESHES / name, force="mesh")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError, match="flat"):
            prepare_mesh(mesh, "flat")


def test_non_finite_vertices_are_input_errors():
    mesh = trimesh.creation.box((0.1, 0.1, 0.1))
    vertices = mesh.vertices.copy()
    vertices[0, 0] = np.nan
    bad = trimesh.Trimesh(vertices=vertices, faces=mesh.faces, process=False)
    with pytest.raises(InputError, match="non-finite"):
        prepare_mesh(bad, "nan box")


def test_large_meshes_are_decimated_only_if_still_solid():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.05)  # 20480 faces
    solid = prepare_mesh(mesh, "ball", max_faces=3000)
    assert len(solid.faces) <= 5000
    assert solid.is_watertight
    assert solid.volume == pytest.approx(mesh.volume, rel=0.02)


def test_resting_rotations_limit():
    rots, probs = resting_rotations(trimesh.creation.box((0.1, 0.06, 0.04)), limit=2)
    assert len(rots) == len(probs) == 2


def test_contains_points_matches_trimesh_ray_test():
    from anyorder.oracle.geometry import contains_points

    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.04, sections=20)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.7, [0.3, 1, 0]))
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.06, 0.06, size=(500, 3))
    assert np.array_equal(contains_points(mesh, pts), mesh.contains(pts))
