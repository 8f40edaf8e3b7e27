"""The checker's own solid geometry: placed solids, surface heights, shrunk copies, swept volumes, fcl tests.

Nothing here comes from the planner; the libraries are trimesh (mesh data,
mass properties, primitive shapes), python-fcl (triangle-surface intersection)
and numpy.  Frame: the container's inner space is ``[0, L] x [0, W] x [0, H]``,
gravity along ``-z``, open top.

Two ideas carry the tolerances:

* **shrinking**: every vertex moves inwards along its normal so that each face
  next to it moves in by about ``tol / 2`` (:func:`shrunk`).  Two solids
  whose shrunk surfaces are disjoint overlap by at most ``tol``; surfaces that
  still meet are an overlap the checker rejects (a little more than ``tol``
  may be needed at sharp vertices: conservative).
* **sweeps**: the region a solid passes through when it is lifted straight up
  by ``h`` lies above its downward-facing triangles; its boundary
  (:func:`sweep_boundary`) is those triangles and vertical walls over their
  silhouette, so top-down loading is a collision test of that boundary
  against what is already in the box, plus one point-in-region test.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import fcl
import numpy as np
import trimesh

GRAVITY = 9.81


@dataclass(frozen=True, eq=False)
class Body:
    """One item at its pose in the container frame; the centre of mass is the solid mesh's own.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> Body("b", box, 2.0).com.round(6).tolist()
    [0.05, 0.05, 0.05]
    """

    id: str
    mesh: trimesh.Trimesh
    mass: float

    @cached_property
    def com(self) -> np.ndarray:
        """(3,) float, the centre of mass of the solid (uniform density)."""
        return np.asarray(self.mesh.center_mass, dtype=float)

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) float, the axis-aligned bounding box."""
        v = np.asarray(self.mesh.vertices)
        return np.array([v.min(axis=0), v.max(axis=0)])


def place(item_id: str, vertices: np.ndarray, faces: np.ndarray, mass: float, matrix: np.ndarray) -> Body:
    """A solid given in its local frame, moved by a (4, 4) rigid transform.

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> m = np.eye(4); m[:3, 3] = (0.05, 0.05, 0.05)
    >>> place("b", box.vertices, box.faces, 1.0, m).bounds.round(6).tolist()
    [[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]]
    """
    v = np.asarray(vertices, dtype=float) @ matrix[:3, :3].T + matrix[:3, 3]
    return Body(item_id, trimesh.Trimesh(v, np.asarray(faces), process=False), float(mass))


