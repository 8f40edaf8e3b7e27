"""Collision queries between item meshes, keyed by name, with a meaningful depth.

``python-fcl`` finds whether two triangle surfaces intersect and how far apart
they are, but the penetration depth it reports for a pair of triangle meshes is
per triangle pair and not the depth of the overlap (two boxes touching face to
face report the box size).  So depth is measured here directly: surface points
of each mesh that lie in the other (sampled densely within the overlap of the
two bounding boxes, vertices included) and their distance to the other's
surface; the largest such distance is the depth.  Touching within the
tolerance is allowed.

fcl's bounding-volume hierarchy of a mesh is built once (:func:`fcl_object`):
per item shape in its own frame, moved by the body's transform, or per mesh
object for meshes given alone (walls, grippers).

The container's floor and walls are thick boxes named ``"floor"``, ``"wall
x-"``, ``"wall x+"``, ``"wall y-"`` and ``"wall y+"``, rising to the rim.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

import fcl
import numpy as np
import trimesh

from anyorder.errors import InputError
from anyorder.model import Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.geometry import contains_points
from anyorder.oracle.offset import PlacedOffset, offsets_meet, placed_offset, planner_offset
from anyorder.oracle.triangle_grid import column_extremes, corner_extremes

DEFAULT_TOLERANCE = 0.0005
WALL_THICKNESS = 0.05
WALL_NAMES = ("floor", "wall x-", "wall x+", "wall y-", "wall y+")
_SAMPLE_BUDGET = 2000
_ROUNDING = 1e-9
_MODEL_CACHE_SIZE = 512
_MODELS: OrderedDict[tuple[int, int], tuple[trimesh.Trimesh, fcl.BVHModel]] = OrderedDict()


@lru_cache(maxsize=64)
def _walls(container: Container, thickness: float) -> tuple[tuple[str, trimesh.Trimesh], ...]:
    return tuple(container_walls(container, thickness).items())


def cached_walls(container: Container, thickness: float = WALL_THICKNESS) -> tuple[tuple[str, trimesh.Trimesh], ...]:
    """``(name, mesh)`` pairs of :func:`container_walls`, built once per container; do not modify the meshes.

    Examples
    --------
    >>> [name for name, _ in cached_walls(Container("c", 0.3, 0.2, 0.1))][:2]
    ['floor', 'wall x-']
    """
    return _walls(container, float(thickness))


def container_walls(container: Container, thickness: float = WALL_THICKNESS) -> dict[str, trimesh.Trimesh]:
    """The floor and the four walls of an open-top container as closed boxes.

    The floor is ``[-t, L+t] x [-t, W+t] x [-t, 0]``; each wall stands on it up
    to the rim ``z = H``, outside the inner space ``[0, L] x [0, W] x [0, H]``.

    Examples
    --------
    >>> walls = container_walls(Container("c", 0.3, 0.2, 0.1))
    >>> list(walls)
    ['floor', 'wall x-', 'wall x+', 'wall y-', 'wall y+']
    >>> walls["wall x+"].bounds.round(6).tolist()
    [[0.3, -0.05, -0.05], [0.35, 0.25, 0.1]]
    """
    L, W, H, t = container.length, container.width, container.height, thickness
    boxes = {
        "floor": ((-t, -t, -t), (L + t, W + t, 0.0)),
        "wall x-": ((-t, -t, -t), (0.0, W + t, H)),
        "wall x+": ((L, -t, -t), (L + t, W + t, H)),
        "wall y-": ((-t, -t, -t), (L + t, 0.0, H)),
        "wall y+": ((-t, W, -t), (L + t, W + t, H)),
    }
    return {name: trimesh.creation.box(bounds=np.array(b, dtype=float)) for name, b in boxes.items()}


def contained(mesh: trimesh.Trimesh, container: Container, tolerance: float = DEFAULT_TOLERANCE) -> bool:
    """True iff every vertex lies in the inner space ``[0, L] x [0, W] x [0, H]`` within ``tolerance``
    (less a nanometre: the certificate checker's bound is ``tolerance`` on the same vertices, which it computes
    from the same pose up to rounding).

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> contained(box, Container("c", 0.1, 0.2, 0.2)), contained(box, Container("c", 0.09, 0.2, 0.2))
    (True, False)
    """
    lo, hi = column_extremes(np.asarray(mesh.vertices))
    top = np.array([container.length, container.width, container.height])
    bound = tolerance - _ROUNDING
    return bool(np.all(lo >= -bound) and np.all(hi <= top + bound))


def _bvh_model(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    """fcl's hierarchy of a mesh, built once per mesh object and data (a mesh changed in place is rebuilt)."""
    key = (id(mesh), hash(mesh))
    cached = _MODELS.get(key)
    if cached is None or cached[0] is not mesh:
        model = fcl.BVHModel()
        model.beginModel(len(mesh.vertices), len(mesh.faces))
        model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
        model.endModel()
        cached = (mesh, model)  # holding the mesh keeps its id from being reused while cached
        _MODELS[key] = cached
        while len(_MODELS) > _MODEL_CACHE_SIZE:
            _MODELS.popitem(last=False)
    _MODELS.move_to_end(key)
    return cached[1]


