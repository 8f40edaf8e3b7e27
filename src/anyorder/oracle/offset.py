"""Shapes offset inwards by the planner's margin, with their fcl hierarchies, built once per shape and moved.

The planner's loading test (:mod:`anyorder.oracle.loading`) and its
non-overlap test (:mod:`anyorder.oracle.collision`) both ask whether two
shapes, each offset inwards by ``SHRINK_FRACTION * tolerance``
(:func:`planner_offset`, 0.2 mm at the default 0.5 mm tolerance), still meet.
The certificate checker (:mod:`anyorder.proofs`, its own code) asks the same of
the shapes offset by ``tolerance / 2``; the planner's offset is a tenth of the
tolerance smaller, so its offset shapes contain the checker's wherever the
construction moves the surface inwards (every vertex moves along the same
normal by less; 50 micrometres dwarf the rounding between the two codes), and
whatever meets for the checker meets for the planner first.  Not at thin
features: where a solid is thinner than about twice the offset (a fork), a
vertex moved by up to twice the offset crosses
the opposite surface, and the checker's offset solid sticks out of the
planner's, and even out of the solid itself (docs/design.md).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import fcl
import numpy as np
import trimesh

from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.geometry import contains_points
from anyorder.oracle.offset_kernel import GRID_CELLS, boxes_near
from anyorder.oracle.triangle_grid import corner_extremes

#: The planner's inward offset of every item (and of a load's gripper), as a fraction of the penetration tolerance.
SHRINK_FRACTION = 0.4
_CACHE_SIZE = 512
#: How many collision questions an offset shape answers with hierarchies of its near triangles before it builds
#: the whole one (:meth:`OffsetShape.model_near`): a whole hierarchy of a sweep takes about as long as 30 of
#: the near ones.
WHOLE_AFTER = 16
#: How far (m) beyond the other shape's box a triangle still counts as near: far above the rounding of any
#: triangle test, far below the offsets.
NEAR_SLACK = 1e-6


def planner_offset(tolerance: float) -> float:
    """How far the planner offsets shapes inwards before asking whether they meet: ``SHRINK_FRACTION`` of the
    tolerance, a tenth of it less than the ``tolerance / 2`` the certificate checker offsets by.

    Examples
    --------
    >>> round(planner_offset(0.0005), 9)
    0.0002
    """
    return SHRINK_FRACTION * float(tolerance)


def inward_offset(mesh: trimesh.Trimesh, distance: float) -> trimesh.Trimesh:
    """A copy of a closed mesh with its faces moved inwards by about ``distance``.

    Each vertex moves against its vertex normal by ``distance`` over the least
    cosine between that normal and the normals of its faces (clipped at 0.5),
    so every face next to it moves in by at least ``distance`` there (exactly,
    at a box's corners).

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> inward_offset(box, 0.01).bounds.round(6).tolist()
    [[0.01, 0.01, 0.01], [0.09, 0.09, 0.09]]
    """
    if distance <= 0:
        return mesh
    normals = np.asarray(mesh.vertex_normals, dtype=float)
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals, dtype=float)
    least = np.ones(len(normals))
    for corner in range(3):
        np.minimum.at(least, faces[:, corner], np.einsum("ij,ij->i", normals[faces[:, corner]], face_normals))
    step = distance / np.clip(least, 0.5, 1.0)
    return trimesh.Trimesh(np.asarray(mesh.vertices, dtype=float) - normals * step[:, None], faces, process=False)


def _triangle_boxes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least and greatest corner of each triangle, (F, 3) each."""
    return corner_extremes(vertices[np.asarray(faces)])


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int32))
    model.endModel()
    return model


