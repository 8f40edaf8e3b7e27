"""Item shapes: solid meshes centred on their centre of mass, resting poses, placement.

An :class:`ItemShape` is what the oracle knows of one item: a closed triangle
mesh in a local frame whose origin is the centre of mass, the mass, and the
rotations under which the item rests stably on a horizontal plane.
:func:`place` puts a shape at a pose in the container frame
(see :mod:`anyorder.oracle.bodies`).

Mesh preparation (:func:`prepare_mesh`) is one fixed pipeline so that every
check sees the same solid:

1. reject empty or non-finite meshes;
2. a mesh that is not a closed, consistently oriented volume is repaired
   (merge vertices, drop degenerate faces, fill holes, fix normals); if that
   fails it is replaced by its convex hull, which contains the true solid, so
   collision and loading checks stay on the safe side;
3. meshes with more than ``max_faces`` faces (the YCB scans have 16384) are
   decimated by quadric edge collapse (``fast-simplification``) when the result
   is still a closed volume within 2 % of the original volume; otherwise the
   full mesh is kept;
4. the mesh is translated so that its centre of mass is the origin.

:func:`surface_heights` gives the upper or lower envelope of a mesh along
vertical lines (a z-buffer), which the loading check and grasp search use; the
triangles of each mesh are bucketed once (:mod:`anyorder.oracle.triangle_grid`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh

from anyorder.disk_cache import load_arrays, mesh_cache_file, save_arrays
from anyorder.errors import InputError
from anyorder.model import Item, Pose
from anyorder.oracle.base import CONTACT_TOLERANCE
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.triangle_grid import TriangleGrid, fresh_envelope, mesh_grid, side_grid

MAX_FACES = 3000
MAX_RESTING_POSES = 4
# A resting pose's centre of mass must project this far (metres) inside the facet it stands on.
RESTING_MARGIN = 0.001
_DECIMATION_TARGETS = (3000, 5000)
_SNAP = 1e-9


# --- mesh preparation -------------------------------------------------------


def _is_solid(mesh: trimesh.Trimesh) -> bool:
    if not (len(mesh.faces) and mesh.is_watertight and mesh.is_winding_consistent):
        return False
    with np.errstate(divide="ignore", invalid="ignore"):
        return bool(mesh.volume > 0)


def _repaired(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    out = mesh.copy()
    out.merge_vertices()
    out.update_faces(out.nondegenerate_faces())
    out.update_faces(out.unique_faces())
    out.remove_unreferenced_vertices()
    trimesh.repair.fill_holes(out)
    if not out.is_winding_consistent or out.volume <= 0:
        trimesh.repair.fix_normals(out)
    return out


def _without_folded_pairs(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Drop faces that occur more than once on the same vertices (collapsed sheets)."""
    groups = trimesh.grouping.group_rows(np.sort(mesh.faces, axis=1), require_count=None)
    keep = np.ones(len(mesh.faces), dtype=bool)
    for group in groups:
        if len(group) > 1:
            keep[group] = False
    out = mesh.copy()
    out.update_faces(keep)
    out.remove_unreferenced_vertices()
    return out


