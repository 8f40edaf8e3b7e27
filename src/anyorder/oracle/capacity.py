"""Cheap proofs that a container cannot hold a set of items, checked before any placement search.

Two bounds, both sound for the heightmap planner (they never reject a set it
could pack) and both computed from the item meshes alone in microseconds:

* **extents**: every free item needs an orientation the planner may use (a
  resting rotation turned by one of its yaw steps) whose bounding box fits the
  empty container;
* **volume**: the items' volumes together cannot exceed the container's, grown
  by the containment tolerance on every side, plus what the penetration
  tolerance lets surfaces overlap (at most the tolerance times the surface
  area of the items, a generous allowance).

A refutation by a bound costs no rasterising, no collision check and no
equilibrium: a failing offline check in a small box costs milliseconds.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Mapping

import numpy as np

from anyorder.disk_cache import load_arrays, mesh_cache_file, save_arrays
from anyorder.model import Container, ItemId
from anyorder.oracle.geometry import ItemShape

# Orientations and their extents by (mesh, resting rotations, yaw steps): they depend on the solid
# alone, and finding the distinct orientations of a 16k-face scan takes tens of milliseconds (kept on disk too).
_ORIENTATIONS: OrderedDict[tuple[int, int, int], tuple[object, object, tuple[np.ndarray, ...], np.ndarray]] = OrderedDict()
_CACHE_SIZE = 512


def _entry(shape: ItemShape, yaw_steps: int) -> tuple[object, object, tuple[np.ndarray, ...], np.ndarray]:
    key = (id(shape.mesh), id(shape.resting), int(yaw_steps))
    cached = _ORIENTATIONS.get(key)
    if cached is None or cached[0] is not shape.mesh or cached[1] is not shape.resting:
        rotations, extents = _computed_or_kept(shape, int(yaw_steps))
        for array in (*rotations, extents):
            array.setflags(write=False)
        cached = (shape.mesh, shape.resting, rotations, extents)  # held so that their ids are not reused
        _ORIENTATIONS[key] = cached
        while len(_ORIENTATIONS) > _CACHE_SIZE:
            _ORIENTATIONS.popitem(last=False)
    _ORIENTATIONS.move_to_end(key)
    return cached


def _computed_or_kept(shape: ItemShape, yaw_steps: int) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The distinct orientations and their extents, kept on disk (:mod:`anyorder.disk_cache`, ``orientations``)
    by a hash of the mesh's vertices and faces, its resting rotations and the yaw steps: float64 arrays read
    back exactly, so the rotations are those :meth:`ItemShape.orientations` gives, float for float."""
    vertices = np.ascontiguousarray(shape.mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(shape.mesh.faces, dtype=np.int64)
    resting = np.ascontiguousarray(np.reshape(shape.resting, (-1, 3, 3)), dtype=np.float64)
    settings = f"orientations/1/{yaw_steps}/{vertices.shape}/{faces.shape}/{resting.shape}"
    path = mesh_cache_file("orientations", vertices, faces, settings, resting)
    data = load_arrays(path)
    if data is not None and data.get("rotations", np.zeros(0)).ndim == 3 and len(data["rotations"]) == len(
            data.get("extents", ())):
        return tuple(np.array(r) for r in data["rotations"]), np.array(data["extents"])
    rotations = tuple(shape.orientations(yaw_steps))
    extents = np.array([np.ptp(vertices @ np.asarray(r).T, axis=0) for r in rotations])
    save_arrays(path, rotations=np.reshape(np.array(rotations, dtype=np.float64), (-1, 3, 3)),
                extents=np.reshape(extents, (-1, 3)))
    return rotations, extents


def shape_orientations(shape: ItemShape, yaw_steps: int) -> tuple[np.ndarray, ...]:
    """``shape.orientations(yaw_steps)``, computed once per solid (read-only arrays).

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Item
    >>> from anyorder.oracle.geometry import shape_from_mesh
    >>> shape = shape_from_mesh(Item("b", "box:0.3,0.2,0.1"), trimesh.creation.box((0.3, 0.2, 0.1)))
    >>> len(shape_orientations(shape, 4)), shape_orientations(shape, 4) is shape_orientations(shape, 4)
    (6, True)
    """
    return _entry(shape, yaw_steps)[2]


def orientation_extents(shape: ItemShape, yaw_steps: int) -> np.ndarray:
    """(K, 3) float, the bounding-box size of each orientation the planner tries (computed once per solid).

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Item
    >>> from anyorder.oracle.geometry import shape_from_mesh
    >>> shape = shape_from_mesh(Item("b", "box:0.3,0.2,0.1"), trimesh.creation.box((0.3, 0.2, 0.1)))
    >>> sorted(map(tuple, orientation_extents(shape, 1).round(3).tolist()))
    [(0.2, 0.1, 0.3), (0.3, 0.1, 0.2), (0.3, 0.2, 0.1)]
    """
    return _entry(shape, yaw_steps)[3]


def capacity_refutation(
    shapes: Mapping[ItemId, ItemShape],
    container: Container,
    *,
    yaw_steps: int,
    tolerance: float,
    fixed: Iterable[ItemId] = (),
) -> tuple[ItemId | None, str] | None:
    """The item to blame and why the container cannot hold the items, or None if no bound says so.

    Parameters
    ----------
    shapes : mapping of str to ItemShape
        Every item of the request, fixed ones included (they take volume too).
    container : Container
    yaw_steps : int
        The planner's yaw steps (its orientations are the ones tried).
    tolerance : float
        The planner's containment and penetration tolerance, metres.
    fixed : iterable of str
        Items already in place: their orientation is given, not chosen.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Item
    >>> from anyorder.oracle.geometry import shape_from_mesh
    >>> brick = shape_from_mesh(Item("b", "box:0.3,0.2,0.1"), trimesh.creation.box((0.3, 0.2, 0.1)))
    >>> capacity_refutation({"b": brick}, Container("c", 0.4, 0.3, 0.2), yaw_steps=4, tolerance=5e-4) is None
    True
    >>> capacity_refutation({"b": brick}, Container("c", 0.25, 0.25, 0.25), yaw_steps=4, tolerance=5e-4)[0]
    'b'
    >>> many = {f"b{k}": brick for k in range(5)}
    >>> capacity_refutation(many, Container("c", 0.4, 0.3, 0.2), yaw_steps=4, tolerance=5e-4)[1][:49]
    'item b0 does not fit: the items take 0.03000 m^3,'
    """
    inner = np.array([container.length, container.width, container.height])
    fixed = set(fixed)
    for v, shape in shapes.items():
        if v in fixed:
            continue
        extents = orientation_extents(shape, yaw_steps)
        if not np.any(np.all(extents <= inner + 1e-9, axis=1)):
            smallest = extents[int(np.argmin(np.max(extents / inner, axis=1)))]
            size = " x ".join(f"{e:.3f}" for e in smallest)
            box = " x ".join(f"{e:.3f}" for e in inner)
            return v, f"item {v} does not fit: even its best orientation ({size} m) exceeds container {container.name} ({box} m)"
    volume = sum(float(s.mesh.volume) for s in shapes.values())
    room = float(np.prod(inner + 2 * tolerance)) + tolerance * sum(float(s.mesh.area) for s in shapes.values())
    free = [v for v in shapes if v not in fixed]
    if volume > room and free:
        # blamed: the free item packed last by volume, the planner's default priority
        last = min(free, key=lambda v: (float(shapes[v].mesh.volume), v))
        return last, (
            f"item {last} does not fit: the items take {volume:.5f} m^3, more than container {container.name} "
            f"holds ({float(np.prod(inner)):.5f} m^3)"
        )
    return None
