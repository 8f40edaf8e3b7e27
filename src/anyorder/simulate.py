"""Replay a plan in an independent physics engine (pybullet): does every item stay where it was put?

Items are placed one at a time, in packing order, at their planned poses in a
pybullet world (Bullet's own contact model and solver; nothing of the
planner's equilibrium code is used): the container is a fixed floor and four
fixed walls, each item is a dynamic body with its own mass and inertia tensor,
released at rest, and the world is stepped for ``settle`` seconds after each
placement (1 ms steps).  At the end every item's pose is compared with its
planned pose: the displacement of its centre of mass and the angle of the
rotation between the two.  An item *moved* if either exceeds the tolerance
(default 1 cm or 10 degrees).

**Friction.**  Bullet multiplies the friction coefficients of two touching
bodies, so every body gets ``sqrt(mu)``: each contact then has friction ``mu``
(0.5 by default, as in the planner's model).  No rolling or spinning friction,
no restitution.

**Collision shapes** (:func:`collision_parts`).  Bullet collides convex
shapes.  An item whose solid lies within ``HULL_ACCURACY`` (1 mm) of its convex
hull gets the hull (every hull vertex is a mesh vertex, so the hull never
leaves the solid's extent).  Any other item gets convex parts from splitting
its bounding box: each part is the hull of the solid's surface inside one box
(the surface clipped to the box exactly: its vertices there, where its edges
cross the box's faces and where the box's edges pass through its triangles),
so the parts together hold the whole surface; a box whose part pokes out of
the solid by more than the accuracy is halved across its longest side, down to
boxes of ``_MIN_BOX`` (2 mm).  A part is kept only after a check at 1 mm
sample spacing (the split decision samples every 3 mm, a cheaper pre-test).
:func:`shape_deviation` measures both ways how far parts and solid differ.
Parts are computed once per mesh and cached on disk.  (A volumetric
decomposition was measured and not taken: CoACD had not finished a foam brick
at 1 mm after two minutes on both cores; pybullet's V-HACD works on voxels, so
its parts lie within a voxel of the surface, not on it.)  Collision
margins are set to zero, so a body rests on its surface, not 1 mm above it.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh

from anyorder.disk_cache import cache_file, load_arrays, save_arrays
from anyorder.errors import InputError
from anyorder.limits import check_unique_positive
from anyorder.model import Container
from anyorder.replay_defaults import (DEFAULT_ANGLE_TOLERANCE, DEFAULT_DISTANCE_TOLERANCE, DEFAULT_SETTLE,
                                      DEFAULT_TIME_STEP)

HULL_ACCURACY = 0.001
SHELL_THICKNESS = 0.001
_WALL = 0.05  # thickness of the fixed floor and wall slabs, metres
_PART_SAMPLES = 3000  # at most, per part
_SAMPLE_SPACING = 0.003  # metres between samples of a part when deciding to split it
_CHECK_SPACING = 0.001  # ... and when keeping it (or the hull)
_CHECK_SAMPLES = 20000
_MIN_BOX = 0.002  # metres: boxes are not split below this
_FLAT_THICKNESS = 0.0005  # metres, behind a flat piece of surface


@dataclass(frozen=True)
class Placement:
    """One item to put into the world.

    Attributes
    ----------
    item : str
    vertices, faces : arrays
        The item's closed solid in its local frame (metres).
    mass : float
        Kilograms.
    pose : (4, 4) float
        Local frame -> container frame, where the planner put it.
    """

    item: str
    vertices: np.ndarray
    faces: np.ndarray
    mass: float
    pose: np.ndarray


@dataclass(frozen=True)
class ItemMotion:
    """How far one item ended from its planned pose.

    Attributes
    ----------
    item : str
    displacement : float
        Metres, between the planned and the final centre of mass.
    rotation_degrees : float
        Angle of the rotation from the planned to the final orientation.
    moved : bool
        Beyond the tolerance.
    moved_at : str or None
        The item whose placement (and settling) first took this one beyond the
        tolerance: itself, or an item placed later (follow-on motion).
    shape : str
        ``"hull"`` or ``"parts"`` (the collision shape used, see the module docstring).
    overlap : float
        Metres: how deep its collision shape overlapped the container or the
        items already placed when it was put at its pose (before settling);
        Bullet pushes a deep overlap apart with a large impulse.
    """

    item: str
    displacement: float
    rotation_degrees: float
    moved: bool
    moved_at: str | None
    shape: str
    overlap: float = 0.0

    def to_json(self) -> dict:
        return {
            "item": self.item,
            "displacement": round(self.displacement, 6),
            "rotation_degrees": round(self.rotation_degrees, 4),
            "moved": self.moved,
            "moved_at": self.moved_at,
            "shape": self.shape,
            "overlap": round(self.overlap, 6),
        }


@dataclass(frozen=True)
class Replay:
    """The outcome of one replay: one :class:`ItemMotion` per item, in placement order."""

    motions: tuple[ItemMotion, ...]
    settings: dict = field(default_factory=dict)

    @property
    def moved(self) -> list[ItemMotion]:
        return [m for m in self.motions if m.moved]

    @property
    def ok(self) -> bool:
        return not self.moved


def _outside_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Metres each point lies outside the solid ``mesh`` (0 inside or on it).

    The distance to the closest point of the surface, signed by the normal of
    the triangle that point lies on (faster than a ray test; at a convex edge
    either triangle gives the same sign, at a concave one the point is inside).
    """
    closest, distance, triangle = trimesh.proximity.closest_point(mesh, points)
    side = np.einsum("ij,ij->i", points - closest, np.asarray(mesh.face_normals)[triangle])
    return np.where(side > 0, distance, 0.0)


