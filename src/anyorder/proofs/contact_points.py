"""The checker's own contact points: where two surfaces (or a surface and the container) are within a gap.

A contact point is a sample of one surface (its vertices and a barycentric
lattice of its triangles, :func:`~anyorder.proofs.shapes.surface_samples`)
lying within ``gap`` of the other surface, on a face of its own turned
towards that surface (the cosine between the two face normals at most
``-FACING``), the normal being the other surface's outward face normal at the
closest point.  Only samples whose offset
from the closest point runs along that normal are kept (a sample beside a
face's border gives no normal).  Each group of points with nearly the same
normal is reduced to the corners of its convex hull in the tangent plane
(forces anywhere inside a flat patch are convex combinations of forces at
its corners).  Every kept point really lies within ``gap`` of the other body,
so the patches are inner approximations: the check may find less support
than there is, never more.

The gap is the checker's own :data:`RESTING_GAP` (0.5 mm), whatever margin a
certificate declares: an item more than that above its support rests on
nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree

from anyorder.proofs.shapes import Body, surface_samples

RESTING_GAP = 0.0005
FLOOR = "floor"
ENVIRONMENT = (FLOOR, "wall x-", "wall x+", "wall y-", "wall y+")
SAMPLE_SPACING = 0.004
_GROUP_COS = float(np.cos(np.radians(20.0)))
_LATERAL = 0.5
# A sample counts only on a face turned towards the other surface (cosine at least this).
FACING = 0.5


@dataclass(frozen=True, eq=False)
class ContactPoint:
    """A point where a force may push body ``a`` along ``normal`` (and ``b``, if a body, against it)."""

    a: str
    b: str
    point: np.ndarray
    normal: np.ndarray


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing a unit normal to an orthonormal frame.

    Examples
    --------
    >>> t1, t2 = tangent_basis(np.array([0.0, 0.0, 1.0]))
    >>> round(float(t1 @ t2), 12), round(float(np.linalg.norm(t2)), 12)
    (0.0, 1.0)
    """
    ref = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, ref)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def _hull_corners(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    t1, t2 = tangent_basis(normal)
    uv = np.column_stack((points @ t1, points @ t2))
    if len(points) <= 3:
        return points
    try:
        return points[ConvexHull(uv).vertices]
    except QhullError:  # collinear: the two ends of the segment
        centred = uv - uv.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        along = centred @ axis
        return points[[int(np.argmin(along)), int(np.argmax(along))]]


def reduce_patches(a: str, b: str, points: np.ndarray, normals: np.ndarray) -> list[ContactPoint]:
    """Group points by normal (within 20 degrees of a seed) and keep each group's hull corners.

    Examples
    --------
    >>> pts = np.array([[x, y, 0.0] for x in (0, 0.05, 0.1) for y in (0, 0.05, 0.1)])
    >>> len(reduce_patches("a", "floor", pts, np.tile([0.0, 0.0, 1.0], (9, 1))))
    4
    """
    out: list[ContactPoint] = []
    left = np.arange(len(points))
    while len(left):
        seed = normals[left[0]]
        close = normals[left] @ seed >= _GROUP_COS
        group = left[close]
        left = left[~close]
        mean = normals[group].sum(axis=0)
        n = mean / np.linalg.norm(mean)
        for p in _hull_corners(points[group], n):
            out.append(ContactPoint(a, b, np.asarray(p, dtype=float), n.copy()))
    return out


def environment_contacts(body: Body, length: float, width: float, height: float,
                         gap: float = RESTING_GAP) -> list[ContactPoint]:
    """Contacts of a body with the floor ``z = 0`` and the four walls (which end at the rim).

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0.1, 0], [0.1, 0.2, 0.1]])
    >>> sorted({c.b for c in environment_contacts(Body("b", box, 1.0), 0.3, 0.3, 0.3)})
    ['floor', 'wall x-']
    """
    lo, hi = body.bounds
    out: list[ContactPoint] = []
    planes = ((FLOOR, 2, 0.0, 1.0), ("wall x-", 0, 0.0, 1.0), ("wall x+", 0, length, -1.0),
              ("wall y-", 1, 0.0, 1.0), ("wall y+", 1, width, -1.0))
    for name, axis, offset, sign in planes:
        if sign * ((lo if sign > 0 else hi)[axis] - offset) > gap:
            continue
        box_lo, box_hi = lo.copy() - gap, hi.copy() + gap
        if sign > 0:
            box_hi[axis] = offset + gap
        else:
            box_lo[axis] = offset - gap
        pts, faces = surface_samples(body.mesh, box_lo, box_hi, SAMPLE_SPACING)
        # Near the plane, on a face turned towards it.
        facing = -sign * np.asarray(body.mesh.face_normals)[faces, axis] >= FACING
        near = (np.abs(pts[:, axis] - offset) <= gap) & facing
        if axis != 2 and len(pts):
            near &= pts[:, 2] <= height + gap
        if not near.any():
            continue
        normal = np.zeros(3)
        normal[axis] = sign
        on_plane = pts[near].copy()
        on_plane[:, axis] = offset
        out.extend(reduce_patches(body.id, name, on_plane, np.tile(normal, (len(on_plane), 1))))
    return out


def _near_samples(sampled: Body, other: Body, lo: np.ndarray, hi: np.ndarray,
                  gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples of ``sampled`` within ``gap`` of ``other``'s surface, and ``other``'s outward normals there."""
    empty = np.zeros((0, 3)), np.zeros((0, 3))
    pts, own_faces = surface_samples(sampled.mesh, lo, hi, SAMPLE_SPACING)
    tri = np.asarray(other.mesh.triangles, dtype=float)
    t_lo, t_hi = tri.min(axis=1), tri.max(axis=1)
    near_tri = np.nonzero(np.all(t_hi >= lo, axis=1) & np.all(t_lo <= hi, axis=1))[0]
    if len(pts) == 0 or len(near_tri) == 0:
        return empty
    centres = tri[near_tri].mean(axis=1)
    radius = np.linalg.norm(tri[near_tri] - centres[:, None, :], axis=2).max(axis=1)
    tree = cKDTree(pts)
    lists = tree.query_ball_point(centres, radius + gap)
    counts = np.array([len(x) for x in lists])
    if counts.sum() == 0:
        return empty
    face = np.repeat(near_tri, counts)
    point = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if x])
    closest = trimesh.triangles.closest_point(tri[face], pts[point])
    offset = pts[point] - closest
    dist = np.linalg.norm(offset, axis=1)
    normal = np.asarray(other.mesh.face_normals)[face]
    along = np.einsum("ij,ij->i", offset, normal)
    lateral = np.linalg.norm(offset - along[:, None] * normal, axis=1)
    facing = -np.einsum("ij,ij->i", np.asarray(sampled.mesh.face_normals)[own_faces[point]], normal) >= FACING
    keep = (dist <= gap) & ((dist <= 1e-9) | (lateral <= _LATERAL * dist)) & facing
    if not keep.any():
        return empty
    return pts[point[keep]], normal[keep]


def pair_contacts(a: Body, b: Body, gap: float = RESTING_GAP) -> list[ContactPoint]:
    """Contacts between two bodies; each pushes ``a`` along its normal and ``b`` against it.

    Examples
    --------
    >>> low = Body("low", trimesh.creation.box(bounds=[[0, 0, 0], [0.2, 0.2, 0.1]]), 1.0)
    >>> high = Body("high", trimesh.creation.box(bounds=[[0.05, 0.05, 0.1], [0.15, 0.15, 0.2]]), 1.0)
    >>> cs = pair_contacts(high, low)
    >>> len(cs), cs[0].normal.round(6).tolist()
    (4, [0.0, 0.0, 1.0])
    """
    lo = np.maximum(a.bounds[0], b.bounds[0]) - gap
    hi = np.minimum(a.bounds[1], b.bounds[1]) + gap
    if np.any(lo > hi):
        return []
    pa, na = _near_samples(a, b, lo, hi, gap)
    pb, nb = _near_samples(b, a, lo, hi, gap)
    points = np.concatenate([pa, pb])
    if len(points) == 0:
        return []
    # b's normals push b away from a: flip them to push a.
    return reduce_patches(a.id, b.id, points, np.concatenate([na, -nb]))
