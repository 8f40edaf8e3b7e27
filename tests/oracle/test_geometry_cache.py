"""Geometry built once (fcl hierarchies per shape, triangle grids per mesh, bounds before sampling)
gives the same collision, contact, height and loading answers as a fresh build."""

from __future__ import annotations

import warnings

import fcl
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.model import Container, Item
from anyorder.oracle import collision, contacts, loading, offset, stability, triangle_grid
from anyorder.oracle.collision import CollisionScene
from anyorder.oracle.contacts import pair_contacts
from anyorder.oracle.geometry import make_pose, place, pose_surface_heights, surface_height_bounds, surface_heights
from anyorder.oracle.gripper import Gripper, grasp_candidates, gripper_mesh, suction_points
from anyorder.oracle.items import load_shape
from anyorder.oracle.planner import HeightmapPlanner, _Pile
from anyorder.oracle.bodies import PlacedBody

BOX = Container("B", 0.4, 0.3, 0.3)
SOURCES = ("ycb:025_mug", "ycb:056_tennis_ball", "box:0.08,0.06,0.05", "ycb:003_cracker_box")


@pytest.fixture(scope="module")
def shapes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return [load_shape(Item(f"s{k}", src)) for k, src in enumerate(SOURCES)]


def random_bodies(shapes, rng, count=4):
    """Shapes at random resting rotations and positions, some overlapping, some apart, some touching."""
    out = []
    for k in range(count):
        shape = shapes[rng.integers(len(shapes))]
        rotation = shape.orientations(4)[rng.integers(len(shape.orientations(4)))]
        lowest = (np.asarray(shape.mesh.vertices) @ rotation.T).min(axis=0)
        xy = rng.uniform(0.05, 0.2, 2)
        z = -lowest[2] + (0.0 if rng.random() < 0.5 else rng.uniform(0.0, 0.1))
        body = place(shape, make_pose(rotation, [xy[0], xy[1], z]))
        out.append(PlacedBody(f"b{k}", body.mesh, body.mass, body.com, body.local_mesh, body.transform))
    return out


def triangles_and_hard_points(shapes, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random body's triangles, and query points: random ones over it, its vertices and edge midpoints."""
    rng = np.random.default_rng(seed)
    body = random_bodies(shapes, rng, count=1)[0]
    triangles = np.asarray(body.mesh.triangles)
    lo, hi = body.mesh.bounds[0][:2] - 0.01, body.mesh.bounds[1][:2] + 0.01
    points = np.concatenate([rng.uniform(lo, hi, (2000, 2)), triangles[:, :, :2].reshape(-1, 2),
                             triangles[:, :2, :2].mean(axis=1)])
    return triangles, points


def fresh(body: PlacedBody) -> PlacedBody:
    """The same body as a new mesh object with no shape behind it: everything is built from scratch."""
    mesh = trimesh.Trimesh(np.array(body.mesh.vertices), np.array(body.mesh.faces), process=False)
    return PlacedBody(body.id, mesh, body.mass, body.com.copy())


def brute_heights(mesh: trimesh.Trimesh, points: np.ndarray, side: str) -> np.ndarray:
    """Every triangle against every point (the definition, no buckets)."""
    normals = np.asarray(mesh.face_normals)[:, 2]
    tris = np.asarray(mesh.triangles)[normals > 1e-9 if side == "top" else normals < -1e-9]
    out = np.full(len(points), np.nan)
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    v0, v1 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    det = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    ok = np.abs(det) > 1e-18
    for k, p in enumerate(points):
        v2 = p - a[:, :2]
        u = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / np.where(ok, det, 1.0)
        v = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / np.where(ok, det, 1.0)
        inside = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
        if inside.any():
            z = (a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2]))[inside]
            out[k] = z.max() if side == "top" else z.min()
    return out


