"""Vertical-line heights and ray crossings found in one compiled pass are those of the pair listing, bit for bit.

``TriangleGrid.envelope`` finds each point's bucket (or sub-cell) inside its compiled loop, and
``fresh_envelope`` also builds the grid's numbers and bucket index there, for a triangle set asked once.  Both
must give exactly what the grid's pair listing (``covering``, its buckets found in arrays) gives: the greatest
(least) height over the pairs of each point, and the first triangle of that height.  ``TriangleGrid.crossings``
counts the pairs above each point (the ray parity of ``contains_points``) the same way.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.model import Item
from anyorder.oracle.items import load_shape
from anyorder.oracle.triangle_grid import TriangleGrid, fresh_envelope


def _listed_envelope(grid: TriangleGrid, points: np.ndarray, eps: float, highest: bool) -> tuple[np.ndarray,
                                                                                                 np.ndarray]:
    """The envelope from the pairs ``covering`` lists: per point the first pair of the greatest (least) height."""
    heights = np.full(len(points), np.nan)
    best = np.full(len(points), -1, dtype=np.int64)
    point, triangle, z = grid.covering(points, eps)
    for p, t, h in zip(point.tolist(), triangle.tolist(), z.tolist()):
        if best[p] == -1 or (highest and h > heights[p]) or (not highest and h < heights[p]):
            heights[p], best[p] = h, t
    return heights, best


def _points(rng: np.random.Generator, triangles: np.ndarray, count: int) -> np.ndarray:
    """Random points over the triangles' box and a margin, their corners and the midpoints of their edges."""
    flat = triangles.reshape(-1, 3)
    lo, hi = flat.min(axis=0)[:2] - 0.01, flat.max(axis=0)[:2] + 0.01
    return np.concatenate([rng.uniform(lo, hi, (count, 2)), triangles[:, 0, :2],
                           (triangles[:, 0, :2] + triangles[:, 1, :2]) / 2])


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.array_equal(a[0], b[0], equal_nan=True) and np.array_equal(a[1], b[1]))


@pytest.fixture(scope="module")
def meshes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        sources = ("ycb:025_mug", "ycb:056_tennis_ball", "ycb:003_cracker_box", "box:0.08,0.06,0.05")
        return [load_shape(Item(f"m{k}", src)).mesh for k, src in enumerate(sources)]


@pytest.mark.parametrize("highest", [True, False])
def test_grid_envelope_equals_the_pair_listing_on_first_and_later_queries(meshes, highest):
    rng = np.random.default_rng(31)
    for mesh in meshes:
        triangles = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
        grid, listing = TriangleGrid(triangles), TriangleGrid(triangles)
        for query in range(4):  # the first query goes through whole buckets, the later ones through sub-cells
            points = _points(rng, triangles, 300)
            got = grid.envelope(points, 1e-9, highest)
            assert _same(got, _listed_envelope(listing, points, 1e-9, highest)), query
        assert grid._fine is not None


def test_a_query_outside_the_grid_leaves_everything_unfound(meshes):
    triangles = np.asarray(meshes[0].vertices)[np.asarray(meshes[0].faces)]
    heights, best = TriangleGrid(triangles).envelope(np.array([[5.0, 5.0], [-5.0, 0.0]]), 1e-9, True)
    assert np.isnan(heights).all() and (best == -1).all()


@pytest.mark.parametrize("side", ["top", "bottom"])
def test_fresh_envelope_equals_a_new_grid_at_turned_poses(meshes, side):
    rng = np.random.default_rng(32)
    for mesh in meshes:
        for _ in range(8):
            pose = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), rng.normal(size=3))
            moved = np.asarray(mesh.vertices) @ pose[:3, :3].T + rng.uniform(0.0, 0.5, 3)
            triangles = moved[np.asarray(mesh.faces)]
            points = _points(rng, triangles, 300)
            expected = TriangleGrid(triangles).envelope(points, 1e-9, side == "top")[0]
            assert np.array_equal(fresh_envelope(triangles, points, 1e-9, side == "top"), expected, equal_nan=True)


coordinate = st.floats(-1.0, 1.0, allow_nan=False, width=32).map(float)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(*[coordinate] * 9), min_size=0, max_size=30), st.integers(0, 2**31), st.booleans(),
       st.sampled_from([0.0, 1e-9, -1e-9, 1e-7]))
def test_fresh_envelope_equals_a_new_grid_on_random_triangle_sets(corners, seed, highest, eps):
    """Any triangles, degenerate and overlapping ones too; points anywhere, on corners and edges."""
    triangles = np.array(corners, dtype=float).reshape(-1, 3, 3)
    rng = np.random.default_rng(seed)
    points = _points(rng, triangles, 60) if len(triangles) else rng.uniform(-1, 1, (10, 2))
    expected = TriangleGrid(triangles).envelope(points, eps, highest)
    assert np.array_equal(fresh_envelope(triangles, points, eps, highest), expected[0], equal_nan=True)
    assert _same(expected, _listed_envelope(TriangleGrid(triangles), points, eps, highest))


def test_fresh_envelope_refuses_a_widening_the_grid_refuses():
    with pytest.raises(ValueError, match="at most 1e-7"):
        fresh_envelope(np.zeros((1, 3, 3)), np.zeros((1, 2)), 1e-6, True)


