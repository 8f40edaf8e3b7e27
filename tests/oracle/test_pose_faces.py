"""The underside of an item at a pose tried by settling: faces chosen from the item's own normals turned
(triangle_grid.PoseFaces) are side_grid's faces of the moved mesh, the same triangles in the same order."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

from anyorder.model import Item
from anyorder.oracle import settle, triangle_grid
from anyorder.oracle.geometry import fresh_surface_heights, pose_surface_heights
from anyorder.oracle.items import load_shape
from anyorder.oracle.triangle_grid import PoseFaces, side_grid

SOURCES = ("ycb:025_mug", "ycb:056_tennis_ball", "box:0.08,0.06,0.05", "ycb:003_cracker_box", "ycb:051_large_clamp")


@pytest.fixture(scope="module")
def meshes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return [load_shape(Item(f"s{k}", src)).mesh for k, src in enumerate(SOURCES)]


def _pose(rng, small: bool) -> np.ndarray:
    """A rotation as settling builds them (a resting turn, then small turns about pivots) and a shift."""
    pose = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), rng.normal(size=3))
    for _ in range(rng.integers(0, 6) if small else 0):
        pivot = rng.uniform(-0.1, 0.1, 3)
        turn = trimesh.transformations.rotation_matrix(rng.uniform(-0.05, 0.05), rng.normal(size=3), pivot)
        pose = turn @ pose
    pose[:3, 3] += rng.uniform(0.0, 0.6, 3)
    return pose


def _same_as_side_grid(faces: PoseFaces, mesh: trimesh.Trimesh, pose: np.ndarray) -> None:
    moved = np.asarray(mesh.vertices) @ pose[:3, :3].T + pose[:3, 3]
    for side in ("top", "bottom"):
        expected = side_grid(moved, np.asarray(mesh.faces), side)
        got = faces.triangles(moved, pose[:3, :3], side)
        assert np.array_equal(got, expected.triangles)


@pytest.mark.parametrize("seed", range(3))
def test_faces_chosen_from_turned_normals_are_side_grids(meshes, seed):
    rng = np.random.default_rng(900 + seed)
    for mesh in meshes:
        faces = PoseFaces(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        for k in range(6):
            _same_as_side_grid(faces, mesh, _pose(rng, small=k % 2 == 1))


def test_axis_turns_leave_vertical_faces_out_as_side_grid_does(meshes):
    # a box turned about z only: its side faces' normals have z of rounding size on both computations
    box = trimesh.creation.box((0.08, 0.06, 0.05))
    faces = PoseFaces(np.asarray(box.vertices), np.asarray(box.faces))
    for angle in np.linspace(0.0, 2 * np.pi, 37):
        pose = trimesh.transformations.rotation_matrix(angle, [0, 0, 1])
        pose[:3, 3] = (0.3, 0.2, 0.1)
        _same_as_side_grid(faces, box, pose)
        assert len(faces.kept(np.asarray(box.vertices) @ pose[:3, :3].T + pose[:3, 3], pose[:3, :3], "bottom")) == 2


def test_faces_near_the_threshold_are_decided_by_trimeshs_normals(monkeypatch):
    # nearly vertical faces whose unit normal's z is -1e-9 * k for k within 1e-6 of 1: too close to side_grid's
    # threshold to call from the turned normals, so trimesh's normals of those faces decide
    rng = np.random.default_rng(4)
    ks = 1.0 + np.concatenate([[0.0], rng.choice([-1.0, 1.0], 11) * 10.0 ** -rng.uniform(6, 15, 11)])
    vertices, faces = [], []
    for n, k in enumerate(ks):
        x = 0.1 * n
        vertices += [[x, 0.0, 0.0], [x + 0.05, 0.0, 0.0], [x, -0.03e-9 * k, 0.03]]
        faces.append([3 * n, 3 * n + 1, 3 * n + 2])
    n = len(ks)
    vertices += [[0.0, 0.0, -0.01], [0.05, 0.05, -0.01], [0.05, 0.0, -0.01], [0.0, 0.0, 0.05], [0.05, 0.0, 0.05],
                 [0.05, 0.05, 0.05]]
    faces += [[3 * n, 3 * n + 1, 3 * n + 2], [3 * n + 3, 3 * n + 4, 3 * n + 5]]  # one face down, one up: clear
    vertices, faces = np.array(vertices), np.array(faces)
    subsets = []
    normals = trimesh.triangles.normals
    monkeypatch.setattr(triangle_grid.trimesh.triangles, "normals",
                        lambda triangles: subsets.append(len(triangles)) or normals(triangles=triangles))
    chosen = PoseFaces(vertices, faces)
    for k in range(30):
        pose = trimesh.transformations.rotation_matrix(0.0 if k < 3 else rng.uniform(-1e-14, 1e-14), [1.0, 0, 0])
        pose[:3, 3] = 0.0 if k < 3 else rng.uniform(0, 0.3, 3)
        moved = vertices @ pose[:3, :3].T + pose[:3, 3]
        for side in ("top", "bottom"):
            expected = np.nonzero(triangle_grid._side_pick(moved[faces], side))[0]
            assert np.array_equal(chosen.kept(moved, pose[:3, :3], side), expected)
    assert any(0 < n < len(faces) for n in subsets)  # some faces, not all, were asked of trimesh


def test_a_face_on_the_threshold_sends_every_face_to_trimeshs_normals(monkeypatch):
    # edges (1/16, 0, 0) and (0, -2**-40, 1e9 * 2**-40): the unit normal's z is -1e-9 to the last bit, exactly
    # side_grid's threshold, where only trimesh's normals of the whole mesh can tell which side it falls on
    p, q = 0.0625, 2.0**-40
    vertices = np.array([[0.0, 0.0, 0.0], [p, 0.0, 0.0], [p, -q, 1e9 * q], [0.0, 0.01, 0.0], [0.01, 0.0, -0.01]])
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 3, 4]])
    assert float(trimesh.triangles.normals(vertices[faces[:1]])[0][0, 2]) == -1e-9
    calls = []
    whole = triangle_grid._side_pick
    monkeypatch.setattr(triangle_grid, "_side_pick", lambda *a: calls.append(1) or whole(*a))
    chosen = PoseFaces(vertices, faces)
    for side in ("top", "bottom"):
        assert np.array_equal(chosen.kept(vertices, np.eye(3), side), np.nonzero(whole(vertices[faces], side))[0])
    assert len(calls) == 1  # the bottom; the top is 2e-9 away from its threshold


def test_settling_asks_the_underside_of_the_grid_side_grid_builds(meshes):
    rng = np.random.default_rng(12)
    for mesh in meshes:
        faces = settle._pose_faces(mesh)
        assert settle._pose_faces(mesh) is faces  # kept with the mesh
        pose = _pose(rng, small=True)
        moved = np.asarray(mesh.vertices) @ pose[:3, :3].T + pose[:3, 3]
        lo, hi = moved.min(axis=0)[:2] - 0.01, moved.max(axis=0)[:2] + 0.01
        points = np.concatenate([rng.uniform(lo, hi, (800, 2)), moved[:, :2]])
        expected = pose_surface_heights(moved, np.asarray(mesh.faces), points, "bottom")
        got = fresh_surface_heights(faces.triangles(moved, pose[:3, :3], "bottom"), points, "bottom")
        assert np.array_equal(got, expected, equal_nan=True)