def _surface_samples(hull: trimesh.Trimesh, spacing: float, cap: int) -> np.ndarray:
    """Points on a convex part: its vertices, its face centres and about one sample per ``spacing`` squared."""
    count = int(min(cap, max(100, hull.area / spacing**2)))
    points, _ = trimesh.sample.sample_surface(hull, count, seed=0)
    return np.vstack([points, hull.vertices, hull.triangles_center])


def _poke_out(hull: trimesh.Trimesh, mesh: trimesh.Trimesh, spacing: float, cap: int) -> float:
    """How far (metres) the surface of a convex part gets outside the solid ``mesh`` (0 where it is inside),
    sampled about every ``spacing`` metres (at most ``cap`` samples)."""
    distance = _outside_distance(mesh, _surface_samples(hull, spacing, cap))
    return float(distance.max(initial=0.0))


def shape_deviation(vertices: np.ndarray, faces: np.ndarray, parts: Sequence[np.ndarray],
                    spacing: float = 0.001) -> tuple[float, float]:
    """How far convex parts deviate from a solid, both ways: (poke-out, uncovered), metres.

    *Poke-out*: the farthest a point of some part's surface lies outside the
    solid; *uncovered*: the farthest a point of the solid's surface lies
    outside every part. Both sampled about every ``spacing`` metres.

    Examples
    --------
    >>> cup = trimesh.creation.annulus(0.03, 0.05, 0.04)
    >>> poke, uncovered = shape_deviation(cup.vertices, cup.faces, collision_parts(cup.vertices, cup.faces)[2])
    >>> poke <= HULL_ACCURACY, uncovered < 1e-6
    (True, True)
    """
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    hulls = [trimesh.convex.convex_hull(p) for p in parts]
    poke = max(_poke_out(h, mesh, spacing, _CHECK_SAMPLES) for h in hulls)
    count = int(min(50000, max(1000, mesh.area / spacing**2)))
    points = np.vstack([trimesh.sample.sample_surface(mesh, count, seed=1)[0], mesh.vertices])
    uncovered = np.full(len(points), np.inf)
    for h in hulls:
        # outside a convex part: the largest signed distance to its face planes (a lower bound of the true distance)
        planes = np.einsum("ij,kj->ik", points, h.face_normals) - np.einsum("ij,ij->i", h.triangles[:, 0], h.face_normals)
        uncovered = np.minimum(uncovered, np.maximum(planes.max(axis=1), 0.0))
    return poke, float(uncovered.max(initial=0.0))


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The twelve edges of the box ``[lo, hi]``: start points and direction vectors (full length)."""
    starts, directions = [], []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        for ca in (lo[a], hi[a]):
            for cb in (lo[b], hi[b]):
                start = lo.copy()
                start[a], start[b] = ca, cb
                direction = np.zeros(3)
                direction[axis] = hi[axis] - lo[axis]
                starts.append(start)
                directions.append(direction)
    return np.array(starts), np.array(directions)


def _edge_crossings(triangles: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Where the box's edges pass through the triangles (Moeller-Trumbore, all pairs at once)."""
    if not len(triangles):
        return np.empty((0, 3))
    starts, directions = _box_edges(lo, hi)
    a = triangles[:, 0][None]
    e1 = (triangles[:, 1] - triangles[:, 0])[None]
    e2 = (triangles[:, 2] - triangles[:, 0])[None]
    d = directions[:, None]
    h = np.cross(d, e2)
    det = np.einsum("ijk,ijk->ij", np.broadcast_to(e1, h.shape), h)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = starts[:, None] - a
    u = inv * np.einsum("ijk,ijk->ij", s, h)
    q = np.cross(s, np.broadcast_to(e1, s.shape))
    v = inv * np.einsum("ijk,ijk->ij", np.broadcast_to(d, q.shape), q)
    t = inv * np.einsum("ijk,ijk->ij", np.broadcast_to(e2, q.shape), q)
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
    edge, _ = np.nonzero(hit)
    return np.vstack([starts[edge] + t[hit][:, None] * directions[edge], _corners_on(triangles, lo, hi)])