def _decimated(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    if len(mesh.faces) <= max_faces:
        return mesh
    for target in sorted({max_faces, *(t for t in _DECIMATION_TARGETS if t > max_faces)}):
        if target >= len(mesh.faces):
            break
        try:
            small = mesh.simplify_quadric_decimation(face_count=target)
        except (ImportError, ValueError):
            return mesh
        if not _is_solid(small):
            small = _without_folded_pairs(small)
        if _is_solid(small) and abs(small.volume - mesh.volume) <= 0.02 * mesh.volume:
            return small
    return mesh


def prepare_mesh(mesh: trimesh.Trimesh, name: str, max_faces: int = MAX_FACES) -> trimesh.Trimesh:
    """Turn any triangle mesh into the closed solid the oracle works with.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The raw surface, metres.  It is not modified.
    name : str
        Named in warnings and error messages (an item id or a source).
    max_faces : int
        Decimate larger meshes towards this many faces when that keeps a closed
        volume.

    Returns
    -------
    trimesh.Trimesh
        A watertight, consistently wound mesh of positive volume, in the same
        frame as the input (not yet centred).

    Raises
    ------
    InputError
        If the mesh has no faces, non-finite vertices or no volume.

    Warns
    -----
    UserWarning
        When the mesh was not closed and had to be repaired or replaced by its
        convex hull (the message names ``name``).

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((0.1, 0.2, 0.3))
    >>> round(float(prepare_mesh(box, "brick").volume), 6)
    0.006
    """
    # trimesh divides by the volume of flat meshes; those are rejected below anyway.
    with np.errstate(divide="ignore", invalid="ignore"):
        return _prepare(mesh, name, max_faces)


def _prepare(mesh: trimesh.Trimesh, name: str, max_faces: int) -> trimesh.Trimesh:
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if len(faces) == 0 or len(vertices) < 4:
        raise InputError(f"the mesh of {name} has no faces")
    if not np.all(np.isfinite(vertices)):
        raise InputError(f"the mesh of {name} has non-finite vertex coordinates")
    work = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    if not _is_solid(work):
        repaired = _repaired(work)
        if _is_solid(repaired):
            warnings.warn(f"the mesh of {name} was not closed; repaired it (holes filled)", stacklevel=4)
            work = repaired
        else:
            try:
                hull = work.convex_hull
            except Exception:  # qhull rejects flat or collinear point sets
                raise InputError(f"the mesh of {name} is degenerate (it has no volume)") from None
            if not _is_solid(hull) or hull.volume < 1e-12:
                raise InputError(f"the mesh of {name} is degenerate (it has no volume)")
            warnings.warn(f"the mesh of {name} was not closed; replaced it by its convex hull", stacklevel=4)
            work = hull
    if work.volume < 1e-12:
        raise InputError(f"the mesh of {name} is degenerate (it has no volume)")
    return _decimated(work, max_faces)


# --- rotations ----------------------------------------------------------------


def yaw_matrix(angle: float) -> np.ndarray:
    """(3, 3) float, the rotation by ``angle`` radians about the vertical axis.

    Examples
    --------
    >>> import numpy as np
    >>> np.round(yaw_matrix(np.pi / 2) @ [1.0, 0.0, 0.0], 9).tolist()
    [0.0, 1.0, 0.0]
    """
    c, s = np.cos(angle), np.sin(angle)
    return _snapped(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


def _snapped(rotation: np.ndarray) -> np.ndarray:
    """Round entries within 1e-9 of -1, 0 or 1 so axis-aligned poses are exact."""
    out = np.array(rotation, dtype=float)
    for value in (-1.0, 0.0, 1.0):
        out[np.abs(out - value) < _SNAP] = value
    return out + 0.0  # no negative zeros


def _vertex_key(vertices: np.ndarray) -> bytes:
    """A hashable fingerprint of a vertex set (order-free, rounded to a micrometre)."""
    rounded = np.round(vertices, 6) + 0.0
    rows = np.unique(rounded, axis=0)
    return rows.tobytes()


def _yaw_signature(vertices: np.ndarray) -> bytes:
    """A fingerprint unchanged by turns about the vertical axis: sorted (z, radius) pairs."""
    pairs = np.round(np.c_[vertices[:, 2], np.hypot(vertices[:, 0], vertices[:, 1])], 6) + 0.0
    return np.unique(pairs, axis=0).tobytes()


def _yaw_equivalent(a: np.ndarray, b: np.ndarray) -> bool:
    """True iff vertex set ``b`` is vertex set ``a`` turned about the vertical axis."""
    if len(a) != len(b):
        return False
    sig_a = np.round(np.c_[a[:, 2], np.hypot(a[:, 0], a[:, 1])], 6) + 0.0
    sig_b = np.round(np.c_[b[:, 2], np.hypot(b[:, 0], b[:, 1])], 6) + 0.0
    if np.unique(sig_a, axis=0).tobytes() != np.unique(sig_b, axis=0).tobytes():
        return False
    key_b = _vertex_key(b)
    radius = np.hypot(a[:, 0], a[:, 1])
    pivot = a[int(np.argmax(radius))]
    if radius.max() < 1e-9:
        return _vertex_key(a) == key_b
    same = np.all(np.abs(sig_b - np.round([pivot[2], np.hypot(pivot[0], pivot[1])], 6)) < 1e-9, axis=1)
    for target in b[same]:
        angle = np.arctan2(target[1], target[0]) - np.arctan2(pivot[1], pivot[0])
        if _vertex_key(a @ yaw_matrix(angle).T) == key_b:
            return True
    return False


def hull_ring(points: np.ndarray) -> list[int]:
    """Indices of the 2-D convex hull, counter-clockwise; two ends for collinear points, one for coincident.

    Examples
    --------
    >>> hull_ring(np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [0.0, 1.0]]))
    [0, 1, 3]
    >>> hull_ring(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    [0, 2]
    """
    from scipy.spatial import ConvexHull, QhullError

    centred = points - points.mean(axis=0)
    scale = float(np.abs(centred).max(initial=0.0))
    if len(points) >= 3 and scale > 0.0:
        try:
            return [int(i) for i in ConvexHull(points).vertices]
        except QhullError:
            pass  # collinear: the two ends below
    if scale <= 1e-12:
        return [0]
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    along = centred @ axes[0]
    return [int(np.argmin(along)), int(np.argmax(along))]


def support_margin(points_xy: np.ndarray, centre: Sequence[float]) -> tuple[float, np.ndarray, tuple[int, ...]]:
    """How far a point lies inside the convex hull of support points, seen from above.

    Parameters
    ----------
    points_xy : (k, 2) float
        The support points (k >= 1).
    centre : (2,) float
        Typically the centre of mass.

    Returns
    -------
    margin : float
        The distance from ``centre`` to the hull's border, positive inside and
        negative outside (a hull of one point or a segment has no inside).
    nearest : (2,) float
        The border point nearest ``centre``.
    feature : tuple of int
        Where that point lies: one index (a hull vertex) or two (the ends of a hull edge).

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> margin, nearest, feature = support_margin(square, [0.5, 0.25])
    >>> round(margin, 6), nearest.tolist(), sorted(feature)
    (0.25, [0.5, 0.0], [0, 1])
    >>> round(support_margin(square, [2.0, 2.0])[0], 6), support_margin(square, [2.0, 2.0])[2]
    (-1.414214, (2,))
    """
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    c = np.asarray(centre, dtype=float)[:2]
    ring = hull_ring(points)
    if len(ring) == 1:
        return -float(np.linalg.norm(c - points[ring[0]])), points[ring[0]].copy(), (ring[0],)
    start = points[ring]
    end = points[np.roll(ring, -1)]
    edge = end - start
    length2 = np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-300)
    s = np.clip(np.einsum("ij,ij->i", c - start, edge) / length2, 0.0, 1.0)
    closest = start + s[:, None] * edge
    distance = np.linalg.norm(c - closest, axis=1)
    k = int(np.argmin(distance))
    cross = edge[:, 0] * (c - start)[:, 1] - edge[:, 1] * (c - start)[:, 0]
    inside = len(ring) >= 3 and bool(np.all(cross >= 0.0))
    after = ring[(k + 1) % len(ring)]
    feature = (ring[k],) if s[k] <= 1e-9 else (after,) if s[k] >= 1.0 - 1e-9 else (ring[k], after)
    return (float(distance[k]) if inside else -float(distance[k])), closest[k], feature


def _resting_margin(vertices: np.ndarray, transform: np.ndarray) -> float:
    """How far (metres) the centre of mass projects inside the support face of a resting pose.

    ``vertices`` are the hull's, ``transform`` sets the hull on ``z = 0`` with the
    centre of mass (the origin) at ``transform[:3, 3]``; negative outside.  The
    face is every hull vertex within the contact tolerance of the plane: on a
    scan, nearly coplanar facets all touch the plane within it, and the item
    rocks between them without tipping.
    """
    turned = vertices @ transform[:3, :3].T + transform[:3, 3]
    foot = turned[turned[:, 2] <= turned[:, 2].min() + CONTACT_TOLERANCE, :2]
    return support_margin(foot, transform[:2, 3])[0]


def resting_rotations(
    mesh: trimesh.Trimesh, limit: int = MAX_RESTING_POSES
) -> tuple[tuple[np.ndarray, ...], tuple[float, ...]]:
    """The stable resting rotations of a centred mesh, most probable first.

    Poses that differ only by a turn about the vertical axis (a box upside
    down, a cylinder rolled on its side) are merged and their probabilities
    added.  The poses come from the solid's exact convex hull (no coarsening:
    on a ball-like scan the lowest point must lie on the centre of mass's
    vertical, or the ball rolls), and a pose is kept only if its centre of mass
    projects at least ``RESTING_MARGIN`` inside the face it stands on (the hull
    vertices within the contact tolerance of the plane, so that nearly coplanar
    facets of a scan count as one face); an item
    none of whose poses has that margin (a ball) keeps its poses of largest
    margin, and must then be stopped by what it touches when placed.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A closed mesh with its centre of mass at the origin.
    limit : int
        Keep at most this many poses.

    Returns
    -------
    rotations : tuple of (3, 3) float
    probabilities : tuple of float
        Of resting in each pose when dropped at random (they sum to at most 1).

    Examples
    --------
    >>> import trimesh
    >>> rots, probs = resting_rotations(trimesh.creation.box((0.3, 0.2, 0.1)))
    >>> len(rots)
    3
    """
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    # Seconds on a scan's exact hull, and a function of the solid and these settings alone: kept on disk.
    settings = f"resting/1/{limit}/{CONTACT_TOLERANCE!r}/{RESTING_MARGIN!r}/{trimesh.__version__}/{vertices.shape}"
    cached = mesh_cache_file("resting", vertices, faces, settings)
    data = load_arrays(cached)
    if data is not None:
        return tuple(data["rotations"]), tuple(float(p) for p in data["probabilities"])
    rotations, probabilities = _resting_rotations(mesh, limit)
    save_arrays(cached, rotations=np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3),
                probabilities=np.asarray(probabilities, dtype=np.float64))
    return rotations, probabilities


