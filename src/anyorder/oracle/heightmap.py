"""Heightmaps of the container and of oriented items, and placement over every position at once.

The container's floor is cut into square cells of side ``resolution``; cell
``(i, j)`` covers ``[i r, (i+1) r] x [j r, (j+1) r]``.  Three maps live on this grid:

* the container map ``heights[i, j]``: the **highest** surface point of any placed
  item over the whole cell (0 for the bare floor);
* an oriented item's ``bottom[a, b]``: the **lowest** surface point of the item
  over the whole cell, measured from the bottom of its bounding box (``+inf``
  where the item has no surface);
* its ``top[a, b]``: the highest surface point over the cell (``-inf`` where empty).

Rasterisation is conservative: every downward-facing triangle counts for every
cell its footprint overlaps (separating-axis test) with a lower bound of its
height over that cell for ``bottom``, and every upward-facing one with an upper
bound for ``top`` (see :func:`rasterize`).  So when an item rests where :meth:`Heightmap.resting_heights` says, each
of its surface points lies above every surface point already in the same cell:
heightmap placements never interpenetrate each other or the floor.

An item is placed with the corner of its bounding box on a cell corner, so
its cells align with the container's: position ``(i, j)`` puts its cell ``(a, b)``
over the container's cell ``(i + a, j + b)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from anyorder.disk_cache import load_arrays, mesh_cache_file, save_arrays
from anyorder.errors import InputError
from anyorder.limits import DEFAULT_RESOLUTION, check_grid
from anyorder.model import Container

# Overlaps thinner than this count as touching, not covering: a face lying exactly on
# a cell boundary must not spill into the neighbouring cell.  It is far below any
# penetration tolerance the checks use.
_SLIVER = 1e-7


def _min3(a: np.ndarray) -> np.ndarray:
    """Minimum over the 3 columns of ``(m, 3)`` (much faster than ``min(axis=1)`` for so few)."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _overlaps(tris_xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Separating-axis test: does each triangle ``(m, 3, 2)`` overlap box ``[lo, hi]`` (``(m, 2)``)?

    Overlaps thinner than ``_SLIVER`` along an axis do not count.
    """
    xs, ys = tris_xy[:, :, 0], tris_xy[:, :, 1]
    inside = (_max3(xs) > lo[:, 0] + _SLIVER) & (_min3(xs) < hi[:, 0] - _SLIVER)
    inside &= (_max3(ys) > lo[:, 1] + _SLIVER) & (_min3(ys) < hi[:, 1] - _SLIVER)
    centre = (lo + hi) / 2
    half = (hi[:, 0] - lo[:, 0]) / 2
    for k in range(3):
        px, py = xs[:, k], ys[:, k]
        qx, qy = xs[:, (k + 1) % 3], ys[:, (k + 1) % 3]
        nx, ny = qy - py, px - qx
        length = np.hypot(nx, ny)
        usable = length > 1e-15
        safe = np.where(usable, length, 1.0)
        nx, ny = nx / safe, ny / safe
        # the triangle's projection on the edge normal vs the square's (centre +- half (|nx| + |ny|))
        proj = xs * nx[:, None] + ys * ny[:, None]
        box_mid = centre[:, 0] * nx + centre[:, 1] * ny
        box_half = half * (np.abs(nx) + np.abs(ny))
        separated = (_max3(proj) <= box_mid - box_half + _SLIVER) | (_min3(proj) >= box_mid + box_half - _SLIVER)
        inside &= ~(separated & usable)
    return inside


def _cell_bounds(
    tris: np.ndarray, normal: np.ndarray, resolution: float, shape: tuple[int, int], lowest: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Flat cell indices and a height bound for every (triangle, overlapped cell) pair.

    The bound is the larger of the triangle's lowest vertex and its plane's lowest
    value at the cell corners (``lowest``), or the smaller of its highest vertex
    and the plane's highest corner value: the triangle's heights over the cell
    lie between them.
    """
    xy = tris[:, :, :2]
    xy_min = np.c_[_min3(xy[:, :, 0]), _min3(xy[:, :, 1])]
    xy_max = np.c_[_max3(xy[:, :, 0]), _max3(xy[:, :, 1])]
    first = np.maximum(np.floor(xy_min / resolution + _SLIVER / resolution).astype(np.int64), 0)
    last = np.ceil(xy_max / resolution - _SLIVER / resolution).astype(np.int64) - 1
    last = np.minimum(last, np.array(shape) - 1)
    span = np.maximum(last - first + 1, 0)
    counts = span[:, 0] * span[:, 1]
    owner = np.repeat(np.arange(len(tris)), counts)
    local = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    cell = first[owner] + np.c_[local // span[owner, 1], local % span[owner, 1]]
    lo = cell * resolution
    hit = _overlaps(xy[owner], lo, lo + resolution)
    owner, cell, lo = owner[hit], cell[hit], lo[hit]
    # the triangle's plane z = z0 - (nx (x - x0) + ny (y - y0)) / nz, at the cell's corners
    origin, n = tris[owner, 0], normal[owner]
    gx, gy = -n[:, 0] / n[:, 2], -n[:, 1] / n[:, 2]
    base = origin[:, 2] + gx * (lo[:, 0] - origin[:, 0]) + gy * (lo[:, 1] - origin[:, 1])
    reach_x, reach_y = gx * resolution, gy * resolution
    zs = tris[:, :, 2]
    if lowest:
        bound = np.maximum(_min3(zs)[owner], base + np.minimum(reach_x, 0.0) + np.minimum(reach_y, 0.0))
    else:
        bound = np.minimum(_max3(zs)[owner], base + np.maximum(reach_x, 0.0) + np.maximum(reach_y, 0.0))
    return cell[:, 0] * shape[1] + cell[:, 1], bound


def rasterize(
    vertices: np.ndarray, faces: np.ndarray, resolution: float, shape: tuple[int, int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell lowest and highest surface point of a closed triangle mesh (conservative bounds).

    Seen from below, a closed surface shows only its downward-facing triangles,
    and from above only its upward-facing ones; so ``low`` comes from the former
    and ``high`` from the latter.  Every such triangle counts for each cell its
    footprint overlaps (separating-axis test) with a bound of its height over
    that cell (see :func:`_cell_bounds`).  The winding may be inward or outward.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions; x and y are measured from the grid's corner.
    faces : (m, 3) int
        Triangles of a closed, consistently wound surface.
    resolution : float
        Cell side, metres.
    shape : (int, int), optional
        Grid size; by default just large enough for the mesh.  Parts of the mesh
        outside the grid are ignored.

    Returns
    -------
    low, high : (nx, ny) float
        At most the lowest / at least the highest z over each cell (``+inf`` /
        ``-inf`` where nothing is).

    Examples
    --------
    >>> box = trimesh.creation.box((0.02, 0.01, 0.03))
    >>> low, high = rasterize(box.vertices - box.bounds[0], box.faces, 0.005)
    >>> low.shape, float(low.max()), float(high.min())
    ((4, 2), 0.0, 0.03)
    """
    if not resolution > 0:
        raise InputError(f"the heightmap resolution must be positive, got {resolution!r}")
    vertices = np.asarray(vertices, dtype=float)
    tris = vertices[np.asarray(faces, dtype=np.int64)]
    if shape is None:
        extent = np.ceil(vertices[:, :2].max(axis=0) / resolution - _SLIVER / resolution)
        shape = (max(int(extent[0]), 1), max(int(extent[1]), 1))
    check_grid(shape[0] * resolution, shape[1] * resolution, resolution, "an item")
    low = np.full(shape, np.inf)
    high = np.full(shape, -np.inf)
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    if np.einsum("ij,ij->", tris[:, 0], normal) < 0:  # inward winding: flip to outward
        normal = -normal
    down, up = normal[:, 2] < 0.0, normal[:, 2] > 0.0
    flat, bound = _cell_bounds(tris[down], normal[down], resolution, shape, lowest=True)
    np.minimum.at(low.reshape(-1), flat, bound)
    flat, bound = _cell_bounds(tris[up], normal[up], resolution, shape, lowest=False)
    np.maximum.at(high.reshape(-1), flat, bound)
    return low, high


@dataclass(frozen=True, eq=False)
class OrientedMaps:
    """An item in one orientation, rasterised for heightmap placement.

    Attributes
    ----------
    rotation : (3, 3) float
        Item frame to container frame.
    shift : (3,) float
        Added to the rotated mesh so its bounding box starts at the origin.
    extents : (3,) float
        Size of the rotated bounding box.
    bottom, top : (na, nb) float
        Lowest / highest surface over each cell, from the box's bottom (``+inf`` /
        ``-inf`` where empty).
    resolution : float
        Cell side, metres.
    """

    rotation: np.ndarray
    shift: np.ndarray
    extents: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    resolution: float

    @property
    def footprint(self) -> np.ndarray:
        """(na, nb) bool, the cells the item covers."""
        return np.isfinite(self.bottom)

    @property
    def cell_shape(self) -> tuple[int, int]:
        """``(na, nb)``, the item's size in cells."""
        return self.bottom.shape  # type: ignore[return-value]


def oriented_maps(mesh: trimesh.Trimesh, rotation: np.ndarray, resolution: float = DEFAULT_RESOLUTION) -> OrientedMaps:
    """Rasterise ``mesh`` (item frame) turned by ``rotation``.

    Examples
    --------
    >>> box = trimesh.creation.box((0.02, 0.01, 0.03))
    >>> m = oriented_maps(box, np.eye(3), 0.005)
    >>> m.cell_shape, m.extents.round(3).tolist()
    ((4, 2), [0.02, 0.01, 0.03])
    """
    rotation = np.asarray(rotation, dtype=float)
    turned = np.asarray(mesh.vertices) @ rotation.T
    shift = -turned.min(axis=0)
    local = turned + shift
    bottom, top = rasterize(local, mesh.faces, resolution)
    return OrientedMaps(rotation, shift, local.max(axis=0), bottom, top, resolution)


def cached_oriented_maps(
    mesh: trimesh.Trimesh, rotations: "list[np.ndarray] | tuple[np.ndarray, ...]", resolution: float = DEFAULT_RESOLUTION
) -> list[OrientedMaps]:
    """:func:`oriented_maps` of ``mesh`` in each of ``rotations``, kept on disk (:mod:`anyorder.disk_cache`).

    Rasterising a scan's orientations takes about a CPU second per item and depends on the mesh's
    vertices and faces, the rotations and the resolution alone, so the maps are kept under
    ``$ANYORDER_CACHE/maps``, named by a hash of all of them; an ``.npz`` file holds float64 arrays
    exactly, so a map read back is the one computed, float for float.  Each map's ``rotation`` is the
    array given (as :func:`oriented_maps` keeps it).

    Examples
    --------
    >>> import os, tempfile
    >>> previous = os.environ.get("ANYORDER_CACHE")
    >>> os.environ["ANYORDER_CACHE"] = tempfile.mkdtemp()
    >>> box = trimesh.creation.box((0.02, 0.01, 0.03))
    >>> first = cached_oriented_maps(box, [np.eye(3)], 0.005)  # computed and kept
    >>> again = cached_oriented_maps(box, [np.eye(3)], 0.005)  # read back
    >>> bool(np.array_equal(first[0].bottom, again[0].bottom)), again[0].cell_shape
    (True, (4, 2))
    >>> _ = os.environ.pop("ANYORDER_CACHE") if previous is None else os.environ.update(ANYORDER_CACHE=previous)
    """
    rotations = [np.asarray(r, dtype=float) for r in rotations]
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    stacked = np.ascontiguousarray(np.reshape(rotations, (-1, 3, 3)), dtype=np.float64)
    settings = f"maps/1/{float(resolution)!r}/{_SLIVER!r}/{vertices.shape}/{faces.shape}/{len(rotations)}"
    path = mesh_cache_file("maps", vertices, faces, settings, stacked)
    data = load_arrays(path)
    if data is not None and len(data.get("shifts", ())) == len(rotations):
        return [
            OrientedMaps(r, data["shifts"][k], data["extents"][k], data[f"bottom{k}"], data[f"top{k}"], float(resolution))
            for k, r in enumerate(rotations)
        ]
    maps = [oriented_maps(mesh, r, resolution) for r in rotations]
    save_arrays(path, shifts=np.array([m.shift for m in maps]).reshape(-1, 3),
                extents=np.array([m.extents for m in maps]).reshape(-1, 3),
                **{f"bottom{k}": m.bottom for k, m in enumerate(maps)}, **{f"top{k}": m.top for k, m in enumerate(maps)})
    return maps


# the shifted windows of resting_heights gathered at once, in elements (8 MB of float64)
_WINDOW_ELEMENTS = 1 << 20


def _edge_padded(heights: np.ndarray, pad_x: int, pad_y: int) -> np.ndarray:
    """``np.pad(heights, ((0, pad_x), (0, pad_y)), mode="edge")`` (the same values), or ``heights`` itself
    when nothing is padded."""
    if not (pad_x or pad_y):
        return heights
    nx, ny = heights.shape
    out = np.empty((nx + pad_x, ny + pad_y))
    out[:nx, :ny] = heights
    out[nx:, :ny] = heights[-1:, :]
    out[:, ny:] = out[:, ny - 1 : ny]
    return out


class Heightmap:
    """The container's heightmap: highest occupied point over each cell.

    Parameters
    ----------
    container : Container
        Inner space ``[0, L] x [0, W] x [0, H]``.
    resolution : float
        Cell side, metres.

    Examples
    --------
    >>> hm = Heightmap(Container("c", 0.04, 0.02, 0.05), 0.005)
    >>> box = oriented_maps(trimesh.creation.box((0.02, 0.01, 0.01)), np.eye(3), 0.005)
    >>> z = hm.resting_heights(box)
    >>> z.shape, float(z[0, 0])
    ((5, 3), 0.0)
    >>> hm.place(box, 0, 0, 0.0)
    >>> float(hm.resting_heights(box)[1, 0]), float(hm.resting_heights(box)[4, 2])
    (0.01, 0.0)
    """

    def __init__(self, container: Container, resolution: float = DEFAULT_RESOLUTION) -> None:
        if not resolution > 0:
            raise InputError(f"the heightmap resolution must be positive, got {resolution!r}")
        self.container = container
        self.resolution = float(resolution)
        check_grid(container.length, container.width, resolution, f"container {container.name!r}")
        nx = max(int(np.ceil(container.length / resolution - 1e-9)), 1)
        ny = max(int(np.ceil(container.width / resolution - 1e-9)), 1)
        self.heights = np.zeros((nx, ny))

    def copy(self) -> Heightmap:
        """An independent copy."""
        other = Heightmap.__new__(Heightmap)
        other.container, other.resolution, other.heights = self.container, self.resolution, self.heights.copy()
        return other

    def add_mesh(self, mesh: trimesh.Trimesh) -> None:
        """Raise the map to cover a mesh already in the container frame (a fixed item)."""
        _, high = rasterize(np.asarray(mesh.vertices), mesh.faces, self.resolution, self.heights.shape)
        np.maximum(self.heights, high, out=self.heights)

    def position_counts(self, maps: OrientedMaps) -> tuple[int, int]:
        """How many cell offsets along x and y keep the item inside the walls (may be 0)."""
        c = self.container
        count_x = int(np.floor((c.length - maps.extents[0]) / self.resolution + 1e-9)) + 1
        count_y = int(np.floor((c.width - maps.extents[1]) / self.resolution + 1e-9)) + 1
        return max(count_x, 0), max(count_y, 0)

    def resting_heights(self, maps: OrientedMaps, pool: int = 1, grids: dict | None = None) -> np.ndarray:
        """Where the item's box bottom comes to rest at every position, dropped from above.

        Parameters
        ----------
        maps : OrientedMaps
        pool : int
            1 for the exact answer.  With ``pool = p > 1`` the item's bottom map is
            min-pooled over p x p blocks and the container map max-pooled over
            p x p windows, which is about p^2 times faster and never lower than
            the exact answer (safe, at most a block's slope higher); refine chosen
            positions with :meth:`resting_height_at`.
        grids : dict, optional
            Where the padded and pooled container maps are kept for the next orientations asked on the
            same map (they depend on the map, the pool and the padding alone): a dict the caller gives
            for as long as the heights do not change (one scoring pass); the answers are the same.

        Returns
        -------
        (I, J) float
            ``z[i, j]`` = max over the item's cells of ``heights - bottom``; ``+inf``
            where the item would stick out of the top.  ``I, J`` are
            :meth:`position_counts` (an empty array when the item is too big).
        """
        count_x, count_y = self.position_counts(maps)
        if count_x == 0 or count_y == 0:
            return np.full((count_x, count_y), np.inf)
        if pool < 1:
            raise InputError(f"pool must be at least 1, got {pool!r}")
        na, nb = maps.cell_shape
        # Windows may reach past the grid (a partial last cell, or a pooled block's
        # overhang): pad with the edge values so every window exists.
        pad_x = max(count_x - 1 + na + pool - 1 - self.heights.shape[0], 0)
        pad_y = max(count_y - 1 + nb + pool - 1 - self.heights.shape[1], 0)
        grid = None if grids is None else grids.get((pool, pad_x, pad_y))
        if grid is None:
            grid = _edge_padded(self.heights, pad_x, pad_y)
            if pool > 1:
                pooled = grid.copy()
                for d in range(pool):
                    for e in range(pool):
                        if d or e:
                            np.maximum(pooled[: grid.shape[0] - d, : grid.shape[1] - e], grid[d:, e:],
                                       out=pooled[: grid.shape[0] - d, : grid.shape[1] - e])
                grid = pooled
            if grids is not None:
                grids[(pool, pad_x, pad_y)] = grid
        bottom = maps.bottom
        if pool > 1:
            blocks_a, blocks_b = -(-na // pool), -(-nb // pool)
            padded = np.full((blocks_a * pool, blocks_b * pool), np.inf)
            padded[:na, :nb] = bottom
            block_min = padded.reshape(blocks_a, pool, blocks_b, pool).min(axis=(1, 3))
            bottom = np.full((blocks_a * pool - pool + 1, blocks_b * pool - pool + 1), np.inf)
            bottom[::pool, ::pool] = block_min
        # z[i, j] = max over the footprint cells (a, b) of grid[i + a, j + b] - bottom[a, b] (pooled bottoms
        # have one finite cell per block): the shifted windows of the cells, a chunk at a time, each less its
        # cell's bottom and the greatest taken (a maximum is exact in any order: the floats of one shifted
        # maximum per cell)
        cells = np.argwhere(np.isfinite(bottom))
        windows = np.lib.stride_tricks.sliding_window_view(grid, (count_x, count_y))
        z = np.full((count_x, count_y), -np.inf)
        chunk = max(_WINDOW_ELEMENTS // (count_x * count_y), 1)
        for first in range(0, len(cells), chunk):
            a, b = cells[first : first + chunk, 0], cells[first : first + chunk, 1]
            shifted = windows[a, b]
            shifted -= bottom[a, b][:, None, None]
            np.maximum(z, shifted.max(axis=0), out=z)
        np.maximum(z, 0.0, out=z)
        z[z + maps.extents[2] > self.container.height + 1e-9] = np.inf
        return z

    def resting_height_at(self, maps: OrientedMaps, i: int, j: int) -> float:
        """The exact resting height at one position (``+inf`` if it sticks out of the top).

        Examples
        --------
        >>> hm = Heightmap(Container("c", 0.04, 0.02, 0.05), 0.005)
        >>> box = oriented_maps(trimesh.creation.box((0.02, 0.01, 0.01)), np.eye(3), 0.005)
        >>> hm.place(box, 0, 0, 0.0)
        >>> hm.resting_height_at(box, 3, 0), hm.resting_height_at(box, 4, 0)
        (0.01, 0.0)
        """
        sx, sy = self.window(maps, i, j)
        bottom = maps.bottom[: sx.stop - sx.start, : sy.stop - sy.start]
        z = max(float(np.max(self.heights[sx, sy] - bottom)), 0.0)
        return z if z + maps.extents[2] <= self.container.height + 1e-9 else float("inf")

    def window(self, maps: OrientedMaps, i: int, j: int) -> tuple[slice, slice]:
        """The container cells under the item's cells at position ``(i, j)`` (clipped to the grid)."""
        na, nb = maps.cell_shape
        return slice(i, min(i + na, self.heights.shape[0])), slice(j, min(j + nb, self.heights.shape[1]))

    def raised(self, maps: OrientedMaps, i: int, j: int, z: float) -> np.ndarray:
        """The heights of :meth:`window` after placing the item there (the map is unchanged)."""
        sx, sy = self.window(maps, i, j)
        top = maps.top[: sx.stop - sx.start, : sy.stop - sy.start]
        return np.maximum(self.heights[sx, sy], z + top)

    def place(self, maps: OrientedMaps, i: int, j: int, z: float) -> None:
        """Record the item at position ``(i, j)`` with its box bottom at height ``z``."""
        sx, sy = self.window(maps, i, j)
        self.heights[sx, sy] = self.raised(maps, i, j, z)

    def translation(self, maps: OrientedMaps, i: int, j: int, z: float) -> np.ndarray:
        """(3,) float, the pose translation that puts the item at ``(i, j)``, bottom at ``z``."""
        return np.array([i * self.resolution, j * self.resolution, z]) + maps.shift