@pytest.mark.parametrize("seed", range(6))
def test_collisions_and_distances_match_a_fresh_build(shapes, seed):
    rng = np.random.default_rng(seed)
    bodies = random_bodies(shapes, rng)
    cached, rebuilt = CollisionScene(BOX), CollisionScene(BOX)
    for body in bodies[:-1]:
        cached.add(body)
        rebuilt.add(fresh(body))
    probe = bodies[-1]
    hits = cached.penetrations(probe)
    collision._MODELS.clear()
    again = rebuilt.penetrations(fresh(probe))
    assert [n for n, _ in hits] == [n for n, _ in again]
    assert [d for _, d in hits] == pytest.approx([d for _, d in again], abs=1e-9)
    name, gap = cached.min_distance(probe)
    name2, gap2 = rebuilt.min_distance(fresh(probe))
    assert name == name2 and gap == pytest.approx(gap2, abs=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_surface_heights_match_every_triangle_and_bounds_hold(shapes, seed):
    rng = np.random.default_rng(100 + seed)
    body = random_bodies(shapes, rng, count=1)[0]
    lo, hi = body.mesh.bounds[0][:2] - 0.01, body.mesh.bounds[1][:2] + 0.01
    points = rng.uniform(lo, hi, (300, 2))
    corners = np.asarray(body.mesh.vertices)[:20, :2]
    points[: len(corners)] = corners  # on vertices and edges, the hard cases
    for side in ("top", "bottom"):
        heights = surface_heights(body.mesh, points, side=side)
        assert np.array_equal(np.isnan(heights), np.isnan(brute_heights(body.mesh, points, side)))
        assert heights[~np.isnan(heights)] == pytest.approx(brute_heights(body.mesh, points, side)[~np.isnan(heights)], abs=1e-12)
        low, high = surface_height_bounds(body.mesh, points, side=side)
        found = ~np.isnan(heights)
        assert np.all(low[found] <= heights[found] + 1e-15) and np.all(heights[found] <= high[found] + 1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_a_grid_asked_again_answers_as_a_fresh_one_bit_for_bit(shapes, seed):
    """The split buckets of a grid queried more than once give exactly the pairs and heights of the first query's
    whole buckets, on random points and on the vertices and edge midpoints of the triangles (the hard cases)."""
    triangles, points = triangles_and_hard_points(shapes, 300 + seed)
    reused = triangle_grid.TriangleGrid(triangles)
    reused.covering(triangles[:1, 0, :2], eps=0.0)  # the next queries go through the split buckets
    for eps in (1e-9, 0.0, -1e-9):
        first = triangle_grid.TriangleGrid(triangles).covering(points, eps)
        again = reused.covering(points, eps)
        assert reused._fine is not None
        assert all(np.array_equal(a, b) for a, b in zip(first, again))


@pytest.mark.parametrize("seed", range(4))
def test_a_pose_grid_answers_as_the_moved_mesh_bit_for_bit(shapes, seed):
    """The underside of an item at a pose tried once (a grid built from the moved vertices, without a Trimesh)
    holds the triangles of the moved mesh's own grid and gives its heights exactly, for both sides, at tilted
    poses as settling tries them and on the vertices (the hard cases)."""
    rng = np.random.default_rng(400 + seed)
    shape = shapes[seed % len(shapes)]
    turn = trimesh.transformations.rotation_matrix(rng.uniform(0.0, 0.2), rng.normal(size=3))
    pose = turn @ trimesh.transformations.translation_matrix(rng.uniform(0.0, 0.2, 3))
    local = np.asarray(shape.mesh.vertices)
    moved = local @ pose[:3, :3].T + pose[:3, 3]
    mesh = trimesh.Trimesh(moved, shape.mesh.faces, process=False)
    lo, hi = mesh.bounds[0][:2] - 0.01, mesh.bounds[1][:2] + 0.01
    points = np.concatenate([rng.uniform(lo, hi, (1500, 2)), moved[:, :2]])
    for side in ("top", "bottom"):
        grid = triangle_grid.side_grid(moved, np.asarray(shape.mesh.faces), side)
        assert np.array_equal(grid.triangles, triangle_grid.TriangleGrid(
            np.asarray(mesh.triangles)[triangle_grid._facing(mesh, side)]).triangles)
        expected = surface_heights(mesh, points, side=side)
        assert np.array_equal(pose_surface_heights(moved, shape.mesh.faces, points, side), expected, equal_nan=True)


def one_rim_at_a_time(gripper: Gripper, body: PlacedBody, limit: int = 8) -> list[np.ndarray]:
    """Suction grasps as the definition reads: each candidate point's rim asked on its own, in order."""
    import math

    mesh = body.mesh
    grid = suction_points(gripper, body)
    heights, faces = surface_heights(fresh(body).mesh, grid, side="top", return_faces=True)
    normals = np.asarray(mesh.face_normals)
    angles = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    rim = gripper.cup_radius * np.c_[np.cos(angles), np.sin(angles)]
    out, seen = [], set()
    for point, height, face in zip(grid, heights, faces):
        if face < 0 or normals[face, 2] < math.cos(math.radians(gripper.max_tilt_degrees)):
            continue
        key = (round(float(point[0]), 9), round(float(point[1]), 9))
        if key in seen:
            continue
        seen.add(key)
        under = surface_heights(fresh(body).mesh, point + rim, side="top")  # a new grid: its first, whole buckets
        band = np.r_[under, height]
        if np.any(np.isnan(under)) or band.max() - band.min() > gripper.seal_tolerance:
            continue
        out.append(np.array([point[0], point[1], float(band.max())]))
        if len(out) >= limit:
            break
    return out


@pytest.mark.parametrize("seed", range(3))
def test_suction_grasps_asked_in_chunks_equal_one_rim_at_a_time(shapes, seed):
    rng = np.random.default_rng(500 + seed)
    for body in random_bodies(shapes, rng, count=4):
        for limit in (1, 3, 8):
            batched = grasp_candidates(Gripper(), body, limit)
            expected = one_rim_at_a_time(Gripper(), body, limit)
            assert len(batched) == len(expected)
            assert all(np.array_equal(a, b) for a, b in zip(batched, expected))


@pytest.mark.parametrize("shape", [(2500, 3), (40, 8), (1, 2), (300, 1)])
def test_column_extremes_equal_the_reductions_down_the_columns(shape):
    rng = np.random.default_rng(9)
    values = rng.normal(size=shape)
    values[1::2] = values[0]  # rows repeated: ties in every column
    low, high = triangle_grid.column_extremes(values)
    assert np.array_equal(low, values.min(axis=0)) and np.array_equal(high, values.max(axis=0))
    assert np.array_equal(triangle_grid.column_extremes(values[:, :1])[0], values[:, :1].min(axis=0))


@pytest.mark.parametrize("shape", [(500, 3, 2), (500, 3, 3), (300, 2, 3), (200, 3), (100, 2)])
def test_triangle_and_edge_extremes_equal_the_reductions(shape):
    rng = np.random.default_rng(7)
    values = rng.normal(size=shape)
    values[::7, 1] = values[::7, 0]  # ties
    values[::11, 0] = 0.0
    values[::11, 1] = -0.0  # signed zeros
    low, high = triangle_grid.corner_extremes(values)
    assert np.array_equal(low, values.min(axis=1)) and np.array_equal(high, values.max(axis=1))


def test_cached_friction_cones_and_torques_equal_fresh_ones_bit_for_bit():
    rng = np.random.default_rng(8)
    for normal in list(rng.normal(size=(20, 3))) + [np.array([0.0, 0.0, 1.0]), np.array([0.95, 0.0, 0.31])]:
        normal = normal / np.linalg.norm(normal)
        for mu in (0.0, 0.5 / 1.2, 0.5):
            first = stability._cone_generators(normal, mu)
            assert np.array_equal(first, stability._fresh_cone_generators(normal, mu))
            assert stability._cone_generators(normal.copy(), mu) is first  # the second asks the cache
            lever = rng.normal(size=3)
            assert np.array_equal(stability._cross(lever, first), np.cross(lever, first))
            assert np.array_equal(stability._cross(first, first[::-1]), np.cross(first, first[::-1]))


def test_a_mesh_changed_in_place_gets_a_new_grid_and_hierarchy():
    box = trimesh.creation.box((0.2, 0.2, 0.1))
    point = np.array([[0.0, 0.0]])
    assert surface_heights(box, point)[0] == pytest.approx(0.05)
    scene = CollisionScene()
    scene.add(trimesh.creation.box(bounds=[[0.3, -0.1, -0.05], [0.5, 0.1, 0.05]]), "other")
    assert scene.penetrations(box) == []
    box.apply_translation((0.0, 0.0, 0.1))
    assert surface_heights(box, point)[0] == pytest.approx(0.15)
    box.apply_translation((0.25, 0.0, -0.1))
    assert [n for n, _ in scene.penetrations(box)] == ["other"]


@pytest.mark.parametrize("seed", range(6))
def test_loading_and_contacts_match_a_fresh_build(shapes, seed):
    rng = np.random.default_rng(200 + seed)
    bodies = random_bodies(shapes, rng)
    item, others = bodies[0], bodies[1:]
    gripper = Gripper()
    grasps = grasp_candidates(gripper, item)
    tool = gripper_mesh(gripper, item, grasps[0]) if grasps else None
    blocked = loading.loading_obstructions(item, tool, others, BOX)
    contacts = [(c.a, c.b, tuple(np.round(c.point, 12))) for o in others for c in pair_contacts(o, item)]
    # no caches: every offset shape, sweep and structure rebuilt
    offset._SHAPES.clear()
    triangle_grid._GRIDS.clear()
    fresh_tool = None if tool is None else trimesh.Trimesh(np.array(tool.vertices), np.array(tool.faces), process=False)
    assert loading.loading_obstructions(fresh(item), fresh_tool, [fresh(o) for o in others], BOX) == blocked
    again = [(c.a, c.b, tuple(np.round(c.point, 12))) for o in others for c in pair_contacts(fresh(o), fresh(item))]
    assert again == contacts


def test_contacts_from_cached_surfaces_equal_a_fresh_build_bit_for_bit(shapes):
    """Surface arrays kept per placed mesh, topology per shape (from the local mesh): the same floats."""

    def features(pairs):
        return [(c.a, c.b, c.point.tobytes(), c.normal.tobytes()) for a, b in pairs for c in pair_contacts(a, b, 0.002)]

    found = 0
    for seed in range(6):
        bodies = random_bodies(shapes, np.random.default_rng(300 + seed), count=5)
        pairs = [(a, b) for i, a in enumerate(bodies) for b in bodies[i + 1 :]]
        first = features(pairs)
        assert features(pairs) == first  # again from the caches
        contacts._SURFACES.clear()
        contacts._TOPOLOGY.clear()
        assert features([(fresh(a), fresh(b)) for a, b in pairs]) == first
        found += len(first)
    assert found > 0, "some pair must touch for the comparison to mean something"


def test_planner_contacts_skip_only_pairs_beyond_the_margin(shapes):
    rng = np.random.default_rng(7)
    planner = HeightmapPlanner(resolution=0.01)
    for _ in range(4):
        bodies = random_bodies(shapes, rng)
        pile = _Pile(BOX, None, CollisionScene())
        pile.bodies = {b.id: b for b in bodies[1:]}
        found = planner._new_contacts(pile, bodies[0])
        margin = planner.params.contact_margin
        every = [c for b in bodies[1:] for c in pair_contacts(b, bodies[0], margin)]
        key = lambda c: (c.a, c.b, tuple(np.round(c.point, 12)))  # noqa: E731
        assert sorted(map(key, (c for c in found if c.b == bodies[0].id))) == sorted(map(key, every))


def test_lazy_candidates_come_in_penalised_score_order():
    planner = HeightmapPlanner(resolution=0.01)
    shape = load_shape(Item("lid", "box:0.1,0.06,0.02"))
    brick = load_shape(Item("brick", "box:0.1,0.08,0.04"))
    from anyorder.oracle.heightmap import Heightmap

    narrow = Container("N", 0.2, 0.08, 0.3)  # half of the floor is the brick's top: half the positions overhang
    pile = _Pile(narrow, Heightmap(narrow, 0.01), CollisionScene(narrow))
    pose = make_pose(np.eye(3), [0.05, 0.04, 0.02])
    planner._accept(pile, "brick", place(brick, pose), pose, None, None)
    maps = planner._orientations(shape)
    planner.stats = {"candidates": 0}
    got = list(planner._candidates(pile, maps))
    keys = [(c.score, c.orientation, c.i, c.j) for c in got]
    assert keys == sorted(keys) and len(got) > planner.max_tries
    for c in got:
        supported = planner._supported(pile.heightmap, maps[c.orientation], c.i, c.j, c.z)
        assert (c.score >= 10.0) == (not supported)
    assert any(c.score >= 10.0 for c in got)  # positions hanging over the brick's edge go last


def _covering_as_before(grid: triangle_grid.TriangleGrid, points: np.ndarray, eps: float, fine: bool):
    """``TriangleGrid.covering`` as it was written before it gathered column by column (whole rows of the boxes
    and terms per pair), for the whole buckets or the split ones."""
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))
    near, bucket = grid._buckets(points)
    if len(near) == 0:
        return empty
    start, members = grid.start, grid.members
    if fine:
        start, members = grid._fine_index()
        sub = grid._sub(points[near], grid._cell_of(bucket))
        bucket = bucket * 9 + sub[:, 0] * 3 + sub[:, 1]
    first, many = start[bucket], start[bucket + 1] - start[bucket]
    point_of_pair = np.repeat(near, many)
    offsets = np.arange(int(many.sum())) - np.repeat(np.cumsum(many) - many, many)
    tri_of_pair = members[np.repeat(first, many) + offsets]
    if len(tri_of_pair) == 0:
        return empty
    p = points[point_of_pair]
    box = grid._boxes()[tri_of_pair]
    near = (p[:, 0] >= box[:, 0]) & (p[:, 0] <= box[:, 2]) & (p[:, 1] >= box[:, 1]) & (p[:, 1] <= box[:, 3])
    point_of_pair, tri_of_pair, p = point_of_pair[near], tri_of_pair[near], p[near]
    t = grid._triangle_terms()[tri_of_pair]
    v2x, v2y = p[:, 0] - t[:, 0], p[:, 1] - t[:, 1]
    det = t[:, 7]
    ok = np.abs(det) > 1e-18
    safe = np.where(ok, det, 1.0)
    u = (v2x * t[:, 6] - t[:, 5] * v2y) / safe
    v = (t[:, 3] * v2y - v2x * t[:, 4]) / safe
    inside = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps)
    t, u, v = t[inside], u[inside], v[inside]
    return point_of_pair[inside], tri_of_pair[inside], t[:, 2] + u * t[:, 8] + v * t[:, 9]


