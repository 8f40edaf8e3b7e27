"""Vertical-line queries on a triangle set through a bucket grid built once per mesh.

Heights along vertical lines (:func:`~anyorder.oracle.geometry.surface_heights`)
and ray parity (:func:`~anyorder.oracle.geometry.contains_points`) ask, for
each query point, which triangles' vertical projections contain it.  A
:class:`TriangleGrid` buckets the triangles of a mesh by their xy bounding
boxes once; a query then tests each point only against the triangles of its
bucket.  Grids are kept per mesh (:func:`mesh_grid`), keyed by the mesh object
and the hash of its data, so a mesh changed in place gets a new grid and one
queried a thousand times (a placed item checked against every candidate
placement) is bucketed once.  A grid asked a second time also splits each
bucket into 3 x 3 sub-cells (triangles listed where their slightly widened boxes
reach) and keeps each triangle's edge terms, so later queries test fewer pairs
with less arithmetic and give bit for bit the answers of the whole buckets.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import trimesh

from anyorder.oracle.triangle_kernel import bucket_members as _bucket_members
from anyorder.oracle.triangle_kernel import covering_pairs as _covering_pairs
from anyorder.oracle.triangle_kernel import facing_samples as _facing_samples
from anyorder.oracle.triangle_kernel import fine_members as _fine_members
from anyorder.oracle.triangle_kernel import fresh_envelope as _fresh_envelope
from anyorder.oracle.triangle_kernel import grid_crossings as _grid_crossings
from anyorder.oracle.triangle_kernel import grid_envelope as _grid_envelope
from anyorder.oracle.triangle_kernel import points_in_box as _points_in_box

_MAX_CELLS_PER_AXIS = 256
_SUB = 3  # sub-cells per bucket side of the finer index a grid queried more than once builds
_CACHE_SIZE = 512
_GRIDS: OrderedDict[tuple[int, int, str], tuple[trimesh.Trimesh, "TriangleGrid", np.ndarray]] = OrderedDict()


def column_extremes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least and the greatest value of each column of (N, d) ``values``: ``values.min(axis=0)`` and
    ``values.max(axis=0)`` exactly, reduced along the rows of a transposed copy, which numpy does many times faster
    than a reduction down the columns of a narrow array (for 2,500 points in 3-D, about 5 against 70 microseconds).

    Examples
    --------
    >>> lo, hi = column_extremes(np.array([[0.0, 5.0], [2.0, 1.0], [1.0, 3.0]]))
    >>> lo.tolist(), hi.tolist()
    ([0.0, 1.0], [2.0, 5.0])
    """
    by_column = np.ascontiguousarray(np.asarray(values).T)
    return by_column.min(axis=1), by_column.max(axis=1)