def _resting_rotations(mesh: trimesh.Trimesh, limit: int) -> tuple[tuple[np.ndarray, ...], tuple[float, ...]]:
    support = mesh.convex_hull
    transforms, probs = trimesh.poses.compute_stable_poses(support, center_mass=np.zeros(3))
    vertices = np.asarray(mesh.vertices)
    hull_vertices = np.asarray(support.vertices)
    kept: list[list] = []  # [rotation, turned vertices, probability, margin]
    by_signature: dict[bytes, list[int]] = {}
    for transform, prob in zip(transforms, probs):
        rotation = _snapped(np.asarray(transform)[:3, :3])
        signature = _yaw_signature(hull_vertices @ rotation.T)
        turned = vertices @ rotation.T
        for i in by_signature.get(signature, []):
            if _yaw_equivalent(kept[i][1], turned):
                kept[i][2] += float(prob)
                break
        else:
            by_signature.setdefault(signature, []).append(len(kept))
            kept.append([rotation, turned, float(prob), _resting_margin(hull_vertices, np.asarray(transform))])
    steady = [entry for entry in kept if entry[3] >= RESTING_MARGIN]
    if steady:
        steady.sort(key=lambda entry: -entry[2])
    else:
        steady = sorted(kept, key=lambda entry: -entry[3])
    steady = steady[:limit]
    return tuple(r for r, _, _, _ in steady), tuple(p for _, _, p, _ in steady)