@dataclass(frozen=True, eq=False)
class OffsetShape:
    """A mesh (turned, in its own frame) offset inwards, and the fcl hierarchy of a surface made from it (the
    offset surface itself, or for a load the walls of its sweep), built when first asked: a load whose box meets
    nothing is never swept.

    Most turned loads are asked about once or twice (a settled pose's own rotation), so the first
    ``WHOLE_AFTER`` questions get a hierarchy of only the surface's triangles near the other shape
    (:meth:`model_near`), and the whole hierarchy is built when asked more often.
    """

    shrunk: trimesh.Trimesh
    local_bounds: np.ndarray  # of `shrunk`, (2, 3)
    surface: Callable[[trimesh.Trimesh], trimesh.Trimesh] | None = None
    asked: list[int] = field(default_factory=lambda: [0])  # questions answered by hierarchies of near triangles

    @cached_property
    def hull(self) -> trimesh.Trimesh:
        """``surface(shrunk)`` (default: ``shrunk``)."""
        return self.shrunk if self.surface is None else self.surface(self.shrunk)

    @cached_property
    def model(self) -> fcl.BVHModel:
        """The fcl hierarchy of :attr:`hull`."""
        return _bvh(self.hull.vertices, self.hull.faces)

    @cached_property
    def triangle_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The least and greatest corner of each triangle of :attr:`hull`, (F, 3) each."""
        return _triangle_boxes(np.asarray(self.hull.vertices, dtype=float), self.hull.faces)

    @property
    def answers_whole(self) -> bool:
        """Whether :meth:`model_near` gives the whole hierarchy (built, or ``WHOLE_AFTER`` questions answered)."""
        return "model" in self.__dict__ or self.asked[0] >= WHOLE_AFTER

    def model_near(self, lo: np.ndarray, hi: np.ndarray,
                   boxes: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None) -> fcl.BVHModel | None:
        """A hierarchy for a collision test with a shape inside the box ``[lo, hi]`` (in this shape's frame), whose
        triangles have the boxes ``boxes()`` (least and greatest corners, (M, 3) each, in this shape's frame) if
        given; ``boxes`` is called only when some triangle comes near the box.

        The whole hierarchy once it is built or this shape has answered ``WHOLE_AFTER`` questions with near
        triangles; before, one of the triangles whose boxes come within ``NEAR_SLACK`` of the box and of some box
        of ``boxes`` (a superset of them, :func:`~anyorder.oracle.offset_kernel.boxes_near`; None when there are
        none).  fcl reports a collision when some pair of triangles intersects, two triangles intersect only where
        their boxes meet, and no triangle left out comes near the other shape's triangles, so both hierarchies
        give the same answer.

        Examples
        --------
        >>> shape = offset_shape(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), None, 0.01)
        >>> shape.model_near(np.full(3, 0.5), np.full(3, 0.6)) is None  # nothing near a box far away
        True
        >>> shape.model_near(np.zeros(3), np.full(3, 0.02)).num_tries_(), shape.asked[0]  # a corner's 3 faces
        (6, 2)
        >>> corner = lambda: (np.zeros((1, 3)), np.full((1, 3), 0.02))  # a triangle at the corner: the same faces
        >>> shape.model_near(np.zeros(3), np.full(3, 0.1), corner).num_tries_()
        6
        """
        if self.answers_whole:
            return self.model
        self.asked[0] += 1
        low, high = self.triangle_boxes
        near = np.nonzero(np.all(low <= hi + NEAR_SLACK, axis=1) & np.all(high >= lo - NEAR_SLACK, axis=1))[0]
        if len(near) and boxes is not None:
            other_low, other_high = boxes()
            near = near[boxes_near(low[near], high[near], other_low, other_high, NEAR_SLACK, GRID_CELLS)]
        if len(near) == 0:
            return None
        faces = np.asarray(self.hull.faces)[near]
        used, local = np.unique(faces, return_inverse=True)
        return _bvh(np.asarray(self.hull.vertices, dtype=float)[used], local.reshape(faces.shape))


_SHAPES: OrderedDict[tuple, tuple[trimesh.Trimesh, OffsetShape]] = OrderedDict()
_IDENTITY = np.eye(3)


def offset_shape(mesh: trimesh.Trimesh, rotation: np.ndarray | None, distance: float,
                 surface: Callable[[trimesh.Trimesh], trimesh.Trimesh] | None = None) -> OffsetShape:
    """``mesh`` turned by ``rotation`` (``None``: as it is), offset inwards by ``distance``, with the hierarchy of
    ``surface(offset mesh)`` (default: the offset mesh): built once per mesh object, rotation, distance and
    surface (the mesh is held so that its id is not reused while cached).

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> shape = offset_shape(box, None, 0.01)
    >>> shape.local_bounds.round(6).tolist(), offset_shape(box, None, 0.01) is shape
    ([[0.01, 0.01, 0.01], [0.09, 0.09, 0.09]], True)
    """
    key = (id(mesh), hash(mesh), None if rotation is None else rotation.tobytes(), float(distance),
           None if surface is None else surface.__qualname__)
    cached = _SHAPES.get(key)
    if cached is None or cached[0] is not mesh:
        turned = mesh if rotation is None else trimesh.Trimesh(np.asarray(mesh.vertices) @ rotation.T, mesh.faces,
                                                                process=False)
        shrunk = inward_offset(turned, distance)
        v = np.asarray(shrunk.vertices)
        shape = OffsetShape(shrunk, np.array([v.min(axis=0), v.max(axis=0)]), surface)
        cached = (mesh, shape)
        _SHAPES[key] = cached
        while len(_SHAPES) > _CACHE_SIZE:
            _SHAPES.popitem(last=False)
    _SHAPES.move_to_end(key)
    return cached[1]


@dataclass(frozen=True, eq=False)
class PlacedOffset:
    """An offset shape at a place: a rotation (the identity for a shape already turned) and a translation."""

    shape: OffsetShape
    rotation: np.ndarray
    offset: np.ndarray
    bounds: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        lo, hi = self.shape.local_bounds
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        moved = corners @ self.rotation.T + self.offset
        object.__setattr__(self, "bounds", np.array([moved.min(axis=0), moved.max(axis=0)]))

    def fcl(self) -> fcl.CollisionObject:
        """The shape's hierarchy moved to the place."""
        return fcl.CollisionObject(self.shape.model, fcl.Transform(self.rotation, self.offset))

    def collides(self, other: PlacedOffset) -> bool:
        """Do the two offset surfaces cross (fcl)?  When this place only shifts its shape, the shape may answer
        with a hierarchy of its triangles near ``other`` (:meth:`OffsetShape.model_near`): the same answer.

        Examples
        --------
        >>> a = placed_offset(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), 0.001)
        >>> b = placed_offset(trimesh.creation.box(bounds=[[0.05, 0.05, 0.05], [0.2, 0.2, 0.2]]), 0.001)
        >>> a.collides(b), a.collides(placed_offset(trimesh.creation.box(bounds=[[0.3, 0, 0], [0.4, 0.1, 0.1]]), 0.001))
        (True, False)
        """
        request, result = fcl.CollisionRequest(), fcl.CollisionResult()
        if not np.array_equal(self.rotation, _IDENTITY):
            return fcl.collide(self.fcl(), other.fcl(), request, result) > 0
        def boxes() -> tuple[np.ndarray, np.ndarray]:  # the other's triangle boxes in this shape's frame
            low, high = other.triangle_boxes()
            return low - self.offset, high - self.offset

        model = self.shape.model_near(other.bounds[0] - self.offset, other.bounds[1] - self.offset, boxes)
        if model is None:
            return False
        return fcl.collide(fcl.CollisionObject(model, fcl.Transform(self.rotation, self.offset)), other.fcl(),
                           request, result) > 0

    def triangle_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The least and greatest corner of each triangle of the shape's surface (its :attr:`OffsetShape.hull`)
        at the place, (F, 3) each.

        Examples
        --------
        >>> low, high = placed_offset(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), 0.01).triangle_boxes()
        >>> low.min(axis=0).round(6).tolist(), high.max(axis=0).round(6).tolist()
        ([0.01, 0.01, 0.01], [0.09, 0.09, 0.09])
        """
        hull = self.shape.hull
        return _triangle_boxes(np.asarray(hull.vertices, dtype=float) @ self.rotation.T + self.offset, hull.faces)

    def first_vertex(self) -> np.ndarray:
        """(3,) float, a point of the offset surface at the place."""
        return np.asarray(self.shape.shrunk.vertices[0]) @ self.rotation.T + self.offset

    def contains(self, point: np.ndarray) -> bool:
        """Is ``point`` inside the offset solid at the place (vertical ray parity)?"""
        local = (np.asarray(point, dtype=float) - self.offset) @ self.rotation
        return bool(contains_points(self.shape.shrunk, local[None, :])[0])


def placed_offset(body_or_mesh: PlacedBody | trimesh.Trimesh, distance: float,
                  surface: Callable[[trimesh.Trimesh], trimesh.Trimesh] | None = None) -> PlacedOffset:
    """A body placed from a shape, offset: without ``surface`` offset in its local frame (once per shape) and moved
    by its pose; with one (a load's sweep walls, which depend on which faces point down), turned first (once per
    shape and orientation) and shifted.  A plain mesh is offset where it is.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> placed_offset(box, 0.01).bounds.round(6).tolist()
    [[0.01, 0.01, 0.01], [0.09, 0.09, 0.09]]
    """
    if isinstance(body_or_mesh, PlacedBody) and body_or_mesh.local_mesh is not None \
            and body_or_mesh.transform is not None:
        matrix = np.asarray(body_or_mesh.transform, dtype=float)
        rotation = np.ascontiguousarray(matrix[:3, :3])
        if surface is not None:
            return PlacedOffset(offset_shape(body_or_mesh.local_mesh, rotation, distance, surface), np.eye(3),
                                matrix[:3, 3].copy())
        return PlacedOffset(offset_shape(body_or_mesh.local_mesh, None, distance), rotation, matrix[:3, 3].copy())
    mesh = body_or_mesh.mesh if isinstance(body_or_mesh, PlacedBody) else body_or_mesh
    return PlacedOffset(offset_shape(mesh, None, distance, surface), np.eye(3), np.zeros(3))


def offsets_meet(a: PlacedOffset, b: PlacedOffset) -> bool:
    """Do two offset solids meet: their surfaces crossing (fcl), or one inside the other?

    Examples
    --------
    >>> a = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> b = trimesh.creation.box(bounds=[[0.0995, 0, 0], [0.2, 0.1, 0.1]])  # 0.5 mm into a
    >>> offsets_meet(placed_offset(a, 0.0002), placed_offset(b, 0.0002))
    True
    >>> offsets_meet(placed_offset(a, 0.0003), placed_offset(b, 0.0003))
    False
    """
    if np.any(a.bounds[1] < b.bounds[0]) or np.any(b.bounds[1] < a.bounds[0]):
        return False
    if fcl.collide(a.fcl(), b.fcl(), fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
        return True
    return a.contains(b.first_vertex()) or b.contains(a.first_vertex())