def corner_extremes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the least and the greatest of its corners' values along axis 1 (two or three corners: a
    triangle's, an edge's; (N, k) or (N, k, d) -> (N,) or (N, d) each): ``values.min(axis=1)`` and
    ``values.max(axis=1)`` exactly (a minimum is exact in any order), by elementwise comparisons instead of a
    reduction along a short axis, which numpy makes slowly.

    Examples
    --------
    >>> lo, hi = corner_extremes(np.array([[[0.0, 5.0], [2.0, 1.0], [1.0, 3.0]]]))
    >>> lo.tolist(), hi.tolist()
    ([[0.0, 1.0]], [[2.0, 5.0]])
    """
    low, high = np.minimum(values[:, 0], values[:, 1]), np.maximum(values[:, 0], values[:, 1])
    for corner in range(2, values.shape[1]):
        low, high = np.minimum(low, values[:, corner]), np.maximum(high, values[:, corner])
    return low, high


def _check_widening(eps: float) -> None:
    """Refuse a widening beyond what the grid's widened boxes allow for (1e-7 in barycentric terms)."""
    if abs(eps) > 1e-7:
        raise ValueError(f"covering widens triangles by at most 1e-7, got eps={eps!r}")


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
            self._z = (np.full(1, np.inf), np.full(1, -np.inf))
            self._terms, self._box, self._fine, self._queries, self._rows_data = None, None, None, 0, None
            return
        lo, hi = corner_extremes(self.triangles[:, :, :2])
        self._lo, self._hi = lo, hi
        self.origin = column_extremes(lo)[0]
        span = np.maximum(column_extremes(hi)[1] - self.origin, 1e-9)
        size = hi - lo
        self._extent = np.maximum(size[:, 0], size[:, 1])  # the larger side of each triangle's xy box
        self.cell = max(float(np.median(self._extent)), float(np.max(span)) / _MAX_CELLS_PER_AXIS, 1e-6)
        self.shape = np.maximum(np.ceil(span / self.cell).astype(np.int64), 1)
        self._c_lo, self._c_hi = self._cells(lo), self._cells(hi)
        # each bucket's triangles in increasing order (a counting sort, compiled)
        self.start, self.members = _bucket_members(self._c_lo, self._c_hi, int(self.shape[1]), int(self.shape.prod()))
        self._z: tuple[np.ndarray, np.ndarray] | None = None  # the buckets' z ranges, when first asked
        self._fine: tuple[np.ndarray, np.ndarray] | None = None
        self._terms: np.ndarray | None = None
        self._box: np.ndarray | None = None
        self._rows_data: np.ndarray | None = None
        self._queries = 0

    @property
    def z_low(self) -> np.ndarray:
        """Per bucket, the least z of its triangles' corners (``inf`` where empty): no height a query in the
        bucket finds lies below it."""
        return self._z_bounds()[0]

    @property
    def z_high(self) -> np.ndarray:
        """Per bucket, the greatest z of its triangles' corners (``-inf`` where empty)."""
        return self._z_bounds()[1]

    def _z_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The z range of each bucket's triangles, computed when first asked (a grid of one pose, asked once for
        heights, never needs it)."""
        if self._z is None:
            cells = len(self.start) - 1
            z_min, z_max = corner_extremes(self.triangles[:, :, 2])
            z_low, z_high = np.full(cells, np.inf), np.full(cells, -np.inf)
            filled = np.nonzero(self.start[1:] > self.start[:-1])[0]  # buckets in order, each a run of members
            z_low[filled] = np.minimum.reduceat(z_min[self.members], self.start[filled])
            z_high[filled] = np.maximum.reduceat(z_max[self.members], self.start[filled])
            self._z = (z_low, z_high)
        return self._z

    def _triangle_terms(self) -> np.ndarray:
        """Per triangle, what :meth:`covering` needs of it, computed once (the same floats as per pair).

        Columns: a's x, y, z; the edges b - a and c - a in x, y; their determinant; b's and c's z minus a's.
        """
        if self._terms is None:
            a, b, c = self.triangles[:, 0], self.triangles[:, 1], self.triangles[:, 2]
            v0 = b[:, :2] - a[:, :2]
            v1 = c[:, :2] - a[:, :2]
            det = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
            self._terms = np.column_stack([a, v0, v1, det, b[:, 2] - a[:, 2], c[:, 2] - a[:, 2]])
        return self._terms

    def _cell_of(self, bucket: np.ndarray) -> np.ndarray:
        """The (x, y) cell of each flat bucket index."""
        return np.stack([bucket // self.shape[1], bucket % self.shape[1]], axis=1)

    def _sub(self, xy: np.ndarray, cell: np.ndarray) -> np.ndarray:
        """The sub-cell (0.._SUB - 1 per axis) of points (or box corners) ``xy`` within their buckets ``cell``."""
        # monotonic, and finite (np.clip's bounds by an elementwise maximum and minimum: the same values)
        frac = np.minimum(np.maximum((xy - self.origin) / self.cell - cell, -1.0), 2.0)
        return np.minimum(np.maximum(np.floor(frac * _SUB).astype(np.int64), 0), _SUB - 1)

    def _boxes(self) -> np.ndarray:
        """Per triangle, its xy box widened by far more than ``covering``'s ``eps`` (at most 1e-7) can move an
        edge, (T, 4): x low, y low, x high, y high; unbounded for a nearly degenerate triangle (determinant
        below 1e-6 of its extent squared), whose barycentric coordinates rounding could carry anywhere.

        A point outside a triangle's box is never in the triangle for :meth:`covering`.
        """
        if self._box is None:
            lo, hi, extent = self._lo, self._hi, self._extent
            widen = (1e-6 * extent + 1e-6 * self.cell)[:, None]
            box = np.concatenate([lo - widen, hi + widen], axis=1)
            box[np.abs(self._triangle_terms()[:, 7]) < 1e-6 * extent**2] = (-np.inf, -np.inf, np.inf, np.inf)
            self._box = box
        return self._box

    def _fine_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Each bucket split into _SUB x _SUB sub-cells, listing the triangles of the bucket whose box,
        widened by far more than ``covering``'s ``eps`` can move an edge, meets the sub-cell.

        A point tested only against the triangles of its sub-cell meets every triangle of its
        bucket that can contain it (float subtraction and division are monotonic, so a point inside
        a widened box has a sub-cell inside the box's range), in the same order: the answers of
        :meth:`covering` are those of the bucket alone, with fewer pairs tested.
        """
        if self._fine is None:
            # (the sub-cells of each triangle's buckets, x-major, counted and filled in the compiled loop)
            self._fine = _fine_members(self._c_lo, self._c_hi, np.ascontiguousarray(self._boxes()),
                                       float(self.origin[0]), float(self.origin[1]), float(self.cell),
                                       int(self.shape[1]), len(self.start) * _SUB * _SUB, _SUB)
        return self._fine

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(np.floor((xy - self.origin) / self.cell).astype(np.int64), 0), self.shape - 1)

    def _buckets(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the points inside the grid (with a rounding margin) and their buckets."""
        top = self.origin + self.shape * self.cell
        low, high = self.origin - 1e-12, top + 1e-12
        x, y = points[:, 0], points[:, 1]  # the comparisons of both coordinates, column by column
        near = np.nonzero((x >= low[0]) & (x <= high[0]) & (y >= low[1]) & (y <= high[1]))[0]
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

    def _pairs_source(self, points: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                      np.ndarray] | None:
        """The points inside the grid, their buckets, and the bucket index (``start``, ``members``) to test them
        against: the whole buckets on a grid's first query, the finer index after (the same answers)."""
        if len(points) == 0 or len(self.members) == 0:
            return None
        _check_widening(eps)
        near, bucket = self._buckets(points)
        if len(near) == 0:
            return None
        self._queries += 1
        start, members = self.start, self.members
        if self._queries > 1:  # a grid asked again is asked often: split its buckets (the same answers)
            start, members = self._fine_index()
            sub = self._sub(points[near], self._cell_of(bucket))
            bucket = bucket * (_SUB * _SUB) + sub[:, 0] * _SUB + sub[:, 1]
        return near, bucket, start, members

    def covering(self, points: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every (point, triangle) pair whose vertical projection contains the point, with the height there.

        ``eps`` widens (> 0) or narrows (< 0) each triangle in barycentric terms.  The pairs come by point (in
        the points' order), each point's triangles in the order of its bucket.

        Returns
        -------
        point_index, triangle_index : (K,) int
        z : (K,) float
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        source = self._pairs_source(points, eps)
        if source is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
        near, bucket, start, members = source
        return _covering_pairs(np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]), near,
                               bucket, start, members, self._rows(), float(eps))

    def envelope(self, points: np.ndarray, eps: float, highest: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per point, the greatest (``highest``) or least height of the triangles :meth:`covering` pairs it with,
        and which triangle gives it (the first of its pairs on a tie), without listing the pairs.

        Returns
        -------
        heights : (N,) float
            ``nan`` where no triangle covers the point.
        triangle : (N,) int
            -1 where none does.

        Examples
        --------
        >>> tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]],
        ...                 [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]])
        >>> heights, triangle = TriangleGrid(tri).envelope(np.array([[0.2, 0.2], [0.9, 0.9]]), 0.0, True)
        >>> heights.tolist(), triangle.tolist()
        ([2.0, nan], [1, -1])
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        heights = np.full(len(points), np.nan)
        best = np.full(len(points), -1, dtype=np.int64)
        if len(points) == 0 or len(self.members) == 0:
            return heights, best
        _check_widening(eps)
        inside = _grid_envelope(np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
                                *self._compiled_index(), self._rows(), float(eps), bool(highest), heights, best)
        self._queries += 1 if inside else 0
        return heights, best

    def crossings(self, points: np.ndarray, eps: float) -> np.ndarray:
        """Per point (N, 3), how many of the triangles :meth:`covering` pairs it with (by its x, y) lie above it:
        the crossings of a vertical ray upwards, counted in the compiled loop without listing the pairs.

        Examples
        --------
        >>> tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]],
        ...                 [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]])
        >>> TriangleGrid(tri).crossings(np.array([[0.2, 0.2, 0.0], [0.2, 0.2, 1.5], [0.9, 0.9, 0.0]]), 0.0).tolist()
        [2, 1, 0]
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0 or len(self.members) == 0:
            return np.zeros(len(points), dtype=np.int64)
        _check_widening(eps)
        index = self._compiled_index()
        self._queries += 1
        return _grid_crossings(np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
                               np.ascontiguousarray(points[:, 2]), *index, self._rows(), float(eps))

    def _compiled_index(self) -> tuple[float, float, float, int, int, np.ndarray, np.ndarray, int]:
        """What a compiled query (:meth:`envelope`, :meth:`crossings`) reads of the grid to find each point's
        bucket itself: its origin, cell and shape, and the bucket index with its sub-cells per side, the whole
        buckets on a grid's first query and the finer index after (the same answers; built here even when none of
        the points of the query lies inside)."""
        start, members, sub = (*self._fine_index(), _SUB) if self._queries >= 1 else (self.start, self.members, 0)
        return (float(self.origin[0]), float(self.origin[1]), float(self.cell), int(self.shape[0]),
                int(self.shape[1]), start, members, sub)

    def _rows(self) -> np.ndarray:
        """The widened boxes (:meth:`_boxes`) and the triangle terms (:meth:`_triangle_terms`) side by side, one
        triangle per row, (T, 14) and contiguous: what the compiled pair test reads of a triangle, in one place
        (the same floats)."""
        if self._rows_data is None:
            self._rows_data = np.ascontiguousarray(np.concatenate([self._boxes(), self._triangle_terms()], axis=1))
        return self._rows_data


def fresh_envelope(triangles: np.ndarray, points: np.ndarray, eps: float, highest: bool) -> np.ndarray:
    """``TriangleGrid(triangles).envelope(points, eps, highest)[0]`` for a grid asked once: the same floats, from
    one compiled pass that builds the grid's numbers and index and queries them (no arrays of the grid kept).

    Examples
    --------
    >>> tri = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]],
    ...                 [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]])
    >>> fresh_envelope(tri, np.array([[0.2, 0.2], [0.9, 0.9]]), 0.0, True).tolist()
    [2.0, nan]
    """
    _check_widening(eps)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    triangles = np.ascontiguousarray(np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3))
    return _fresh_envelope(triangles, np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
                           float(eps), bool(highest), float(_MAX_CELLS_PER_AXIS))


def compile_kernels() -> None:
    """Compile (a machine's first use) or load from numba's disk cache the grid's compiled loops (and settling's
    and the loading sweeps' loops), now.

    A caller that times its work (``batch --cpu-limit``) calls this first, so the one-time cost is not
    counted as the work's.  The loops are compiled for the argument types a grid passes them.

    Examples
    --------
    >>> compile_kernels()
    """
    grid = TriangleGrid(np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]]))
    points = np.array([[0.2, 0.2], [0.9, 0.9]])
    grid.covering(points, eps=0.0)
    for _ in range(2):  # the whole buckets, then the finer index (its compiled counting sort and sub-cells)
        grid.envelope(points, eps=0.0, highest=True)
        grid.crossings(np.column_stack([points, np.zeros(len(points))]), eps=0.0)
    fresh_envelope(grid.triangles, points, eps=0.0, highest=True)
    corners = grid.triangles[0]
    order = np.argsort(corners[:, 0], kind="stable")
    _points_in_box(corners, order, corners[order, 0], 0.0, 0.0, 1.0, 1.0, 1.0)  # settling's support points
    faces = np.array([[0, 1, 2]], dtype=np.int64)
    owner = np.array([[0, 0], [0, 1]], dtype=np.int64)
    for down in (True, False):  # settling's points next to faces turned down / up
        _facing_samples(faces, 3, owner, np.array([-1.0]), down, 0.5)
    from anyorder.oracle.offset_kernel import GRID_CELLS, boxes_near  # the loading sweeps' near test

    box = np.zeros((1, 3))
    boxes_near(box, box + 1.0, box, box + 1.0, 1e-6, GRID_CELLS)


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


def side_grid(vertices: np.ndarray, faces: np.ndarray, side: str) -> TriangleGrid:
    """The grid :func:`mesh_grid` builds for the mesh ``(vertices, faces)`` (``side`` "top" or "bottom"), built
    here without a Trimesh, nor a hash of its data, nor a place in the cache: for a pose asked about once.

    The faces are chosen by the unit normals trimesh computes for that mesh (the same functions on the same
    triangles, a degenerate face's normal zero), so the grid holds the same triangles in the same order.

    Examples
    --------
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> grid = side_grid(np.asarray(box.vertices), np.asarray(box.faces), "top")
    >>> bool(np.array_equal(grid.triangles, mesh_grid(box, "top")[0].triangles))
    True
    """
    if side not in ("top", "bottom"):
        raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
    triangles = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return TriangleGrid(triangles[_side_pick(triangles, side)])


_UNIT_ROUNDING = float(np.finfo(np.float64).eps) / 2
_THRESHOLD = 1e-9  # side_grid's: a face looks down where its unit normal's z is below -1e-9, up where above 1e-9


class PoseFaces:
    """Which faces of a mesh :func:`side_grid` keeps at a pose (rotation and shift of the mesh), from the mesh's
    own unit normals turned by the rotation wherever that decides it for certain.

    At a pose, :func:`side_grid` computes every face's unit normal from the moved vertices (trimesh's cross
    product and unitisation) and keeps the faces whose normal's z lies beyond 1e-9.  The rotated normal of the
    mesh in its own frame differs from that float by less than a bound of the rounding (of the moved vertices,
    the edges, the cross product and the division; :attr:`slack`, ten times a bound in the face's edge lengths
    and doubled area); a face whose turned normal lies further than that from the threshold is kept or left
    as :func:`side_grid` would.  Faces nearer to it (few: nearly degenerate ones, and faces within about 1e-10
    of it) get trimesh's normals of their own moved triangles, and where one of those lands within a few
    units in the last place of the threshold, or near trimesh's test for a zero normal, every face is decided
    by trimesh's normals of the whole moved mesh, as :func:`side_grid` does.  So the faces kept are exactly
    :func:`side_grid`'s, in the same order.

    Parameters
    ----------
    vertices : (V, 3) float
        The mesh in its own frame.
    faces : (F, 3) int

    Examples
    --------
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> turn = trimesh.transformations.rotation_matrix(0.3, [1.0, 0.5, 0.0])[:3, :3]
    >>> moved = np.asarray(box.vertices) @ turn.T + [0.1, 0.2, 0.3]
    >>> kept = PoseFaces(box.vertices, box.faces).triangles(moved, turn, "bottom")
    >>> bool(np.array_equal(kept, side_grid(moved, box.faces, "bottom").triangles))
    True
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces)
        triangles = self.vertices[self.faces]
        unit, valid = trimesh.triangles.normals(triangles=triangles)
        self.normals = np.zeros((len(triangles), 3))
        self.normals[valid] = unit
        doubled_area = np.linalg.norm(trimesh.triangles.cross(triangles), axis=1)
        edges = np.linalg.norm(triangles[:, [1, 2, 0]] - triangles, axis=2)
        self._perimeter = edges.sum(axis=1)
        self._square = edges.max(axis=1) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            self._inverse_area = np.where(doubled_area > 1e3 * trimesh.util.TOL_ZERO, 1.0 / doubled_area, np.inf)
        self._reach = float(np.abs(self.vertices).max()) if len(self.vertices) else 0.0

    def slack(self, shift: np.ndarray) -> np.ndarray:
        """Per face, a bound on the distance between its turned normal's z and side_grid's float at a pose with
        this shift (``inf`` for a face too small to tell)."""
        u = _UNIT_ROUNDING
        moved_error = 8.0 * u * (2.0 * self._reach + float(np.abs(shift).max()) + 1.0)  # per moved coordinate
        bound = (8.0 * moved_error * self._perimeter + 64.0 * u * self._square) * self._inverse_area + 64.0 * u
        return 10.0 * bound

    def kept(self, moved: np.ndarray, rotation: np.ndarray, side: str) -> np.ndarray:
        """The indices of the faces :func:`side_grid` keeps for the mesh at ``moved`` (its vertices turned by
        ``rotation`` and shifted), in order."""
        if side not in ("top", "bottom"):
            raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
        moved = np.asarray(moved, dtype=np.float64)
        rotation = np.asarray(rotation, dtype=np.float64)
        shift = moved[0] - rotation @ self.vertices[0] if len(moved) else np.zeros(3)
        turned = self.normals @ rotation[2]
        # the rotation's own rounding (a product of turns is orthogonal only to within its rounding)
        skew = float(np.abs(rotation @ rotation.T - np.eye(3)).max())
        slack = self.slack(shift) + 4.0 * skew
        sign = 1.0 if side == "top" else -1.0
        beyond = sign * turned - _THRESHOLD  # > 0: kept
        keep = beyond > slack
        unsure = np.nonzero(~keep & (beyond >= -slack))[0]
        if len(unsure):
            unit, valid = trimesh.triangles.normals(triangles=moved[self.faces[unsure]])
            normals_z = np.zeros(len(unsure))
            normals_z[valid] = unit[:, 2]
            norms = np.linalg.norm(trimesh.triangles.cross(moved[self.faces[unsure]]), axis=1)
            near_zero = np.abs(norms - trimesh.util.TOL_ZERO) <= 1e-6 * trimesh.util.TOL_ZERO
            near_threshold = np.abs(sign * normals_z - _THRESHOLD) <= 64.0 * _UNIT_ROUNDING * _THRESHOLD
            if np.any(near_zero | near_threshold):  # too close to call from a subset: the whole mesh's normals
                return np.nonzero(_side_pick(moved[self.faces], side))[0]
            keep[unsure] = sign * normals_z > _THRESHOLD
        return np.nonzero(keep)[0]

    def triangles(self, moved: np.ndarray, rotation: np.ndarray, side: str) -> np.ndarray:
        """The triangles of :func:`side_grid` of the mesh at ``moved``, (T, 3, 3): the same ones in the same order."""
        return np.asarray(moved, dtype=np.float64)[self.faces[self.kept(moved, rotation, side)]]


def _side_pick(triangles: np.ndarray, side: str) -> np.ndarray:
    """side_grid's choice of faces: by the unit normals trimesh computes for the triangles (degenerate ones zero)."""
    unit, valid = trimesh.triangles.normals(triangles=triangles)
    normals_z = np.zeros(len(triangles))
    normals_z[valid] = unit[:, 2]
    return normals_z > _THRESHOLD if side == "top" else normals_z < -_THRESHOLD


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