@pytest.mark.parametrize("seed", range(4))
def test_covering_column_by_column_equals_whole_rows_bit_for_bit(shapes, seed):
    """The pairs and heights of a query, first through the whole buckets and then the split ones, are those of
    the row-by-row computation, on random points and on the triangles' vertices and edge midpoints."""
    triangles, points = triangles_and_hard_points(shapes, 500 + seed)
    for eps in (1e-9, 0.0, -1e-9):
        grid = triangle_grid.TriangleGrid(triangles)
        for fine in (False, True):  # the first query, then the split buckets
            got = grid.covering(points, eps)
            want = _covering_as_before(grid, points, eps, fine)
            assert len(got[0]) > 0 and all(np.array_equal(a, b) for a, b in zip(got, want))


def _entries(grid: triangle_grid.TriangleGrid) -> tuple[np.ndarray, np.ndarray]:
    """Every (triangle, bucket) pair of a grid, triangle by triangle, each triangle's buckets x-major (arrays)."""
    c_lo, c_hi = grid._c_lo, grid._c_hi
    counts = (c_hi - c_lo + 1).prod(axis=1)
    tri = np.repeat(np.arange(len(c_lo)), counts)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(counts) - counts, counts)
    width_y = (c_hi[:, 1] - c_lo[:, 1] + 1)[tri]
    along_x, along_y = np.divmod(local, width_y)
    return tri, (c_lo[tri, 0] + along_x) * grid.shape[1] + c_lo[tri, 1] + along_y


