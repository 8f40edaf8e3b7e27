"""Top-down loading: can the item and the gripper holding it come straight down to the pose?

The paper's swept volume (eqs. 3-4) is ``SV = [0, h] e_z (+) (item u gripper)``:
everything the item and gripper pass through while descending from height
``h`` above the pose.  A body ``B`` blocks the load iff some point of ``B``
lies in the interior of ``SV``, i.e. iff on some vertical line the highest
point of ``B`` is above the lowest point of the item-and-gripper union ``M``:

    blocked  <=>  exists (x, y) in footprint(M):  top_B(x, y) > bottom_M(x, y) + tolerance.

This is why the support under an item never blocks it (it is below ``M``
wherever their footprints overlap), while a shelf above it, or a wall under the
gripper's overhang, does.  Touching is allowed: the relation must hold at a
point and all around it on a circle of radius ``tolerance`` (sampled at eight
points), so a neighbour or a wall flush against the item's side does not
block, and heights must differ by more than ``tolerance``.  ``h`` is taken
above everything in the container, so no body is above the top of ``SV``.

The test is evaluated at the vertices of both meshes plus a grid over the
overlap of the bounding boxes, ``resolution`` apart or finer (at least eight
points across each axis of the overlap); a blocking overlap narrower than the
grid spacing and containing no vertex can be missed.

The item's heights are asked of its mesh turned by its orientation and shifted
(:class:`_Part`), so the triangle grid of an orientation is built once for every
position tried in it; the answers are the placed mesh's up to rounding.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh

from anyorder.model import Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import DEFAULT_TOLERANCE, cached_walls
from anyorder.oracle.geometry import surface_height_bounds, surface_heights

DEFAULT_RESOLUTION = 0.002
SWEEP_MARGIN = 0.05
_MIN_SAMPLES = 8


def sweep_height(container: Container, mesh: trimesh.Trimesh, margin: float = SWEEP_MARGIN) -> float:
    """The paper's safe height ``h``: container height + the mesh's height + margin.

    Examples
    --------
    >>> sweep_height(Container("c", 0.3, 0.2, 0.1), trimesh.creation.box((0.1, 0.1, 0.04)))
    0.19
    """
    return round(float(container.height + mesh.extents[2] + margin), 12)


def swept_volume(mesh: trimesh.Trimesh, height: float) -> trimesh.Trimesh:
    """The exact region a closed mesh passes through when lifted by ``height``.

    ``SV = (mesh + height e_z)  u  prisms of the downward-facing triangles`` --
    a point is swept iff the vertical segment of length ``height`` below it
    meets the mesh, and the lowest point of the mesh on that segment is either
    the segment's lower end or on a downward-facing triangle.  It is returned
    as one mesh of overlapping closed pieces (the lifted mesh and one prism per
    triangle), good for collision tests and display, not a single manifold.

    Examples
    --------
    >>> sv = swept_volume(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), 0.5)
    >>> sv.bounds.round(6).tolist()
    [[0.0, 0.0, 0.0], [0.1, 0.1, 0.6]]
    """
    lifted = mesh.copy()
    lifted.apply_translation([0.0, 0.0, height])
    down = np.asarray(mesh.face_normals)[:, 2] < -1e-12
    tris = np.asarray(mesh.triangles)[down]
    n = len(tris)
    if n == 0:
        return lifted
    up = tris + np.array([0.0, 0.0, height])
    vertices = np.concatenate([tris, up], axis=1).reshape(-1, 3)  # per prism: a b c a' b' c'
    # A downward triangle winds clockwise seen from above, so "outward" of edge
    # a -> b is on its left; faces are wound accordingly.
    local = np.array(
        [[0, 1, 2], [3, 5, 4], [0, 4, 1], [0, 3, 4], [1, 5, 2], [1, 4, 5], [2, 3, 0], [2, 5, 3]], dtype=np.int64
    )
    faces = (local[None, :, :] + 6 * np.arange(n)[:, None, None]).reshape(-1, 3)
    prisms = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    return trimesh.util.concatenate([lifted, prisms])


@dataclass(frozen=True, eq=False)
class _Part:
    """One mesh of the load (the item or its gripper) for vertical-line queries.

    ``mesh`` is in the container frame (bounds and vertices come from it); heights
    are asked of ``frame``, the same surface before the translation ``offset``: an
    item's mesh turned by its orientation, shared by every candidate position in
    that orientation, so that its triangle grid is built once, not per candidate.
    """

    mesh: trimesh.Trimesh
    frame: trimesh.Trimesh
    offset: np.ndarray
    bounds: np.ndarray = field(init=False)  # the mesh's, read once (trimesh checks its data at every access)

    def __post_init__(self) -> None:
        object.__setattr__(self, "bounds", np.asarray(self.mesh.bounds))

    def bottom(self, points: np.ndarray) -> np.ndarray:
        return surface_heights(self.frame, points - self.offset[:2], side="bottom") + self.offset[2]

    def bottom_low(self, points: np.ndarray) -> np.ndarray:
        return surface_height_bounds(self.frame, points - self.offset[:2], side="bottom")[0] + self.offset[2]


_TURNED: OrderedDict[tuple[int, bytes], tuple[trimesh.Trimesh, trimesh.Trimesh]] = OrderedDict()
_TURNED_CACHE_SIZE = 256


def _part(body_or_mesh: PlacedBody | trimesh.Trimesh) -> _Part:
    """A plain mesh answers for itself; a body placed from a shape answers through its turned local mesh."""
    if isinstance(body_or_mesh, trimesh.Trimesh):
        return _Part(body_or_mesh, body_or_mesh, np.zeros(3))
    body = body_or_mesh
    if body.local_mesh is None or body.transform is None:
        return _Part(body.mesh, body.mesh, np.zeros(3))
    matrix = np.asarray(body.transform, dtype=float)
    key = (id(body.local_mesh), matrix[:3, :3].tobytes())
    cached = _TURNED.get(key)
    if cached is None or cached[0] is not body.local_mesh:
        turned = trimesh.Trimesh(np.asarray(body.local_mesh.vertices) @ matrix[:3, :3].T, body.local_mesh.faces,
                                 process=False)
        cached = (body.local_mesh, turned)  # the local mesh is held so that its id is not reused while cached
        _TURNED[key] = cached
        while len(_TURNED) > _TURNED_CACHE_SIZE:
            _TURNED.popitem(last=False)
    _TURNED.move_to_end(key)
    return _Part(body.mesh, cached[1], matrix[:3, 3].copy())


def _lowest(parts: Sequence[_Part], points: np.ndarray) -> np.ndarray:
    """Lowest point of the union above each xy point (``inf`` where none)."""
    low = np.full(len(points), np.inf)
    for part in parts:
        h = part.bottom(points)
        low = np.fmin(low, np.where(np.isnan(h), np.inf, h))
    return low


_RING = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)])


def _bounds_xy(parts: Sequence[_Part]) -> tuple[np.ndarray, np.ndarray]:
    lo = np.min([p.bounds[0][:2] for p in parts], axis=0)
    hi = np.max([p.bounds[1][:2] for p in parts], axis=0)
    return lo, hi


def _blocks(
    parts: Sequence[_Part],
    obstacle: trimesh.Trimesh,
    tolerance: float,
    resolution: float,
) -> bool:
    o_lo, o_hi = np.asarray(obstacle.bounds)
    low = min(float(p.bounds[0][2]) for p in parts)
    if o_hi[2] <= low + tolerance:
        return False
    m_lo, m_hi = _bounds_xy(parts)
    lo = np.maximum(m_lo + tolerance, o_lo[:2])
    hi = np.minimum(m_hi - tolerance, o_hi[:2])
    if np.any(hi <= lo):
        return False
    # At least _MIN_SAMPLES per axis, so narrow overlaps are sampled inside too.
    counts = np.maximum(np.ceil((hi - lo) / resolution).astype(int), _MIN_SAMPLES)
    xs, ys = (lo[k] + (np.arange(counts[k]) + 0.5) * (hi[k] - lo[k]) / counts[k] for k in (0, 1))
    points_list = [np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)]
    points_list.append(np.asarray(obstacle.vertices)[:, :2])
    points_list.extend(np.asarray(p.mesh.vertices)[:, :2] for p in parts)
    points = np.concatenate(points_list)
    points = points[np.all((points >= lo) & (points <= hi), axis=1)]
    # A blocked load usually shows on a few points: try every 16th first, then the rest.
    probe = np.zeros(len(points), dtype=bool)
    probe[::16] = True
    return _blocked_at(parts, obstacle, points[probe], low, tolerance) or _blocked_at(
        parts, obstacle, points[~probe], low, tolerance
    )


def _blocked_at(
    parts: Sequence[_Part], obstacle: trimesh.Trimesh, points: np.ndarray, low: float, tolerance: float
) -> bool:
    """Does the obstacle rise above the load's bottom by more than ``tolerance`` at one of these points (and all
    around it)?"""
    if len(points) == 0:
        return False
    # Bounds first: a point where the obstacle's top cannot rise above the load's bottom cannot block.
    top_high = surface_height_bounds(obstacle, points, side="top")[1]
    bottom_low = np.min([p.bottom_low(points) for p in parts], axis=0)
    points = points[top_high > np.maximum(bottom_low, low) + tolerance]
    if len(points) == 0:
        return False
    top = surface_heights(obstacle, points, side="top")
    with np.errstate(invalid="ignore"):
        candidate = top > low + tolerance
    points, top = points[candidate], top[candidate]
    if len(points) == 0:
        return False
    bottom = _lowest(parts, points)
    hit = top > bottom + tolerance
    points = points[hit]
    if len(points) == 0:
        return False
    # Touching is not blocking: the relation must hold on the whole circle of
    # radius `tolerance` around the point, not just on a shared edge.
    ring = (points[:, None, :] + tolerance * _RING[None, :, :]).reshape(-1, 2)
    with np.errstate(invalid="ignore"):
        ring_hit = surface_heights(obstacle, ring, side="top") > _lowest(parts, ring) + tolerance
    return bool(np.any(ring_hit.reshape(len(points), -1).all(axis=1)))


def loading_obstructions(
    body: PlacedBody,
    gripper_mesh: trimesh.Trimesh | None,
    others: Sequence[PlacedBody],
    container: Container | None,
    tolerance: float = DEFAULT_TOLERANCE,
    resolution: float = DEFAULT_RESOLUTION,
) -> list[str]:
    """What blocks loading ``body`` (held by the gripper) straight down to its pose.

    Parameters
    ----------
    body : PlacedBody
        The item at its final pose.
    gripper_mesh : trimesh.Trimesh or None
        The gripper holding it (:func:`~anyorder.oracle.gripper.gripper_mesh`);
        ``None`` checks the item alone.
    others : sequence of PlacedBody
        Items already in the container.
    container : Container or None
        Its walls (and floor) are checked too; ``None`` skips them.
    tolerance : float
        Metres of allowed touching, horizontally and vertically.
    resolution : float
        Grid spacing of the test, metres.

    Returns
    -------
    list of str
        Ids of blocking items, then blocking wall names
        (``"wall x-"``, ...; see :mod:`anyorder.oracle.collision`); empty
        means loadable.

    Examples
    --------
    >>> import numpy as np
    >>> def body(name, lo, hi):
    ...     mesh = trimesh.creation.box(bounds=[lo, hi])
    ...     return PlacedBody(name, mesh, 1.0, mesh.center_mass)
    >>> item = body("item", [0.05, 0.05, 0.0], [0.1, 0.1, 0.05])
    >>> shelf = body("shelf", [0.0, 0.0, 0.08], [0.2, 0.2, 0.09])
    >>> loading_obstructions(item, None, [shelf], Container("c", 0.3, 0.3, 0.2))
    ['shelf']
    >>> loading_obstructions(item, None, [], Container("c", 0.3, 0.3, 0.2))
    []
    """
    return list(_blockers(body, gripper_mesh, others, container, tolerance, resolution, walls_first=False))


def loading_blocked(
    body: PlacedBody,
    gripper_mesh: trimesh.Trimesh | None,
    others: Sequence[PlacedBody],
    container: Container | None,
    tolerance: float = DEFAULT_TOLERANCE,
    resolution: float = DEFAULT_RESOLUTION,
) -> bool:
    """Whether anything blocks the load: ``bool(loading_obstructions(...))``, stopping at the first obstruction.

    The walls are tried first (a few triangles each), then the items.

    Examples
    --------
    >>> def body(name, lo, hi):
    ...     mesh = trimesh.creation.box(bounds=[lo, hi])
    ...     return PlacedBody(name, mesh, 1.0, mesh.center_mass)
    >>> item = body("item", [0.05, 0.05, 0.0], [0.1, 0.1, 0.05])
    >>> shelf = body("shelf", [0.0, 0.0, 0.08], [0.2, 0.2, 0.09])
    >>> loading_blocked(item, None, [shelf], Container("c", 0.3, 0.3, 0.2)), loading_blocked(item, None, [], None)
    (True, False)
    """
    return any(True for _ in _blockers(body, gripper_mesh, others, container, tolerance, resolution, walls_first=True))


def _blockers(body: PlacedBody, gripper_mesh: trimesh.Trimesh | None, others: Sequence[PlacedBody],
              container: Container | None, tolerance: float, resolution: float, walls_first: bool) -> Iterator[str]:
    """The ids of blocking items and the names of blocking walls, lazily, walls first or last."""
    parts = [_part(body)] if gripper_mesh is None else [_part(body), _part(gripper_mesh)]
    items = (o.id for o in others if o.id != body.id and _blocks(parts, o.mesh, tolerance, resolution))
    walls = (name for name, wall in (cached_walls(container) if container is not None else ())
             if _blocks(parts, wall, tolerance, resolution))
    return itertools.chain(walls, items) if walls_first else itertools.chain(items, walls)


def blocks_loading(
    earlier: PlacedBody,
    later: PlacedBody,
    later_gripper: trimesh.Trimesh | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    resolution: float = DEFAULT_RESOLUTION,
) -> bool:
    """Does ``earlier`` being in place block the top-down load of ``later`` (and its gripper)?

    The pairwise test behind a CDG edge ``later -> earlier``: if it is true,
    ``later`` must be packed first.

    Examples
    --------
    >>> def body(name, lo, hi):
    ...     mesh = trimesh.creation.box(bounds=[lo, hi])
    ...     return PlacedBody(name, mesh, 1.0, mesh.center_mass)
    >>> low = body("low", [0, 0, 0], [0.1, 0.1, 0.05])
    >>> high = body("high", [0, 0, 0.05], [0.1, 0.1, 0.1])
    >>> blocks_loading(low, high), blocks_loading(high, low)
    (False, True)
    """
    return bool(loading_obstructions(later, later_gripper, [earlier], None, tolerance, resolution))