# --- shapes and placement -----------------------------------------------------


@dataclass(frozen=True, eq=False)
class ItemShape:
    """The solid of one item in its local frame (origin = centre of mass).

    Attributes
    ----------
    item : Item
        The item it belongs to.
    mesh : trimesh.Trimesh
        Closed mesh, metres, centre of mass at the origin.  Shared between
        shapes of the same source: never modify it, :func:`place` copies it.
    mass : float
        Kilograms.
    resting : tuple of (3, 3) float
        Rotations under which the item rests stably on a horizontal plane, most
        probable first.
    resting_probabilities : tuple of float
        The probability of each resting pose.
    origin : tuple of float
        Where the local frame's origin (the centre of mass) lies in the frame
        of the mesh as given, metres: a point ``p`` of the given mesh is
        ``p - origin`` in the local frame.

    Examples
    --------
    >>> from anyorder.model import Item
    >>> shape = shape_from_mesh(Item("brick", "box:0.3,0.2,0.1"), trimesh.creation.box((0.3, 0.2, 0.1)), mass=2.0)
    >>> len(shape.resting), len(shape.orientations(4))
    (3, 6)
    """

    item: Item
    mesh: trimesh.Trimesh
    mass: float
    resting: tuple[np.ndarray, ...]
    resting_probabilities: tuple[float, ...] = field(default=())
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def extents(self) -> np.ndarray:
        """(3,) float, the axis-aligned size in the local frame."""
        return np.asarray(self.mesh.extents, dtype=float)

    def orientations(self, yaw_steps: int = 4) -> list[np.ndarray]:
        """Every resting rotation turned by ``yaw_steps`` equal yaw angles.

        Rotations giving the same vertex set (a box turned by 180 degrees) are
        listed once.

        Parameters
        ----------
        yaw_steps : int
            Number of yaw angles ``2 pi k / yaw_steps``, at least 1.

        Returns
        -------
        list of (3, 3) float
            Rotations from the local frame to the container frame, resting
            pose by resting pose.
        """
        if yaw_steps < 1:
            raise InputError(f"yaw_steps must be at least 1, got {yaw_steps}")
        vertices = np.asarray(self.mesh.vertices)
        seen: set[bytes] = set()
        out: list[np.ndarray] = []
        for rest in self.resting:
            for k in range(yaw_steps):
                rotation = _snapped(yaw_matrix(2 * np.pi * k / yaw_steps) @ rest)
                key = _vertex_key(vertices @ rotation.T)
                if key not in seen:
                    seen.add(key)
                    out.append(rotation)
        return out