def _fine_index_by_sorting(grid: triangle_grid.TriangleGrid) -> tuple[np.ndarray, np.ndarray]:
    """The finer index in arrays: every (triangle, bucket) pair's sub-cells, stably sorted by sub-cell."""
    sub_side = triangle_grid._SUB
    tri, bucket = _entries(grid)
    boxes = grid._boxes()
    cell = grid._cell_of(bucket)
    s_lo, s_hi = grid._sub(boxes[tri, :2], cell), grid._sub(boxes[tri, 2:], cell)
    counts = (s_hi - s_lo + 1).prod(axis=1)
    entry = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(len(entry)) - np.repeat(np.cumsum(counts) - counts, counts)
    width_y = (s_hi[:, 1] - s_lo[:, 1] + 1)[entry]
    sub = (s_lo[entry, 0] + local // width_y) * sub_side + s_lo[entry, 1] + local % width_y
    key = bucket[entry] * sub_side**2 + sub
    members = tri[entry[np.argsort(key, kind="stable")]]
    return np.concatenate([[0], np.cumsum(np.bincount(key, minlength=len(grid.start) * sub_side**2))]), members


def test_a_grid_buckets_its_triangles_as_by_the_general_sort(shapes):
    """The members of each bucket (a compiled counting sort) are those of a stable sort on 64-bit bucket indices
    of every (triangle, bucket) pair, and so are the members of each sub-cell of the finer index, for the items'
    meshes, moved ones at random poses and random triangles (degenerate ones too)."""
    moved = [triangles_and_hard_points(shapes, 900 + seed)[0] for seed in range(4)]
    rng = np.random.default_rng(77)
    scattered = [rng.uniform(-1.0, 1.0, (n, 3, 3)) * rng.uniform(0.0, 1.0, (n, 1, 1)) for n in (1, 5, 40)]
    flat = np.zeros((3, 3, 3))
    flat[1, 1, 0] = 1e-3  # a sliver: its box spans every sub-cell
    for triangles in [np.asarray(shape.mesh.triangles) for shape in shapes] + moved + scattered + [flat]:
        grid = triangle_grid.TriangleGrid(triangles)
        tri, bucket = _entries(grid)
        assert int(bucket.max()) < 1 << 16
        assert np.array_equal(grid.members, tri[np.argsort(bucket.astype(np.int64), kind="stable")])
        assert np.array_equal(np.diff(grid.start), np.bincount(bucket, minlength=len(grid.start) - 1))
        start, members = grid._fine_index()
        want_start, want_members = _fine_index_by_sorting(grid)
        assert np.array_equal(start, want_start) and np.array_equal(members, want_members)


def test_dense_box_pairs_equal_the_reduction_along_the_coordinates():
    rng = np.random.default_rng(21)
    for n, m in ((300, 500), (3000, 80), (7, 9), (1, 1)):
        amin, bmin = rng.random((n, 3)), rng.random((m, 3))
        amax, bmax = amin + rng.random((n, 3)) * 0.2, bmin + rng.random((m, 3)) * 0.2
        amin[::5] = bmax[0]  # boxes that only touch
        step = max(1, contacts._DENSE_PAIRS // m)
        expected_a, expected_b = [], []
        for start in range(0, n, step):
            lo, hi = amin[start : start + step], amax[start : start + step]
            hit = np.all(lo[:, None, :] <= bmax[None, :, :], axis=2) & np.all(hi[:, None, :] >= bmin[None, :, :], axis=2)
            ia, ib = np.nonzero(hit)
            expected_a.append(ia + start)
            expected_b.append(ib)
        got_a, got_b = contacts._dense_box_pairs(amin, amax, bmin, bmax)
        assert np.array_equal(got_a, np.concatenate(expected_a)) and np.array_equal(got_b, np.concatenate(expected_b))
        assert len(got_a) or n * m < 100  # the larger sets meet


def _envelope_by_sorting(pairs, count: int, highest: bool):
    """The envelope as written before the compiled loop: sort the pairs by point and height, keep each first."""
    pts, tris, z = pairs
    heights, best = np.full(count, np.nan), np.full(count, -1, dtype=np.int64)
    order = np.lexsort((-z if highest else z, pts))
    pts, z, tris = pts[order], z[order], tris[order]
    first = np.ones(len(pts), dtype=bool)
    first[1:] = pts[1:] != pts[:-1]
    heights[pts[first]], best[pts[first]] = z[first], tris[first]
    return heights, best


@pytest.mark.parametrize("seed", range(4))
def test_the_envelope_equals_sorting_every_pair_bit_for_bit(shapes, seed):
    """Each point's highest (lowest) height and its triangle, first of equal ones, are those of sorting the
    row-by-row pairs, through the whole buckets and then the split ones; ties included (a doubled layer)."""
    triangles, points = triangles_and_hard_points(shapes, 700 + seed)
    doubled = np.concatenate([triangles, triangles[::3]])  # the same heights twice: the first pair must win
    for tris in (triangles, doubled):
        for highest in (True, False):
            grid = triangle_grid.TriangleGrid(tris)
            for fine in (False, True):
                got = grid.envelope(points, 1e-9, highest)
                want = _envelope_by_sorting(_covering_as_before(grid, points, 1e-9, fine), len(points), highest)
                assert np.isfinite(got[0]).any()
                assert np.array_equal(got[0], want[0], equal_nan=True) and np.array_equal(got[1], want[1])


def test_the_envelope_of_a_point_off_every_triangle_is_empty():
    tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]])
    heights, best = triangle_grid.TriangleGrid(tri).envelope(np.array([[0.9, 0.9], [5.0, 5.0]]), 0.0, True)
    assert np.isnan(heights).all() and best.tolist() == [-1, -1]
    heights, best = triangle_grid.TriangleGrid(tri[:0]).envelope(np.array([[0.1, 0.1]]), 0.0, False)
    assert np.isnan(heights).all() and best.tolist() == [-1]


