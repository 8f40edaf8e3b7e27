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
leaves the solid's extent; the test measures how far the hull's surface lies
from the mesh).  Any other item gets an exact convex decomposition of its
surface: every triangle of the solid, thickened ``SHELL_THICKNESS`` (1 mm)
inwards along its normal, is a convex triangular prism, and the body is the
compound of these prisms.  The compound's outer surface *is* the solid's
surface, so contacts happen where the solid's do; only where the solid is
thinner than the shell do prisms poke out of the other side, by less than the
shell thickness.  (A volumetric decomposition such as CoACD or V-HACD would
give fewer parts, but takes minutes per scan at 1 mm accuracy.)  Collision
margins are set to zero, so a body rests on its surface, not 1 mm above it.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import trimesh

from anyorder.errors import InputError
from anyorder.limits import check_unique_positive
from anyorder.model import Container

HULL_ACCURACY = 0.001
SHELL_THICKNESS = 0.001
DEFAULT_DISTANCE_TOLERANCE = 0.01
DEFAULT_ANGLE_TOLERANCE = 10.0
DEFAULT_TIME_STEP = 0.001
DEFAULT_SETTLE = 1.5
_WALL = 0.05  # thickness of the fixed floor and wall slabs, metres
_HULL_SAMPLES = 2000
_PART_SAMPLES = 300
_MAX_DEPTH = 8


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
        ``"hull"`` or ``"shell"`` (the collision shape used, see the module docstring).
    """

    item: str
    displacement: float
    rotation_degrees: float
    moved: bool
    moved_at: str | None
    shape: str

    def to_json(self) -> dict:
        return {
            "item": self.item,
            "displacement": round(self.displacement, 6),
            "rotation_degrees": round(self.rotation_degrees, 4),
            "moved": self.moved,
            "moved_at": self.moved_at,
            "shape": self.shape,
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


def _poke_out(hull: trimesh.Trimesh, mesh: trimesh.Trimesh, samples: int) -> float:
    """How far (metres) the surface of a convex part gets outside the solid ``mesh`` (0 where it is inside)."""
    points, _ = trimesh.sample.sample_surface(hull, samples, seed=0)
    points = np.vstack([points, hull.triangles_center])
    inside = trimesh.proximity.signed_distance(mesh, points)  # positive inside
    return float(max(0.0, -float(inside.min())))


def _box_points(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The solid's surface points in the box: its vertices there and where its edges cross the box's faces."""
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
    return np.vstack(found)


def _decompose(mesh: trimesh.Trimesh) -> tuple[list[np.ndarray], float]:
    """Convex parts within ``HULL_ACCURACY`` of the solid, by splitting boxes in half (longest side first).

    Each part is the hull of the solid's surface points inside one box, so the
    parts together cover the solid; a box whose hull pokes out of the solid by
    more than the accuracy is halved, down to ``_MAX_DEPTH`` levels.  Returns
    the parts and how far the worst one pokes out.
    """
    parts: list[np.ndarray] = []
    worst = 0.0
    todo = [(np.asarray(mesh.bounds[0], dtype=float), np.asarray(mesh.bounds[1], dtype=float), 0)]
    while todo:
        lo, hi, depth = todo.pop()
        points = _box_points(mesh, lo, hi)
        if len(points) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(points)
        except Exception:  # flat or degenerate: nothing of volume here
            continue
        if not hull.volume > 1e-12:
            continue
        poke = _poke_out(hull, mesh, _PART_SAMPLES)
        if poke <= HULL_ACCURACY or depth >= _MAX_DEPTH:
            parts.append(np.asarray(hull.vertices, dtype=np.float64))
            worst = max(worst, poke)
            continue
        axis = int(np.argmax(hi - lo))
        middle = 0.5 * (lo[axis] + hi[axis])
        upper_lo, lower_hi = lo.copy(), hi.copy()
        upper_lo[axis] = middle
        lower_hi[axis] = middle
        todo.extend([(lo, lower_hi, depth + 1), (upper_lo, hi, depth + 1)])
    return parts, worst


@lru_cache(maxsize=256)
def _parts_cached(vertices: bytes, faces: bytes, shape: tuple[int, int]) -> tuple[str, float, tuple[np.ndarray, ...]]:
    mesh = trimesh.Trimesh(
        np.frombuffer(vertices, dtype=np.float64).reshape(shape[0], 3),
        np.frombuffer(faces, dtype=np.int64).reshape(shape[1], 3),
        process=False,
    )
    cached = _disk_cache(vertices + faces)
    if cached is not None and cached.exists():
        with np.load(cached) as data:
            count = int(data["count"])
            return str(data["kind"]), float(data["deviation"]), tuple(data[f"p{k}"] for k in range(count))
    hull = mesh.convex_hull
    deviation = _poke_out(hull, mesh, _HULL_SAMPLES)
    if deviation <= HULL_ACCURACY:
        kind, parts = "hull", [np.asarray(hull.vertices, dtype=np.float64)]
    else:
        parts, deviation = _decompose(mesh)
        kind = "parts"
    if cached is not None:
        try:
            cached.parent.mkdir(parents=True, exist_ok=True)
            arrays = {f"p{k}": p for k, p in enumerate(parts)}
            np.savez(cached, kind=kind, deviation=deviation, count=len(parts), **arrays)
        except OSError:  # a read-only cache only costs time
            pass
    return kind, deviation, tuple(parts)


def _disk_cache(key: bytes):
    """Where a decomposition is kept between runs (``$ANYORDER_CACHE`` or ``~/.cache/anyorder``), or None."""
    import hashlib
    from pathlib import Path

    root = os.environ.get("ANYORDER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "anyorder")
    if root.lower() == "none":
        return None
    digest = hashlib.sha256(key + f"{HULL_ACCURACY}/{_MAX_DEPTH}/{_PART_SAMPLES}/1".encode()).hexdigest()
    return Path(root) / "collision" / f"{digest}.npz"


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
    >>> cup = trimesh.creation.annulus(0.03, 0.05, 0.1)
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
        for centre, half in slabs:
            shape = self.p.createCollisionShape(self.p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
            body = self.p.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=self.client)
            self._surface(body)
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
    try:
        with tempfile.TemporaryDirectory(prefix="anyorder-simulate-") as folder:
            for pl in placements:
                kind, _, parts = collision_parts(pl.vertices, pl.faces)
                kinds[pl.item] = kind
                world.add(pl, parts, folder)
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
            motions.append(ItemMotion(pl.item, distance, angle, moved, at, kinds[pl.item]))
    finally:
        world.close()
    settings = {
        "engine": _engine_name(), "mu": mu, "time_step": time_step, "settle": settle,
        "distance_tolerance": distance_tolerance, "angle_tolerance": angle_tolerance,
    }
    return Replay(tuple(motions), settings)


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