def shape_from_mesh(
    item: Item, mesh: trimesh.Trimesh, mass: float | None = None, max_faces: int = MAX_FACES
) -> ItemShape:
    """Build an :class:`ItemShape` from a raw mesh (prepared, centred, weighed).

    Parameters
    ----------
    item : Item
        Its ``mass`` is used when ``mass`` is not given, else its ``density``.
    mesh : trimesh.Trimesh
        Any triangle mesh in metres.
    mass : float, optional
        Overrides the item's mass.
    max_faces : int
        See :func:`prepare_mesh`.

    Examples
    --------
    >>> from anyorder.model import Item
    >>> shape = shape_from_mesh(Item("b", "box:0.1,0.1,0.1", density=1000.0), trimesh.creation.box((0.1, 0.1, 0.1)))
    >>> round(shape.mass, 6), len(shape.resting)
    (1.0, 1)
    """
    return shape_from_solid(item, prepare_mesh(mesh, item.id, max_faces), mass)


def shape_from_solid(item: Item, solid: trimesh.Trimesh, mass: float | None = None) -> ItemShape:
    """:func:`shape_from_mesh` of a mesh already prepared (:func:`prepare_mesh`): centred, weighed, its resting
    poses found.

    Examples
    --------
    >>> from anyorder.model import Item
    >>> shape = shape_from_solid(Item("b", "box:0.1,0.1,0.1", mass=2.0), trimesh.creation.box((0.1, 0.1, 0.1)))
    >>> shape.mass, shape.origin
    (2.0, (0.0, 0.0, 0.0))
    """
    solid = solid.copy()
    origin = tuple(float(c) + 0.0 for c in solid.center_mass)
    solid.apply_translation(-np.asarray(origin, dtype=float))
    if mass is None:
        mass = item.mass
    if mass is None:
        mass = float(solid.volume) * float(item.density)
    if not np.isfinite(mass) or mass <= 0:
        raise InputError(f"the mass of {item.id} must be positive, got {mass!r}")
    rotations, probabilities = resting_rotations(solid)
    return ItemShape(item, solid, float(mass), rotations, probabilities, origin)  # type: ignore[arg-type]