@pytest.mark.parametrize("seed", range(4))
def test_sweeps_asked_with_their_near_triangles_answer_as_the_whole_hierarchy(shapes, seed):
    """A load asked about once or twice is swept with a hierarchy of its walls' triangles near the obstacle only
    (``OffsetShape.model_near``); every answer is the whole hierarchy's, crossing or not."""
    rng = np.random.default_rng(700 + seed)
    answers = []
    for _ in range(12):
        item, *others = random_bodies(shapes, rng, count=4)
        lift = np.array([0.0, 0.0, rng.uniform(0.0, 0.08)])
        item = PlacedBody(item.id, item.mesh.copy().apply_translation(lift), item.mass, item.com + lift,
                          item.local_mesh, np.vstack([np.c_[item.transform[:3, :3], item.transform[:3, 3] + lift],
                                                      [0.0, 0.0, 0.0, 1.0]]))
        offset._SHAPES.clear()
        load = offset.placed_offset(item, 0.0002, loading.sweep_walls)
        obstacles = [offset.placed_offset(o, 0.0002) for o in others]
        asked = (obstacles * offset.WHOLE_AFTER)[: offset.WHOLE_AFTER]
        near = [load.collides(o) for o in asked]
        assert "model" not in load.shape.__dict__  # answered from near triangles only
        whole = [fcl.collide(load.fcl(), o.fcl(), fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                 for o in obstacles]
        assert near == (whole * offset.WHOLE_AFTER)[: offset.WHOLE_AFTER]
        assert [load.collides(o) for o in obstacles] == whole  # the whole hierarchy from now on
        answers.extend(whole)
    assert any(answers) and not all(answers)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 60), st.integers(0, 60), st.floats(0.001, 0.3))