def fcl_object(body_or_mesh: PlacedBody | trimesh.Trimesh) -> fcl.CollisionObject:
    """An fcl object for a placed body (its shape's hierarchy, moved) or a mesh (its own, in place).

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> moved = box.copy()
    >>> moved.apply_translation((1.0, 0.0, 0.0))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> body = PlacedBody("b", moved, 1.0, np.array([1.0, 0.0, 0.0]), box, trimesh.transformations.translation_matrix((1, 0, 0)))
    >>> request = fcl.DistanceRequest()
    >>> round(fcl.distance(fcl_object(body), fcl_object(box), request, fcl.DistanceResult()), 6)
    0.9
    """
    if isinstance(body_or_mesh, PlacedBody):
        if body_or_mesh.local_mesh is not None and body_or_mesh.transform is not None:
            matrix = np.asarray(body_or_mesh.transform, dtype=float)
            return fcl.CollisionObject(_bvh_model(body_or_mesh.local_mesh), fcl.Transform(matrix[:3, :3], matrix[:3, 3]))
        body_or_mesh = body_or_mesh.mesh
    return fcl.CollisionObject(_bvh_model(body_or_mesh), fcl.Transform())


def _mesh_of(body_or_mesh: PlacedBody | trimesh.Trimesh) -> trimesh.Trimesh:
    return body_or_mesh.mesh if isinstance(body_or_mesh, PlacedBody) else body_or_mesh


def _surface_points(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, budget: int) -> np.ndarray:
    """Vertices and subdivided face points of ``mesh`` inside the box ``[lo, hi]``."""
    triangles = np.asarray(mesh.triangles)
    t_lo, t_hi = corner_extremes(triangles)
    near = np.all(t_hi >= lo, axis=1) & np.all(t_lo <= hi, axis=1)
    if not np.any(near):
        return np.empty((0, 3))
    tris = triangles[near]
    area = float(np.sum(np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)) / 2)
    # Fine enough for the budget, and at least four points across a small overlap.
    spacing = max(min(np.sqrt(2 * area / budget), float(np.sort(hi - lo)[1]) / 4), 1e-4)
    # Barycentric lattice per triangle, density chosen from its longest edge.
    edges = np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2).max(axis=1)
    steps = np.clip(np.ceil(edges / spacing).astype(int), 1, 64)
    points = [tris.reshape(-1, 3)]
    for n in np.unique(steps):
        if n == 1:
            continue
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        mask = i + j <= n
        u = (i[mask] / n)[None, :, None]
        v = (j[mask] / n)[None, :, None]
        group = tris[steps == n]
        a, b, c = group[:, 0:1], group[:, 1:2], group[:, 2:3]
        points.append((a + u * (b - a) + v * (c - a)).reshape(-1, 3))
    pts = np.concatenate(points)
    pts = pts[np.all(pts >= lo - 1e-12, axis=1) & np.all(pts <= hi + 1e-12, axis=1)]
    # One point per spacing-sized cell bounds the count on dense scans.
    cells = np.floor((pts - lo) / spacing).astype(np.int64)
    cells -= cells.min(axis=0, initial=0)
    dims = cells.max(axis=0, initial=0) + 1
    _, first = np.unique((cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2], return_index=True)
    return pts[np.sort(first)]


def _surface_distance(points: np.ndarray, target: fcl.CollisionObject) -> np.ndarray:
    """Unsigned distance from each point to a mesh's surface (fcl, point as a zero sphere)."""
    probe = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())
    request = fcl.DistanceRequest()
    out = np.empty(len(points))
    for k, point in enumerate(points):
        probe.setTranslation(point)
        out[k] = fcl.distance(probe, target, request, fcl.DistanceResult())
    return np.maximum(out, 0.0)


def _inside_depths(points: np.ndarray, mesh: trimesh.Trimesh, target: fcl.CollisionObject) -> np.ndarray:
    """Distance to the surface of each point inside ``mesh``; 0 for points outside."""
    depth = np.zeros(len(points))
    inside = contains_points(mesh, points)
    if np.any(inside):
        depth[inside] = _surface_distance(points[inside], target)
    return depth