def pose_matrix(pose: Pose | np.ndarray) -> np.ndarray:
    """(4, 4) float homogeneous matrix of a :class:`Pose` or an array.

    Examples
    --------
    >>> pose_matrix(Pose.identity()).shape
    (4, 4)
    """
    matrix = np.asarray(pose.matrix() if isinstance(pose, Pose) else pose, dtype=float)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise InputError(f"a pose must be a finite (4, 4) matrix, got shape {matrix.shape}")
    return matrix


def make_pose(rotation: np.ndarray, translation: Sequence[float]) -> Pose:
    """A :class:`Pose` from a (3, 3) rotation and a (3,) translation.

    Examples
    --------
    >>> make_pose(np.eye(3), [0.1, 0.2, 0.0]).translation
    (0.1, 0.2, 0.0)
    """
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = translation
    return Pose.from_matrix(matrix)


def place(shape: ItemShape, pose: Pose | np.ndarray) -> PlacedBody:
    """The item at ``pose``: its mesh and centre of mass in the container frame.

    Parameters
    ----------
    shape : ItemShape
    pose : Pose or (4, 4) float
        Local frame -> container frame; the translation is where the centre of
        mass goes.

    Examples
    --------
    >>> from anyorder.model import Item
    >>> shape = shape_from_mesh(Item("b", "box:0.1,0.1,0.1"), trimesh.creation.box((0.1, 0.1, 0.1)))
    >>> body = place(shape, make_pose(np.eye(3), [0.05, 0.05, 0.05]))
    >>> body.id, body.mesh.bounds[0].round(6).tolist()
    ('b', [0.0, 0.0, 0.0])
    """
    matrix = pose_matrix(pose)
    mesh = shape.mesh.copy()
    mesh.apply_transform(matrix)
    return PlacedBody(shape.item.id, mesh, shape.mass, matrix[:3, 3].copy(), shape.mesh, matrix.copy())


def resting_pose(shape: ItemShape, rotation: np.ndarray, x: float, y: float, floor: float = 0.0) -> Pose:
    """The pose that turns ``shape`` by ``rotation`` and sets its lowest point on ``z = floor``.

    ``x, y`` is where the centre of mass goes horizontally.

    Examples
    --------
    >>> from anyorder.model import Item
    >>> shape = shape_from_mesh(Item("b", "box:0.1,0.1,0.2"), trimesh.creation.box((0.1, 0.1, 0.2)))
    >>> resting_pose(shape, np.eye(3), 0.05, 0.05).translation
    (0.05, 0.05, 0.1)
    """
    lowest = float((np.asarray(shape.mesh.vertices) @ np.asarray(rotation).T)[:, 2].min())
    return make_pose(rotation, [x, y, floor - lowest])


# --- vertical envelopes ---------------------------------------------------------