def _corners_on(triangles: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The box's corners that lie on a triangle (where a box face lies in a flat face of the solid, the
    edges are in the triangle's plane and cross it nowhere, but the corners are corners of the clipped piece)."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    a = triangles[:, 0]
    e1, e2 = triangles[:, 1] - a, triangles[:, 2] - a
    normal = np.cross(e1, e2)
    area2 = np.einsum("ij,ij->i", normal, normal)
    keep = area2 > 1e-30
    a, e1, e2, normal, area2 = a[keep], e1[keep], e2[keep], normal[keep], area2[keep]
    rel = corners[:, None] - a[None]
    off_plane = np.abs(np.einsum("ijk,jk->ij", rel, normal)) / np.sqrt(area2)[None]
    u = np.einsum("ijk,jk->ij", np.cross(rel, e2[None]), normal) / area2[None]
    v = np.einsum("ijk,jk->ij", np.cross(e1[None], rel), normal) / area2[None]
    on = (off_plane < 1e-9) & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
    return corners[on.any(axis=1)]


def _box_points(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The solid's surface inside the box, as the corners of its pieces, and its mean outward normal.

    The corners of the pieces of the surface clipped to the box are the mesh
    vertices inside it, the points where mesh edges cross the box's faces and
    the points where the box's edges pass through triangles; their hull holds
    all of the solid's surface in the box.
    """
    vertices = np.asarray(mesh.vertices)
    inside = np.all((vertices >= lo - 1e-12) & (vertices <= hi + 1e-12), axis=1)
    found = [vertices[inside]]
    ends = vertices[mesh.edges_unique]
    for axis in range(3):
        for level in (lo[axis], hi[axis]):
            a, b = ends[:, 0, axis] - level, ends[:, 1, axis] - level
            cross = a * b < 0
            if not cross.any():
                continue
            t = (a[cross] / (a[cross] - b[cross]))[:, None]
            points = ends[cross, 0] + t * (ends[cross, 1] - ends[cross, 0])
            points[:, axis] = level
            keep = np.all((points >= lo - 1e-9) & (points <= hi + 1e-9), axis=1)
            found.append(points[keep])
    triangles = np.asarray(mesh.triangles)
    near = np.all((triangles.min(axis=1) <= hi + 1e-12) & (triangles.max(axis=1) >= lo - 1e-12), axis=1)
    found.append(_edge_crossings(triangles[near], lo, hi))
    weighted = (np.asarray(mesh.face_normals)[near] * np.asarray(mesh.area_faces)[near][:, None]).sum(axis=0)
    return np.vstack(found), weighted / max(float(np.linalg.norm(weighted)), 1e-300)


def _part_hull(points: np.ndarray, normal: np.ndarray) -> trimesh.Trimesh | None:
    """The convex part for one box: the hull of its surface points; a flat (or nearly flat) piece gets a
    ``_FLAT_THICKNESS`` slab behind it (inwards), so that no stretch of surface is lost."""
    if len(points) < 3:
        return None
    for pts in (points, np.vstack([points, points - _FLAT_THICKNESS * normal])):
        # a flat set can give a hull of zero volume, whose centre of mass trimesh divides by it: the slab is next
        with np.errstate(divide="ignore", invalid="ignore"):
            try:
                hull = trimesh.convex.convex_hull(pts)
            except Exception:  # flat or degenerate: try with the slab
                continue
            if hull.volume > 1e-12:
                return hull
    return None


def _decompose(mesh: trimesh.Trimesh) -> tuple[list[np.ndarray], float]:
    """Convex parts within ``HULL_ACCURACY`` of the solid, by splitting boxes in half (longest side first).

    Each part is the hull of the solid's surface inside one box, so the parts
    together hold the whole surface; a box whose hull pokes out of the solid
    by more than the accuracy is halved, until its longest side is below
    ``_MIN_BOX`` (where a hull cannot poke out by much more than the accuracy).
    Returns the parts and how far the worst one pokes out.
    """
    parts: list[np.ndarray] = []
    worst = 0.0
    todo = [(np.asarray(mesh.bounds[0], dtype=float), np.asarray(mesh.bounds[1], dtype=float))]
    while todo:
        lo, hi = todo.pop()
        points, normal = _box_points(mesh, lo, hi)
        hull = _part_hull(points, normal)
        if hull is None:
            continue
        poke = _poke_out(hull, mesh, _SAMPLE_SPACING, _PART_SAMPLES)
        if poke <= HULL_ACCURACY:  # a part that passes the coarse check is kept only if it passes the fine one
            poke = _poke_out(hull, mesh, _CHECK_SPACING, _CHECK_SAMPLES)
        if poke <= HULL_ACCURACY or float(np.max(hi - lo)) <= _MIN_BOX:
            parts.append(np.asarray(hull.vertices, dtype=np.float64))
            worst = max(worst, poke)
            continue
        axis = int(np.argmax(hi - lo))
        middle = 0.5 * (lo[axis] + hi[axis])
        upper_lo, lower_hi = lo.copy(), hi.copy()
        upper_lo[axis] = middle
        lower_hi[axis] = middle
        todo.extend([(lo, lower_hi), (upper_lo, hi)])
    return parts, worst


@lru_cache(maxsize=256)
def _parts_cached(vertices: bytes, faces: bytes, shape: tuple[int, int]) -> tuple[str, float, tuple[np.ndarray, ...]]:
    mesh = trimesh.Trimesh(
        np.frombuffer(vertices, dtype=np.float64).reshape(shape[0], 3),
        np.frombuffer(faces, dtype=np.int64).reshape(shape[1], 3),
        process=False,
    )
    cached = _disk_cache(vertices + faces)
    data = load_arrays(cached)
    if data is not None:
        count = int(data["count"])
        return str(data["kind"]), float(data["deviation"]), tuple(data[f"p{k}"] for k in range(count))
    hull = mesh.convex_hull
    deviation = _poke_out(hull, mesh, _CHECK_SPACING, _CHECK_SAMPLES)
    if deviation <= HULL_ACCURACY:
        kind, parts = "hull", [np.asarray(hull.vertices, dtype=np.float64)]
    else:
        parts, deviation = _decompose(mesh)
        kind = "parts"
    save_arrays(cached, kind=kind, deviation=deviation, count=len(parts), **{f"p{k}": p for k, p in enumerate(parts)})
    return kind, deviation, tuple(parts)


def _disk_cache(key: bytes) -> Path | None:
    """Where a decomposition is kept between runs (:mod:`anyorder.disk_cache`), or None."""
    settings = f"{HULL_ACCURACY}/{_MIN_BOX}/{_FLAT_THICKNESS}/{_PART_SAMPLES}/{_SAMPLE_SPACING}/{_CHECK_SPACING}/6"
    return cache_file("collision", key + settings.encode())


def collision_parts(vertices: np.ndarray, faces: np.ndarray) -> tuple[str, float, tuple[np.ndarray, ...]]:
    """The convex parts Bullet collides for a solid: its hull, or a decomposition into convex parts.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int

    Returns
    -------
    kind : str
        ``"hull"`` when the hull lies within ``HULL_ACCURACY`` of the solid, else ``"parts"``.
    deviation : float
        Metres: how far the parts' surface gets outside the solid (sampled).
    parts : tuple of (k, 3) float
        The vertices of each convex part (Bullet takes their hull).

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> kind, deviation, parts = collision_parts(box.vertices, box.faces)
    >>> kind, len(parts)
    ('hull', 1)
    >>> cup = trimesh.creation.annulus(0.03, 0.05, 0.04)
    >>> kind, deviation, parts = collision_parts(cup.vertices, cup.faces)
    >>> kind, len(parts) > 8, deviation <= 0.0011
    ('parts', True, True)
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    return _parts_cached(v.tobytes(), f.tobytes(), (len(v), len(f)))


def _principal_frame(vertices: np.ndarray, faces: np.ndarray, mass: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre of mass (local frame), principal axes (columns, a rotation) and principal moments (kg m^2)."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if not mesh.volume > 0:
        raise InputError("an item's mesh encloses no volume (is it a closed, outward-facing solid?)")
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    inertia = np.asarray(mesh.moment_inertia, dtype=np.float64) * (mass / float(mesh.mass))
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return com, axes, np.maximum(moments, 1e-12)


def _write_parts_obj(parts: Sequence[np.ndarray], path: str) -> None:
    lines: list[str] = []
    offset = 1
    for k, verts in enumerate(parts):
        lines.append(f"o part{k}")
        lines.extend(f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in verts)
        # faces only tell the loader which vertices belong together: Bullet takes the hull of each part
        n = len(verts)
        lines.extend(f"f {offset} {offset + i} {offset + i + 1}" for i in range(1, n - 1))
        offset += n
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def _quaternion(rotation: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(q) for q in Rotation.from_matrix(rotation).as_quat()]  # x, y, z, w as pybullet wants


def _rotation(quaternion: Sequence[float]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(list(quaternion)).as_matrix()


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Degrees of the rotation taking ``a`` to ``b``."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(float(np.clip(cos, -1.0, 1.0))))


class _World:
    """A pybullet world with the container, to which items are added one by one."""

    def __init__(self, container: Container, mu: float, time_step: float) -> None:
        import pybullet

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        self.time_step = time_step
        self.friction = math.sqrt(mu)  # Bullet multiplies the two bodies' coefficients
        self.p.setGravity(0.0, 0.0, -9.81, physicsClientId=self.client)
        self.p.setPhysicsEngineParameter(fixedTimeStep=time_step, numSubSteps=0, physicsClientId=self.client)
        length, width, height = container.length, container.width, container.height
        slabs = [
            ((length / 2, width / 2, -_WALL / 2), (length / 2 + _WALL, width / 2 + _WALL, _WALL / 2)),
            ((-_WALL / 2, width / 2, height / 2), (_WALL / 2, width / 2 + _WALL, height / 2)),
            ((length + _WALL / 2, width / 2, height / 2), (_WALL / 2, width / 2 + _WALL, height / 2)),
            ((length / 2, -_WALL / 2, height / 2), (length / 2 + _WALL, _WALL / 2, height / 2)),
            ((length / 2, width + _WALL / 2, height / 2), (length / 2 + _WALL, _WALL / 2, height / 2)),
        ]
        self.fixed: list[int] = []
        for centre, half in slabs:
            shape = self.p.createCollisionShape(self.p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
            body = self.p.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=self.client)
            self._surface(body)
            self.fixed.append(body)
        self.bodies: dict[str, tuple[int, np.ndarray]] = {}  # item -> (body, local frame of the body)

    def _surface(self, body: int) -> None:
        self.p.changeDynamics(
            body, -1, lateralFriction=self.friction, rollingFriction=0.0, spinningFriction=0.0,
            restitution=0.0, collisionMargin=0.0, physicsClientId=self.client,
        )

    def add(self, placement: Placement, parts: Sequence[np.ndarray], folder: str) -> None:
        com, axes, moments = _principal_frame(placement.vertices, placement.faces, placement.mass)
        frame = np.eye(4)  # body frame (principal axes at the centre of mass) in the item's local frame
        frame[:3, :3] = axes
        frame[:3, 3] = com
        local = [(np.asarray(part) - com) @ axes for part in parts]
        path = os.path.join(folder, f"{len(self.bodies)}.obj")
        _write_parts_obj(local, path)
        shape = self.p.createCollisionShape(self.p.GEOM_MESH, fileName=path, physicsClientId=self.client)
        world = np.asarray(placement.pose, dtype=np.float64) @ frame
        body = self.p.createMultiBody(
            placement.mass, shape, basePosition=world[:3, 3].tolist(), baseOrientation=_quaternion(world[:3, :3]),
            physicsClientId=self.client,
        )
        self._surface(body)
        self.p.changeDynamics(body, -1, localInertiaDiagonal=moments.tolist(), physicsClientId=self.client)
        self.bodies[placement.item] = (body, frame)

    def overlap(self, item: str) -> float:
        """Metres: the deepest overlap of ``item``'s collision shape with the container or another item, as placed."""
        body = self.bodies[item][0]
        deepest = 0.0
        for other in self.fixed + [b for v, (b, _) in self.bodies.items() if v != item]:
            for point in self.p.getClosestPoints(body, other, 0.0, physicsClientId=self.client):
                deepest = max(deepest, -float(point[8]))
        return deepest

    def settle(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.time_step))):
            self.p.stepSimulation(physicsClientId=self.client)

    def pose(self, item: str) -> np.ndarray:
        body, frame = self.bodies[item]
        position, orientation = self.p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        world = np.eye(4)
        world[:3, :3] = _rotation(orientation)
        world[:3, 3] = position
        return world @ np.linalg.inv(frame)

    def deviation(self, item: str, planned: np.ndarray) -> tuple[float, float]:
        """Metres the centre of mass moved and degrees the item turned, from ``planned`` to now."""
        com = self.bodies[item][1][:, 3]
        final = self.pose(item)
        distance = float(np.linalg.norm((final @ com)[:3] - (planned @ com)[:3]))
        return distance, _angle_between(planned[:3, :3], final[:3, :3])

    def close(self) -> None:
        self.p.disconnect(physicsClientId=self.client)


def simulate_placements(
    placements: Sequence[Placement],
    container: Container,
    *,
    mu: float = 0.5,
    time_step: float = DEFAULT_TIME_STEP,
    settle: float = DEFAULT_SETTLE,
    distance_tolerance: float = DEFAULT_DISTANCE_TOLERANCE,
    angle_tolerance: float = DEFAULT_ANGLE_TOLERANCE,
) -> Replay:
    """Place the items one at a time in pybullet, settle after each, and measure how far each ended up.

    Parameters
    ----------
    placements : sequence of Placement
        In packing order.
    container : Container
        Floor at ``z = 0``, walls at ``x = 0, length`` and ``y = 0, width``, up to ``height``.
    mu : float
        Friction coefficient of every contact.
    time_step, settle : float
        Seconds per step, seconds of settling after each placement.
    distance_tolerance, angle_tolerance : float
        Metres and degrees: an item beyond either has moved.

    Returns
    -------
    Replay

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> pose = np.eye(4); pose[:3, 3] = (0.1, 0.1, 0.05)
    >>> lifted = pose.copy(); lifted[2, 3] += 0.1 + 0.03
    >>> replay = simulate_placements([Placement("low", box.vertices, box.faces, 1.0, pose),
    ...                               Placement("high", box.vertices, box.faces, 1.0, lifted)],
    ...                              Container("C", 0.3, 0.3, 0.3), settle=0.5)
    >>> [(m.item, m.moved) for m in replay.motions]
    [('low', False), ('high', True)]
    """
    if not mu >= 0:
        raise InputError(f"the friction coefficient must be non-negative, got {mu!r}")
    if not (time_step > 0 and settle >= 0):
        raise InputError("the time step must be positive and the settling time non-negative")
    check_unique_positive(((pl.item, pl.mass) for pl in placements), "item {id!r} is placed twice",
                          "item {id!r} has mass {mass!r}, not a positive number")
    world = _World(container, mu, time_step)
    first_moved: dict[str, str] = {}
    planned = {pl.item: np.asarray(pl.pose, dtype=np.float64) for pl in placements}
    kinds: dict[str, str] = {}
    overlaps: dict[str, float] = {}
    try:
        with tempfile.TemporaryDirectory(prefix="anyorder-simulate-") as folder:
            for pl in placements:
                kind, _, parts = collision_parts(pl.vertices, pl.faces)
                kinds[pl.item] = kind
                world.add(pl, parts, folder)
                overlaps[pl.item] = world.overlap(pl.item)
                world.settle(settle)
                for done in world.bodies:
                    if done not in first_moved:
                        distance, angle = world.deviation(done, planned[done])
                        if distance > distance_tolerance or angle > angle_tolerance:
                            first_moved[done] = pl.item
        motions = []
        for pl in placements:
            distance, angle = world.deviation(pl.item, planned[pl.item])
            moved = distance > distance_tolerance or angle > angle_tolerance or pl.item in first_moved
            at = first_moved.get(pl.item, pl.item if moved else None)
            motions.append(ItemMotion(pl.item, distance, angle, moved, at, kinds[pl.item], overlaps[pl.item]))
    finally:
        world.close()
    settings = {
        "engine": _engine_name(), "mu": mu, "time_step": time_step, "settle": settle,
        "distance_tolerance": distance_tolerance, "angle_tolerance": angle_tolerance,
    }
    return Replay(tuple(motions), settings)


def certificate_replays(data: Mapping, base_dir=None, order: Sequence[str] | None = None,
                        ) -> tuple[Container, list[tuple[dict, list[Placement]]], float]:
    """The replays of a loaded certificate: every plan in its own packing order, or the placements for one arrival order.

    Parameters
    ----------
    data : dict
        A certificate (``anyorder-certificate/1``) with geometry.
    base_dir : path, optional
        Where its mesh files live.
    order : sequence of str, optional
        An arrival order: the placements ``anyorder pack`` gives for it (NDOP:
        the plan that handles it, items in the packing order it gives; QOP:
        one arrival after another).

    Returns
    -------
    container : Container
    replays : list of (label, placements)
        ``label`` has ``"plan"`` (NDOP) and ``"order"`` (the packing order).
    mu : float
        The certificate's friction coefficient.

    Raises
    ------
    InputError
        An abstract certificate (no geometry), an order that is not a
        permutation of its items, or one the certificate does not handle.
    """
    from anyorder.packing import CertificateRunner
    from anyorder.policy import PolicyBroken
    from anyorder.proofs.certificate import decode_mesh

    if not data.get("geometry"):
        raise InputError("the certificate's plans come from an abstract oracle: there is no geometry to simulate")
    runner = CertificateRunner(data)
    solids = {}
    for entry in data["items"]:
        vertices, faces = decode_mesh(entry["mesh"], base_dir)
        solids[str(entry["id"])] = (vertices, faces, float(entry["mass"]))

    def placements(steps) -> list[Placement]:
        return [Placement(v, *solids[v], np.asarray(pose.matrix(), dtype=np.float64)) for v, pose in steps]

    if order is None:
        replays = [({"plan": k, "order": list(plan.order)}, placements((v, plan.poses[v]) for v in plan.order))
                   for k, plan in enumerate(runner.plans)]
        return runner.container, replays, runner.friction
    order = [str(v) for v in order]
    try:
        if runner.kind == "ndop":
            index, actions = runner.schedule(order)
            label: dict = {"plan": index}
        else:
            runner.check_order(order)
            packer = runner.packer()
            actions = [a for v in order for a in packer.arrive(v)]
            label = {}
    except PolicyBroken as exc:
        raise InputError(f"the certificate does not handle this order: {exc}") from None
    steps = [(a.item, a.pose) for a in actions if a.kind == "place"]
    label.update(arrival=order, order=[v for v, _ in steps])
    return runner.container, [(label, placements(steps))], runner.friction


def _engine_name() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"pybullet {version('pybullet')}"
    except PackageNotFoundError:  # pragma: no cover - installed as a dependency
        return "pybullet"


def replay_to_json(replay: Replay, label: Mapping[str, object] | None = None) -> dict:
    """A replay as a JSON object: its label, the settings, each item's motion and the count moved.

    Examples
    --------
    >>> replay_to_json(Replay((ItemMotion("a", 0.001, 0.5, False, None, "hull"),), {}))["moved"]
    0
    """
    return {
        **dict(label or {}),
        "placed": len(replay.motions),
        "moved": len(replay.moved),
        "items": [m.to_json() for m in replay.motions],
        "settings": dict(replay.settings),
    }