def test_crossings_equal_the_pairs_above_each_point_on_first_and_later_queries(meshes):
    rng = np.random.default_rng(33)
    for mesh in meshes:
        triangles = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
        grid, listing = TriangleGrid(triangles), TriangleGrid(triangles)
        lo, hi = triangles.reshape(-1, 3).min(axis=0) - 0.01, triangles.reshape(-1, 3).max(axis=0) + 0.01
        for query in range(3):
            points = np.concatenate([rng.uniform(lo, hi, (400, 3)), triangles[:, 0], triangles[:, :2].mean(axis=1)])
            point, _, z = listing.covering(points[:, :2], 0.0)
            expected = np.bincount(point[z > points[point, 2]], minlength=len(points))
            assert np.array_equal(grid.crossings(points, 0.0), expected), query
            assert (expected % 2 == 1).any() and (expected % 2 == 0).any()


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 400), st.floats(-0.2, 1.2), st.floats(0.0, 1.0), st.floats(-0.2, 1.2),
       st.floats(0.0, 1.0), st.floats(-0.2, 1.2))
def test_settlings_box_query_equals_the_array_version(seed, count, lo_x, width, lo_y, depth, hi_z):
    """The support points inside a box, from the compiled loop, are those of the slice of the x order sorted back
    and the y and z masks, in the same order (ties in x and points on the box's faces included)."""
    from anyorder.oracle.triangle_kernel import points_in_box

    rng = np.random.default_rng(seed)
    points = np.round(rng.uniform(0.0, 1.0, (count, 3)), 2)  # coarse: many ties and points on the faces
    by_x = np.argsort(points[:, 0], kind="stable")
    xs = points[by_x, 0]
    lo, hi = np.array([lo_x, lo_y]), np.array([lo_x + width, lo_y + depth, hi_z])
    pick = np.sort(by_x[np.searchsorted(xs, lo[0], side="left"): np.searchsorted(xs, hi[0], side="right")])
    theirs = points[pick]
    expected = theirs[(theirs[:, 1] >= lo[1]) & (theirs[:, 1] <= hi[1]) & (theirs[:, 2] <= hi[2])]
    got = points_in_box(points, by_x, xs, lo[0], lo[1], hi[0], hi[1], hi[2])
    assert got.shape == expected.shape and np.array_equal(got, expected)


@pytest.mark.parametrize("width", [0.01, 0.9])
def test_settlings_box_query_takes_either_path_with_the_same_rows(width):
    """A box over a small run of the x order (sorted back) and one over most of the points (every row tested):
    both give the rows of the masks, in their own order."""
    from anyorder.oracle.triangle_kernel import points_in_box

    rng = np.random.default_rng(7)
    points = np.round(rng.uniform(0.0, 1.0, (2000, 3)), 3)
    by_x = np.argsort(points[:, 0], kind="stable")
    lo, hi = np.array([0.05, 0.1]), np.array([0.05 + width, 0.8, 0.7])
    run = np.searchsorted(points[by_x, 0], hi[0], side="right") - np.searchsorted(points[by_x, 0], lo[0])
    assert (16 * run < len(points)) == (width < 0.05)  # the two paths of the loop
    mask = ((points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0]) & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1])
            & (points[:, 2] <= hi[2]))
    got = points_in_box(points, by_x, points[by_x, 0], lo[0], lo[1], hi[0], hi[1], hi[2])
    assert len(got) > 0 and np.array_equal(got, points[mask])


def _facing_reference(faces, vertex_count, owner, normal_z, down):
    """Settling's choice of sample points by ``np.minimum.at`` / ``np.maximum.at`` over the faces' corners."""
    per_vertex = np.full(vertex_count, np.inf if down else -np.inf)
    with np.errstate(invalid="ignore"):  # a nan normal propagates, as it should
        (np.minimum if down else np.maximum).at(per_vertex, faces.ravel(), np.repeat(normal_z, 3))
    if down:
        return (per_vertex[owner[:, 0]] < 0.5) | (per_vertex[owner[:, 1]] < 0.5)
    return (per_vertex[owner[:, 0]] > -0.5) | (per_vertex[owner[:, 1]] > -0.5)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 60), st.integers(0, 80), st.booleans(), st.booleans())
def test_facing_samples_equal_the_array_version(seed, vertices, face_count, down, with_nan):
    """The compiled choice of sample points next to a face turned down (up) is the array version's, with unused
    vertices, normals exactly at the threshold and a nan normal (which ``np.minimum.at`` propagates)."""
    from anyorder.oracle.triangle_kernel import facing_samples

    rng = np.random.default_rng(seed)
    faces = rng.integers(0, vertices, (face_count, 3)).astype(np.int64)
    normal_z = rng.choice([-1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0], face_count) if face_count else np.zeros(0)
    if with_nan and face_count:
        normal_z[rng.integers(0, face_count)] = np.nan
    owner = rng.integers(0, vertices, (3 * vertices, 2)).astype(np.int64)
    got = facing_samples(faces, vertices, owner, normal_z, down, 0.5)
    assert np.array_equal(got, _facing_reference(faces, vertices, owner, normal_z, down))


def test_facing_samples_of_a_ball():
    """A ball's points next to a face turned down (normal z below 0.5) leave out its top cap, and those next to a
    face turned up its bottom cap; both equal the array version."""
    from anyorder.oracle.settle import _facing, _samples

    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    points, owner = _samples(ball)
    faces, normal_z = np.asarray(ball.faces), np.asarray(ball.face_normals)[:, 2]
    down = _facing(faces, len(ball.vertices), owner, normal_z, down=True)
    up = _facing(faces, len(ball.vertices), owner, normal_z, down=False)
    assert not down[np.argmax(points[:, 2])] and down[np.argmin(points[:, 2])]
    assert up[np.argmax(points[:, 2])] and not up[np.argmin(points[:, 2])]
    assert np.array_equal(down, _facing_reference(faces, len(ball.vertices), owner, normal_z, True))
    assert np.array_equal(up, _facing_reference(faces, len(ball.vertices), owner, normal_z, False))