def surface_heights(
    mesh: trimesh.Trimesh, points_xy: np.ndarray, side: str = "top", return_faces: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Highest (``side="top"``) or lowest (``"bottom"``) point of a mesh above each xy point.

    This is a vertical ray cast from above (or below) done as a z-buffer: for a
    closed mesh the first hit from above lies on an upward-facing triangle, so
    only those are rasterised.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A closed mesh.
    points_xy : (N, 2) float
        Query points.
    side : {"top", "bottom"}
    return_faces : bool
        Also return the index of the face hit (-1 where none).

    Returns
    -------
    heights : (N,) float
        ``nan`` where the vertical line misses the mesh.
    faces : (N,) int
        Only with ``return_faces``.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> surface_heights(box, np.array([[0.0, 0.0], [0.5, 0.5]])).round(6).tolist()
    [0.05, nan]
    >>> surface_heights(box, np.array([[0.0, 0.0]]), side="bottom").round(6).tolist()
    [-0.05]
    """
    if side not in ("top", "bottom"):
        raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    grid, faces = mesh_grid(mesh, side)
    heights, hit = _envelope(grid, points, highest=(side == "top"))
    if return_faces:
        return heights, np.where(hit >= 0, faces[np.maximum(hit, 0)], -1)
    return heights


def pose_surface_heights(vertices: np.ndarray, faces: np.ndarray, points_xy: np.ndarray, side: str = "top") -> np.ndarray:
    """:func:`surface_heights` of the mesh ``(vertices, faces)``, the same floats, for a mesh asked about once
    (an item at one pose of many tried): its grid is built without a Trimesh and not cached
    (:func:`~anyorder.oracle.triangle_grid.side_grid`).

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> pose_surface_heights(box.vertices, box.faces, np.array([[0.0, 0.0], [0.5, 0.5]]), "bottom").round(6).tolist()
    [-0.05, nan]
    """
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    return _envelope(side_grid(vertices, faces, side), points, highest=(side == "top"))[0]


def fresh_surface_heights(triangles: np.ndarray, points_xy: np.ndarray, side: str = "top") -> np.ndarray:
    """:func:`pose_surface_heights` of a mesh's triangles on one side, ``TriangleGrid(triangles)``'s heights, the
    same floats, without the grid's arrays: for triangles asked about once (an item's underside at one pose of
    many settling tries, :meth:`~anyorder.oracle.triangle_grid.PoseFaces.triangles`).

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.oracle.triangle_grid import side_grid
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> grid = side_grid(box.vertices, box.faces, "bottom")
    >>> fresh_surface_heights(grid.triangles, np.array([[0.0, 0.0], [0.5, 0.5]]), "bottom").round(6).tolist()
    [-0.05, nan]
    """
    return fresh_envelope(triangles, points_xy, eps=_EPS, highest=(side == "top"))


def surface_height_bounds(mesh: trimesh.Trimesh, points_xy: np.ndarray, side: str = "top") -> tuple[np.ndarray, np.ndarray]:
    """Cheap bounds on :func:`surface_heights` per point: ``low <= height <= high`` wherever it is found.

    From the z range of the triangles bucketed with each point (the only ones
    :func:`surface_heights` can meet there); ``(inf, -inf)`` where no triangle can.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> low, high = surface_height_bounds(box, np.array([[0.0, 0.0], [0.5, 0.5]]))
    >>> low.round(6).tolist(), high.round(6).tolist()
    ([0.05, inf], [0.05, -inf])
    """
    if side not in ("top", "bottom"):
        raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
    return mesh_grid(mesh, side)[0].height_bounds(points_xy)


def _envelope(grid: TriangleGrid, points: np.ndarray, highest: bool) -> tuple[np.ndarray, np.ndarray]:
    """Max (or min) over triangles covering each point of the triangle's height there, and that triangle (the
    first of its pairs on a tie; :meth:`~anyorder.oracle.triangle_grid.TriangleGrid.envelope`)."""
    return grid.envelope(points, eps=_EPS, highest=highest)


_EPS = 1e-9  # the barycentric widening of every vertical-line query


# An irrational-looking shift keeps vertical rays off mesh edges and vertices.
_RAY_SHIFT = np.array([1.2345678e-9, 2.3456789e-9])


def contains_points(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside a closed mesh (vertical ray parity).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed (watertight) mesh.
    points : (N, 3) float

    Returns
    -------
    (N,) bool

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box((0.2, 0.2, 0.1))
    >>> contains_points(box, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2], [0.3, 0.0, 0.0]])).tolist()
    [True, False, False]
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    grid, _ = mesh_grid(mesh, "all")
    shifted = np.column_stack([points[:, :2] + _RAY_SHIFT, points[:, 2]])
    return grid.crossings(shifted, eps=0.0) % 2 == 1