def surface_heights(mesh: trimesh.Trimesh, xy: np.ndarray, side: str = "top",
                    return_faces: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Highest (``"top"``) or lowest (``"bottom"``) point of the surface on each vertical line; NaN where none.

    A point on a shared triangle edge counts for both triangles.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.05]])
    >>> surface_heights(box, np.array([[0.05, 0.05], [0.2, 0.2]])).round(6).tolist()
    [0.05, nan]
    """
    tri = np.asarray(mesh.triangles, dtype=float)
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = np.full(len(pts), np.nan)
    faces = np.full(len(pts), -1, dtype=np.int64)
    if len(tri) == 0 or len(pts) == 0:
        return (out, faces) if return_faces else out
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    usable = np.abs(det) > 1e-18
    step = max(1, 2_000_000 // max(1, len(tri)))
    for start in range(0, len(pts), step):
        p = pts[start:start + step]
        inside_box = (np.all(p[:, None, :] >= lo[None] - 1e-12, axis=2)
                      & np.all(p[:, None, :] <= hi[None] + 1e-12, axis=2) & usable[None])
        pi, fi = np.nonzero(inside_box)
        if len(pi) == 0:
            continue
        q = p[pi]
        d = det[fi]
        l1 = ((b[fi, 0] - q[:, 0]) * (c[fi, 1] - q[:, 1]) - (c[fi, 0] - q[:, 0]) * (b[fi, 1] - q[:, 1])) / d
        l2 = ((c[fi, 0] - q[:, 0]) * (a[fi, 1] - q[:, 1]) - (a[fi, 0] - q[:, 0]) * (c[fi, 1] - q[:, 1])) / d
        l3 = 1.0 - l1 - l2
        eps = -1e-9
        hit = (l1 >= eps) & (l2 >= eps) & (l3 >= eps)
        pi, fi, l1, l2, l3 = pi[hit], fi[hit], l1[hit], l2[hit], l3[hit]
        if len(pi) == 0:  # bounding boxes met, no triangle hit
            continue
        z = l1 * a[fi, 2] + l2 * b[fi, 2] + l3 * c[fi, 2]
        # Sort so the last write per point is the extreme one.
        order = np.lexsort((z if side == "top" else -z, pi))
        pi, fi, z = pi[order], fi[order], z[order]
        last = np.r_[pi[1:] != pi[:-1], True]
        out[start + pi[last]] = z[last]
        faces[start + pi[last]] = fi[last]
    return (out, faces) if return_faces else out


def shrunk(mesh: trimesh.Trimesh, distance: float) -> trimesh.Trimesh:
    """A copy whose faces are moved inwards by about ``distance``.

    Each vertex moves against its (area-weighted) normal by ``distance``
    divided by the least cosine between that normal and the normals of its
    faces (at most twice ``distance``), so the planes of the faces at a box
    corner move in by exactly ``distance``.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> shrunk(box, 0.01).bounds.round(6).tolist()
    [[0.01, 0.01, 0.01], [0.09, 0.09, 0.09]]
    """
    if distance <= 0:
        return mesh
    normals = np.asarray(mesh.vertex_normals, dtype=float)
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals, dtype=float)
    least = np.ones(len(normals))
    for k in range(3):
        cos = np.einsum("ij,ij->i", normals[faces[:, k]], face_normals)
        np.minimum.at(least, faces[:, k], cos)
    scale = distance / np.clip(least, 0.5, 1.0)
    return trimesh.Trimesh(np.asarray(mesh.vertices) - normals * scale[:, None], faces, process=False)


def sweep_boundary(mesh: trimesh.Trimesh, height: float) -> trimesh.Trimesh:
    """The boundary, below ``height`` above the mesh, of what a closed mesh passes through when lifted by ``height``.

    A point is swept iff the vertical segment of length ``height`` below it
    meets the solid, i.e. iff it lies at most ``height`` above a
    downward-facing triangle.  Below the lifted copy, the boundary of that
    region is the downward-facing triangles themselves and the vertical walls
    rising from the silhouette edges (the edges of exactly one downward
    triangle).  Something lower than the lifted copy meets the swept region
    iff its surface crosses this boundary or it lies wholly inside.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> wall = sweep_boundary(box, 0.5)
    >>> wall.bounds.round(6).tolist(), len(wall.faces)
    ([[0.0, 0.0, 0.0], [0.1, 0.1, 0.5]], 10)
    """
    faces = np.asarray(mesh.faces)[np.asarray(mesh.face_normals)[:, 2] < -1e-12]
    vertices = np.asarray(mesh.vertices, dtype=float)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    rim = edges[counts[inverse.ravel()] == 1]
    n = len(vertices)
    lifted = vertices + [0.0, 0.0, height]
    walls = np.concatenate([np.c_[rim[:, 0], rim[:, 1], rim[:, 1] + n], np.c_[rim[:, 0], rim[:, 1] + n, rim[:, 0] + n]])
    return trimesh.Trimesh(np.concatenate([vertices, lifted]), np.concatenate([faces, walls]), process=False)


def fcl_object(mesh: trimesh.Trimesh) -> fcl.CollisionObject:
    """The mesh's triangles as an fcl BVH at the identity transform."""
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def surfaces_meet(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    """Do two triangle surfaces intersect anywhere (python-fcl)?"""
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def point_inside(mesh: trimesh.Trimesh, point: np.ndarray) -> bool:
    """Is ``point`` inside a closed mesh? Parity of the surface crossings on the vertical line above it.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> point_inside(box, np.array([0.05, 0.04, 0.03])), point_inside(box, np.array([0.05, 0.04, 0.2]))
    (True, False)
    """
    # A slightly irrational offset keeps the line off shared edges of regular meshes.
    p = np.asarray(point, dtype=float) + np.array([1.23e-7, 2.71e-7, 0.0])
    tri = np.asarray(mesh.triangles, dtype=float)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = np.abs(det) > 1e-18
    a, b, c, det = a[ok], b[ok], c[ok], det[ok]
    l1 = ((b[:, 0] - p[0]) * (c[:, 1] - p[1]) - (c[:, 0] - p[0]) * (b[:, 1] - p[1])) / det
    l2 = ((c[:, 0] - p[0]) * (a[:, 1] - p[1]) - (a[:, 0] - p[0]) * (c[:, 1] - p[1])) / det
    l3 = 1.0 - l1 - l2
    hit = (l1 > 0) & (l2 > 0) & (l3 > 0)
    z = l1[hit] * a[hit, 2] + l2[hit] * b[hit, 2] + l3[hit] * c[hit, 2]
    return bool(np.count_nonzero(z > p[2]) % 2 == 1)


def surface_samples(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray,
                    spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of the triangles meeting the box ``[lo, hi]`` (corners and a barycentric lattice about ``spacing``
    apart) inside that box, and the index of the triangle each comes from.

    Every returned point lies on the surface.

    Examples
    --------
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> points, faces = surface_samples(box, np.zeros(3), np.full(3, 0.1), 0.05)
    >>> len(points) == len(faces) > 36
    True
    """
    tri = np.asarray(mesh.triangles, dtype=float)
    near = np.nonzero(np.all(tri.max(axis=1) >= lo, axis=1) & np.all(tri.min(axis=1) <= hi, axis=1))[0]
    if len(near) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    tri = tri[near]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    steps = np.clip(np.ceil(longest / spacing).astype(int), 1, 40)
    points, faces = [], []
    for n in np.unique(steps):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        w = np.stack([i[keep], j[keep]], axis=1) / n
        pick = np.nonzero(steps == n)[0]
        sel = tri[pick]
        pts = (sel[:, None, 0] + w[None, :, 0, None] * (sel[:, None, 1] - sel[:, None, 0])
               + w[None, :, 1, None] * (sel[:, None, 2] - sel[:, None, 0]))
        points.append(pts.reshape(-1, 3))
        faces.append(np.repeat(near[pick], len(w)))
    out, face = np.concatenate(points), np.concatenate(faces)
    inside = np.all(out >= lo, axis=1) & np.all(out <= hi, axis=1)
    return out[inside], face[inside]