def _interior_points(lo: np.ndarray, hi: np.ndarray, per_axis: int = 7) -> np.ndarray:
    axes = [np.linspace(a, b, per_axis + 2)[1:-1] for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def penetration_depth(
    a: trimesh.Trimesh,
    b: trimesh.Trimesh,
    tolerance: float = DEFAULT_TOLERANCE,
    budget: int = _SAMPLE_BUDGET,
    fcl_objects: dict[int, fcl.CollisionObject] | None = None,
) -> float:
    """How deep two closed meshes interpenetrate (0 when apart or touching).

    The larger of two lower bounds of the translation needed to separate them:
    the deepest surface point of either mesh inside the other (its distance to
    the other's surface), and twice the radius of the largest ball found inside
    both (this one catches coinciding surfaces, such as two copies of one item
    at one pose).  Both are sampled: surface points at a spacing set by
    ``budget``, ball centres on a grid over the overlap of the bounding boxes.
    Once a depth above ``tolerance`` is found the search stops, so a returned
    value above ``tolerance`` may be below the true maximum.  Inside tests are
    vertical ray parity (:func:`~anyorder.oracle.geometry.contains_points`),
    distances come from fcl; ``fcl_objects`` (``id(mesh) -> object``) reuses
    fcl models already built.

    Examples
    --------
    >>> a = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> b = trimesh.creation.box(bounds=[[0.09, 0, 0], [0.19, 0.1, 0.1]])
    >>> round(penetration_depth(a, b, tolerance=1.0), 6)
    0.01
    >>> round(penetration_depth(a, a.copy(), tolerance=1.0), 3)
    0.1
    """
    lo = np.maximum(a.bounds[0], b.bounds[0])
    hi = np.minimum(a.bounds[1], b.bounds[1])
    if np.any(hi < lo):
        return 0.0
    objects = {id(a): fcl_object(a), id(b): fcl_object(b)} if fcl_objects is None else fcl_objects
    obj_a, obj_b = objects[id(a)], objects[id(b)]
    depth = 0.0
    for inner, outer, outer_obj in ((a, b, obj_b), (b, a, obj_a)):
        points = _surface_points(inner, lo, hi, budget)
        depth = max(depth, float(_inside_depths(points, outer, outer_obj).max(initial=0.0)))
        if depth > tolerance:
            return depth
    if np.all(hi - lo > 1e-9):
        centres = _interior_points(lo, hi)
        inside = contains_points(a, centres) & contains_points(b, centres)
        if np.any(inside):
            centres = centres[inside]
            radius = np.minimum(_surface_distance(centres, obj_a), _surface_distance(centres, obj_b))
            depth = max(depth, 2 * float(radius.max()))
    return depth


@dataclass
class _Entry:
    mesh: trimesh.Trimesh
    obj: fcl.CollisionObject
    source: PlacedBody | trimesh.Trimesh
    wall: bool = False


class CollisionScene:
    """Named closed meshes (items, walls) to test a new mesh against.

    Parameters
    ----------
    container : Container, optional
        Adds its floor and walls (see :func:`container_walls`).

    Examples
    --------
    >>> scene = CollisionScene(Container("c", 0.3, 0.2, 0.2))
    >>> scene.add(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), "a")
    >>> probe = trimesh.creation.box(bounds=[[0.09, 0, 0], [0.19, 0.1, 0.1]])
    >>> [(name, round(depth, 4)) for name, depth in scene.penetrations(probe)]
    [('a', 0.01)]
    >>> name, gap = scene.min_distance(trimesh.creation.box(bounds=[[0.11, 0.05, 0.03], [0.2, 0.1, 0.08]]))
    >>> name, round(gap, 6)
    ('a', 0.01)
    """

    def __init__(self, container: Container | None = None, wall_thickness: float = WALL_THICKNESS) -> None:
        self._entries: dict[str, _Entry] = {}
        if container is not None:
            for name, wall in cached_walls(container, wall_thickness):
                self.add(wall, name)
                self._entries[name].wall = True

    @property
    def names(self) -> tuple[str, ...]:
        """The names in the scene, in the order they were added."""
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def mesh(self, name: str) -> trimesh.Trimesh:
        """The mesh stored under ``name``."""
        return self._entries[name].mesh

    def add(self, body_or_mesh: PlacedBody | trimesh.Trimesh, name: str | None = None) -> None:
        """Add a placed body (named by its id unless ``name`` is given) or a named mesh.

        Raises
        ------
        InputError
            If the name is missing or already taken.
        """
        if isinstance(body_or_mesh, PlacedBody):
            mesh, name = body_or_mesh.mesh, name or body_or_mesh.id
        else:
            mesh = body_or_mesh
        if not name:
            raise InputError("a mesh added to a collision scene needs a name")
        if name in self._entries:
            raise InputError(f"the collision scene already holds {name!r}")
        self._entries[name] = _Entry(mesh, fcl_object(body_or_mesh), body_or_mesh)

    def copy(self) -> CollisionScene:
        """A scene with the same entries (shared meshes and fcl objects): adding to or removing from
        one leaves the other as it is."""
        other = CollisionScene()
        other._entries = dict(self._entries)
        return other

    def remove(self, name: str) -> None:
        """Remove ``name`` (KeyError if absent)."""
        del self._entries[name]

    def _overlapping(self, mesh: trimesh.Trimesh, margin: float) -> list[str]:
        lo, hi = mesh.bounds[0] - margin, mesh.bounds[1] + margin
        return [
            n for n, e in self._entries.items() if np.all(e.mesh.bounds[1] >= lo) and np.all(e.mesh.bounds[0] <= hi)
        ]

    def penetrations(
        self, body_or_mesh: PlacedBody | trimesh.Trimesh, tolerance: float = DEFAULT_TOLERANCE
    ) -> list[tuple[str, float]]:
        """The names a body (or mesh) interpenetrates by more than ``tolerance``, with the depth (metres).

        A pair counts when the surfaces cross (fcl) or one lies inside the
        other, and :func:`penetration_depth` exceeds the tolerance or (items
        only, not walls) the two shapes offset inwards by
        :func:`~anyorder.oracle.offset.planner_offset` of the tolerance still
        meet: the exact test at least as strict as the certificate checker's
        (both offset by half the tolerance), which the sampled depth alone is not.
        The depth reported is the sampled one (it may be below the tolerance
        when only the offset shapes meet).

        Returns
        -------
        list of (str, float)
            In the scene's order; empty when ``mesh`` only touches or is apart.
        """
        mesh = _mesh_of(body_or_mesh)
        names = self._overlapping(mesh, 0.0)
        if not names:
            return []
        probe = fcl_object(body_or_mesh)
        offset = planner_offset(tolerance)
        mine: PlacedOffset | None = None  # its offset shape, placed once and only if some pair needs it
        out = []
        for name in names:
            entry = self._entries[name]
            result = fcl.CollisionResult()
            fcl.collide(probe, entry.obj, fcl.CollisionRequest(), result)
            if not result.is_collision and not self._nested(mesh, entry.mesh):
                continue
            depth = penetration_depth(mesh, entry.mesh, tolerance, fcl_objects={id(mesh): probe, id(entry.mesh): entry.obj})
            if depth > tolerance:
                out.append((name, depth))
            elif not entry.wall:
                if mine is None:
                    mine = placed_offset(body_or_mesh, offset)
                if offsets_meet(mine, placed_offset(entry.source, offset)):
                    out.append((name, depth))
        return out

    @staticmethod
    def _nested(a: trimesh.Trimesh, b: trimesh.Trimesh) -> bool:
        """One closed surface wholly inside the other (no surface crossing)."""
        for inner, outer in ((a, b), (b, a)):
            point = np.asarray(inner.vertices[:1])
            if np.all(point >= outer.bounds[0]) and np.all(point <= outer.bounds[1]) and contains_points(outer, point)[0]:
                return True
        return False

    def min_distance(self, body_or_mesh: PlacedBody | trimesh.Trimesh) -> tuple[str | None, float]:
        """The nearest name and the signed distance to it (negative: penetration depth).

        Returns ``(None, inf)`` for an empty scene.
        """
        mesh = _mesh_of(body_or_mesh)
        probe = fcl_object(body_or_mesh)
        best_name: str | None = None
        best = float("inf")
        for name, entry in self._entries.items():
            result = fcl.DistanceResult()
            gap = fcl.distance(probe, entry.obj, fcl.DistanceRequest(), result)
            if gap <= 0 or self._nested(mesh, entry.mesh):
                objects = {id(mesh): probe, id(entry.mesh): entry.obj}
                gap = -penetration_depth(mesh, entry.mesh, float("inf"), fcl_objects=objects) + 0.0
            if gap < best:
                best_name, best = name, float(gap)
        return best_name, best

    def collides(self, body_or_mesh: PlacedBody | trimesh.Trimesh, tolerance: float = DEFAULT_TOLERANCE) -> bool:
        """True iff the body (or mesh) interpenetrates anything by more than ``tolerance``."""
        return bool(self.penetrations(body_or_mesh, tolerance))