def test_the_near_boxes_keep_every_box_that_meets_another(seed, count, others, size):
    """The grid's near test keeps every box that comes within the slack of one of the other boxes."""
    from anyorder.oracle.offset_kernel import GRID_CELLS, boxes_near

    rng = np.random.default_rng(seed)
    def boxes(n):
        low = rng.uniform(0.0, 1.0, (n, 3))
        return low, low + rng.uniform(0.0, size, (n, 3))
    low, high = boxes(count)
    other_low, other_high = boxes(others)
    slack = 1e-6
    kept = boxes_near(low, high, other_low, other_high, slack, GRID_CELLS)
    meets = np.array([np.any(np.all(low[k] <= other_high + slack, axis=1) & np.all(high[k] >= other_low - slack,
                                                                                      axis=1)) for k in range(count)],
                     dtype=bool)
    assert kept.shape == (count,) and np.all(kept[meets])


def test_the_near_boxes_leave_out_the_far_ones():
    """500 small boxes spread over a metre, five others: the near test keeps those within a cell or so of the
    five, a few of the 500, and every one that meets them."""
    from anyorder.oracle.offset_kernel import GRID_CELLS, boxes_near

    rng = np.random.default_rng(3)
    low = rng.uniform(0.0, 1.0, (500, 3))
    high = low + 0.005
    other_low = rng.uniform(0.0, 1.0, (5, 3))
    other_low[0] = low[17] + 0.002  # one of the five meets box 17
    other_high = other_low + 0.01
    kept = boxes_near(low, high, other_low, other_high, 1e-6, GRID_CELLS)
    assert kept[17] and kept.sum() < 50
