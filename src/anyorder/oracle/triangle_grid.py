"""Vertical-line queries on a triangle set through a bucket grid built once per mesh.

Heights along vertical lines (:func:`~anyorder.oracle.geometry.surface_heights`)
and ray parity (:func:`~anyorder.oracle.geometry.contains_points`) ask, for
each query point, which triangles' vertical projections contain it.  A
:class:`TriangleGrid` buckets the triangles of a mesh by their xy bounding
boxes once; a query then tests each point only against the triangles of its
bucket.  Grids are kept per mesh (:func:`mesh_grid`), keyed by the mesh object
and the hash of its data, so a mesh changed in place gets a new grid and one
queried a thousand times (a placed item checked against every candidate
placement) is bucketed once.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import trimesh

_MAX_CELLS_PER_AXIS = 256
_CACHE_SIZE = 512
_GRIDS: OrderedDict[tuple[int, int, str], tuple[trimesh.Trimesh, "TriangleGrid", np.ndarray]] = OrderedDict()


class TriangleGrid:
    """Triangles bucketed by the xy cells their bounding boxes cover.

    Parameters
    ----------
    triangles : (T, 3, 3) float

    Examples
    --------
    >>> tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]])
    >>> point, triangle, z = TriangleGrid(tri).covering(np.array([[0.2, 0.2], [0.9, 0.9]]), eps=0.0)
    >>> point.tolist(), triangle.tolist(), z.tolist()
    ([0], [0], [1.0])
    """

    def __init__(self, triangles: np.ndarray) -> None:
        self.triangles = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        n = len(self.triangles)
        if n == 0:
            self.origin, self.cell, self.shape = np.zeros(2), 1.0, np.ones(2, dtype=np.int64)
            self.start, self.members = np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64)
            self.z_low, self.z_high = np.full(1, np.inf), np.full(1, -np.inf)
            return
        xy = self.triangles[:, :, :2]
        lo, hi = xy.min(axis=1), xy.max(axis=1)
        self.origin = lo.min(axis=0)
        span = np.maximum(hi.max(axis=0) - self.origin, 1e-9)
        self.cell = max(float(np.median(np.max(hi - lo, axis=1))), float(np.max(span)) / _MAX_CELLS_PER_AXIS, 1e-6)
        self.shape = np.maximum(np.ceil(span / self.cell).astype(np.int64), 1)
        c_lo = self._cells(lo)
        c_hi = self._cells(hi)
        counts = (c_hi - c_lo + 1).prod(axis=1)
        tri = np.repeat(np.arange(n), counts)
        local = np.arange(len(tri)) - np.repeat(np.cumsum(counts) - counts, counts)
        width_y = (c_hi[:, 1] - c_lo[:, 1] + 1)[tri]
        bucket = (c_lo[tri, 0] + local // width_y) * self.shape[1] + c_lo[tri, 1] + local % width_y
        order = np.argsort(bucket, kind="stable")
        self.members = tri[order]
        cells = int(self.shape.prod())
        self.start = np.concatenate([[0], np.cumsum(np.bincount(bucket, minlength=cells))])
        # the z range of each bucket's triangles bounds any height a query in that bucket can find
        z = self.triangles[:, :, 2]
        self.z_low, self.z_high = np.full(cells, np.inf), np.full(cells, -np.inf)
        np.minimum.at(self.z_low, bucket, z.min(axis=1)[tri])
        np.maximum.at(self.z_high, bucket, z.max(axis=1)[tri])

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((xy - self.origin) / self.cell).astype(np.int64), 0, self.shape - 1)

    def _buckets(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the points inside the grid (with a rounding margin) and their buckets."""
        top = self.origin + self.shape * self.cell
        near = np.nonzero(np.all((points >= self.origin - 1e-12) & (points <= top + 1e-12), axis=1))[0]
        cell = self._cells(points[near])
        return near, cell[:, 0] * self.shape[1] + cell[:, 1]

    def height_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per point, bounds on the height of any triangle :meth:`covering` can pair it with.

        Returns
        -------
        low, high : (N,) float
            ``inf`` and ``-inf`` where no triangle can cover the point.

        Examples
        --------
        >>> tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 2.0], [0.0, 1.0, 1.0]]])
        >>> low, high = TriangleGrid(tri).height_bounds(np.array([[0.2, 0.2], [5.0, 5.0]]))
        >>> low.tolist(), high.tolist()
        ([1.0, inf], [2.0, -inf])
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        low, high = np.full(len(points), np.inf), np.full(len(points), -np.inf)
        if len(points) and len(self.members):
            near, bucket = self._buckets(points)
            low[near], high[near] = self.z_low[bucket], self.z_high[bucket]
        return low, high

    def covering(self, points: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every (point, triangle) pair whose vertical projection contains the point, with the height there.

        ``eps`` widens (> 0) or narrows (< 0) each triangle in barycentric terms.

        Returns
        -------
        point_index, triangle_index : (K,) int
        z : (K,) float
        """
        empty = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(points) == 0 or len(self.members) == 0:
            return empty
        near, bucket = self._buckets(points)
        if len(near) == 0:
            return empty
        first, many = self.start[bucket], self.start[bucket + 1] - self.start[bucket]
        point_of_pair = np.repeat(near, many)
        offsets = np.arange(int(many.sum())) - np.repeat(np.cumsum(many) - many, many)
        tri_of_pair = self.members[np.repeat(first, many) + offsets]
        if len(tri_of_pair) == 0:
            return empty
        tri = self.triangles[tri_of_pair]
        p = points[point_of_pair]
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        v0 = b[:, :2] - a[:, :2]
        v1 = c[:, :2] - a[:, :2]
        v2 = p - a[:, :2]
        det = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
        ok = np.abs(det) > 1e-18
        safe = np.where(ok, det, 1.0)
        u = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / safe
        v = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / safe
        inside = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps)
        z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2])
        return point_of_pair[inside], tri_of_pair[inside], z[inside]


def _facing(mesh: trimesh.Trimesh, side: str) -> np.ndarray:
    """Indices of the faces a vertical ray can first meet from above ("top"), below ("bottom"), or all."""
    if side == "all":
        return np.arange(len(mesh.faces))
    normals_z = np.asarray(mesh.face_normals)[:, 2]
    if side == "top":
        return np.nonzero(normals_z > 1e-9)[0]
    if side == "bottom":
        return np.nonzero(normals_z < -1e-9)[0]
    raise ValueError(f"side must be 'top', 'bottom' or 'all', got {side!r}")


def mesh_grid(mesh: trimesh.Trimesh, side: str) -> tuple[TriangleGrid, np.ndarray]:
    """The grid of a mesh's faces on one side and their face indices, built once per mesh state.

    Examples
    --------
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> grid, faces = mesh_grid(box, "top")
    >>> len(faces), mesh_grid(box, "top")[0] is grid
    (2, True)
    """
    key = (id(mesh), hash(mesh), side)
    cached = _GRIDS.get(key)
    if cached is None or cached[0] is not mesh:
        faces = _facing(mesh, side)
        grid = TriangleGrid(np.asarray(mesh.vertices)[np.asarray(mesh.faces)[faces]])
        cached = (mesh, grid, faces)  # the mesh is held so that its id is not reused while cached
        _GRIDS[key] = cached
        while len(_GRIDS) > _CACHE_SIZE:
            _GRIDS.popitem(last=False)
    _GRIDS.move_to_end(key)
    return cached[1], cached[2]
