"""Contact points between placed bodies and between a body and the container.

Two surfaces are in contact where they come within a margin of each other.  For
a pair of bodies the nearby triangles are found (an axis-aligned box prefilter
on the overlap of the two bodies' boxes, then per-triangle boxes), and two
kinds of closest-point features are taken between them:

* a vertex of one body near a triangle of the other: the normal is the
  triangle's outward normal; kept only if the vertex's body lies locally on the
  outer side of that plane (every mesh edge leaving the vertex points at most
  ``_EDGE_SLACK`` below it), some face at the vertex looks back at the
  triangle (the top of a flat face is not pushed up by a surface lying on it),
  the vertex is not more than a fifth of the margin behind the plane, and it
  lies roughly along the normal from its closest point (not off to the side of
  the triangle's border);
* an edge of one body crossing an edge of the other (the corners of a patch
  between two faces that overlap crosswise, or two edges resting across each
  other): the normal is perpendicular to both edges, with the sign for which the
  faces next to each edge lie on its own body's side.  Only edges longer than
  four margins are tried (shorter ones are covered by their end vertices).

Each feature gives a point (the midpoint of the two closest points) and a unit
normal.  The features of a pair are grouped by normal direction; inside a group
only the vertices of the convex hull in the tangent plane matter, because a
force anywhere in a flat patch is a convex combination of forces at the hull's
vertices (same wrenches), so the hull is kept, thinned to at most
``max_points`` vertices by dropping the vertex that spans the least area (an
inner approximation: never more support than the true patch).  At most three
groups per pair are kept, the largest.

The container's floor and walls are planes: the vertices of a body within the
margin of a plane are its contact patch, reduced the same way.

Every contact is computed once per pair, so the contacts of a whole pile serve
any sub-pile (:func:`contacts_among`): the stability check of a plan solves one
problem per down-set of its CDG with one contact computation.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree

from anyorder.model import Container
from anyorder.oracle.base import CONTACT_TOLERANCE
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.triangle_grid import corner_extremes

FLOOR = "floor"
WALLS = ("wall x-", "wall x+", "wall y-", "wall y+")
ENVIRONMENT = (FLOOR, *WALLS)

# A vertex touches a face only if no mesh edge leaving it dips more than this
# (as the sine of the angle) below the face's plane: the vertex's body must be locally
# on the outer side.  Scanned meshes are bumpy, hence not zero.
_EDGE_SLACK = 0.35
# ... and some face at the vertex must face the pusher at least this much (cosine).
_FACING = 0.3
# A vertex may sit this fraction of the margin behind the face it touches
# (slight interpenetration), no deeper.
_BEHIND = 0.2
# A vertex-triangle feature is kept only if the vertex lies within this angle
# (as the sine) of the normal line through its closest point.
_LATERAL_SLACK = 0.5
# Two edges closer to parallel than this (sine of the angle) give no crossing.
_PARALLEL_SINE = 0.05
# Features whose normals are within this angle of a patch's seed join the patch.
_PATCH_COS = float(np.cos(np.radians(25.0)))
# Patches kept per pair of surfaces.
_MAX_PATCHES = 3
# Patch points closer than this (metres, in the tangent plane) are merged.
_MERGE = 1e-4
# Only edges longer than this many margins are tested for crossings.
_EDGE_MIN_LENGTH = 4.0
# Box pairs tested all against all in one go; above this a k-d tree prefilters.
_DENSE_PAIRS = 200_000


# Surface arrays of placed meshes (see _surface), least recently used first.
_SURFACES: OrderedDict[tuple[int, int], tuple[trimesh.Trimesh, "_Surface"]] = OrderedDict()
_TOPOLOGY: OrderedDict[tuple[int, int], tuple[trimesh.Trimesh, "_Topology"]] = OrderedDict()
_SURFACE_CACHE_SIZE = 256
_T = TypeVar("_T")


@dataclass(frozen=True, eq=False)
class Contact:
    """One contact point.

    Attributes
    ----------
    a : str
        The body the normal force acts on.
    b : str
        The other body, or ``"floor"``, ``"wall x-"``, ``"wall x+"``,
        ``"wall y-"``, ``"wall y+"``.  A body-body contact acts on ``b`` with the
        opposite force.
    point : (3,) float
        Where, in the container frame (metres).
    normal : (3,) float
        Unit vector pushing ``a`` away from ``b``: the direction of the normal
        force on ``a``.
    """

    a: str
    b: str
    point: np.ndarray
    normal: np.ndarray

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.4f}" for v in self.point)
        n = ", ".join(f"{v:.3f}" for v in self.normal)
        return f"Contact({self.a!r} on {self.b!r}, point=({p}), normal=({n}))"


def find_contacts(
    bodies: Sequence[PlacedBody], container: Container, margin: float = CONTACT_TOLERANCE, max_points: int = 8
) -> list[Contact]:
    """All contacts of a pile: between every pair of bodies and with the container.

    Parameters
    ----------
    bodies : sequence of PlacedBody
        The bodies, in the container frame.
    container : Container
        Inner space ``[0, length] x [0, width] x [0, height]``.
    margin : float
        Surfaces closer than this (metres) touch.
    max_points : int
        At most this many points per patch (one patch per pair and normal direction).

    Returns
    -------
    list of Contact
        Body-body contacts name the earlier body of ``bodies`` as ``a``.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Container
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> box.apply_translation((0.1, 0.1, 0.05))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> cs = find_contacts([PlacedBody("b", box, 1.0, box.center_mass)], Container("C", 0.3, 0.3, 0.3))
    >>> len(cs), {c.b for c in cs}, cs[0].normal.tolist()
    (4, {'floor'}, [0.0, 0.0, 1.0])
    """
    out: list[Contact] = []
    for body in bodies:
        out.extend(environment_contacts(body, container, margin, max_points))
    for i, a in enumerate(bodies):
        for b in bodies[i + 1 :]:
            out.extend(pair_contacts(a, b, margin, max_points))
    return out


def contacts_with(
    body: PlacedBody,
    others: Sequence[PlacedBody],
    container: Container,
    margin: float = CONTACT_TOLERANCE,
    max_points: int = 8,
) -> list[Contact]:
    """The contacts a new body adds to a pile whose contacts are known: with the pile and the container.

    ``find_contacts(pile) + contacts_with(new, pile)`` holds the same contacts as
    ``find_contacts(pile + [new])`` (with ``new`` as the ``a`` body of its pairs).

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Container
    >>> low, high = trimesh.creation.box((0.1, 0.1, 0.1)), trimesh.creation.box((0.1, 0.1, 0.1))
    >>> low.apply_translation((0.1, 0.1, 0.05))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> high.apply_translation((0.1, 0.1, 0.15))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> pile = [PlacedBody("low", low, 1.0, low.center_mass)]
    >>> new = contacts_with(PlacedBody("high", high, 1.0, high.center_mass), pile, Container("C", 0.3, 0.3, 0.3))
    >>> sorted({(c.a, c.b) for c in new})
    [('high', 'low')]
    """
    out = environment_contacts(body, container, margin, max_points)
    for other in others:
        out.extend(pair_contacts(body, other, margin, max_points))
    return out


def contacts_among(contacts: Iterable[Contact], ids: Iterable[str]) -> list[Contact]:
    """The contacts that still act when only the bodies ``ids`` are present.

    Examples
    --------
    >>> c = Contact("x", "y", np.zeros(3), np.array([0.0, 0.0, 1.0]))
    >>> f = Contact("x", "floor", np.zeros(3), np.array([0.0, 0.0, 1.0]))
    >>> [k.b for k in contacts_among([c, f], ["x"])]
    ['floor']
    """
    present = set(ids)
    return [c for c in contacts if c.a in present and (c.b in present or c.b in ENVIRONMENT)]


def environment_contacts(
    body: PlacedBody, container: Container, margin: float = CONTACT_TOLERANCE, max_points: int = 8
) -> list[Contact]:
    """Contacts of one body with the floor (``z = 0``) and the four walls.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Container
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> box.apply_translation((0.05, 0.1, 0.05))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> found = environment_contacts(PlacedBody("b", box, 1.0, box.center_mass), Container("C", 0.3, 0.3, 0.3))
    >>> sorted({c.b for c in found})
    ['floor', 'wall x-']
    """
    verts = np.asarray(body.mesh.vertices, dtype=np.float64)
    planes = (
        (FLOOR, 2, 0.0, 1.0),
        ("wall x-", 0, 0.0, 1.0),
        ("wall x+", 0, container.length, -1.0),
        ("wall y-", 1, 0.0, 1.0),
        ("wall y+", 1, container.width, -1.0),
    )
    out: list[Contact] = []
    for name, axis, offset, sign in planes:
        gap = sign * (verts[:, axis] - offset)
        near = gap <= margin
        if axis != 2:
            # The walls end at the rim.
            near &= verts[:, 2] <= container.height + margin
        if not near.any():
            continue
        normal = np.zeros(3)
        normal[axis] = sign
        points = verts[near].copy()
        points[:, axis] = offset
        for p, n in _reduce_patches(points, np.tile(normal, (len(points), 1)), max_points):
            out.append(Contact(body.id, name, p, n))
    return out


def pair_contacts(a: PlacedBody, b: PlacedBody, margin: float = CONTACT_TOLERANCE, max_points: int = 8) -> list[Contact]:
    """Contacts between two bodies; each acts on ``a`` along its normal and on ``b`` against it.

    Examples
    --------
    >>> import trimesh
    >>> low, high = trimesh.creation.box((0.2, 0.2, 0.1)), trimesh.creation.box((0.1, 0.1, 0.1))
    >>> high.apply_translation((0.0, 0.0, 0.1))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> upper = PlacedBody("high", high, 1.0, high.center_mass)
    >>> cs = pair_contacts(upper, PlacedBody("low", low, 1.0, low.center_mass))
    >>> len(cs), cs[0].normal.tolist()
    (4, [0.0, 0.0, 1.0])
    """
    sa, sb = _surface(a), _surface(b)
    lo = np.maximum(sa.lo, sb.lo) - margin
    hi = np.minimum(sa.hi, sb.hi) + margin
    if np.any(lo > hi):
        return []
    pa, na = _vertex_face_features(sa, sb, lo, hi, margin)
    pb, nb = _vertex_face_features(sb, sa, lo, hi, margin)
    pe, ne = _edge_edge_features(sa, sb, lo, hi, margin)
    # Features of b's vertices carry a's face normals: flip them to push a away from b.
    points = np.concatenate([pa, pb, pe])
    normals = np.concatenate([na, -nb, ne])
    if len(points) == 0:
        return []
    return [Contact(a.id, b.id, p, n) for p, n in _reduce_patches(points, normals, max_points)]


# --- surfaces ------------------------------------------------------------------
#
# A body's mesh is queried against every neighbour and, for the pile's bodies, for every
# candidate placement of the next item.  trimesh verifies its cache (a hash of the vertex
# array) on every property access and recomputes the topology of each moved copy, so the
# arrays are taken once per placed mesh, and the topology (which a rigid move keeps) once
# per item shape, from the body's local mesh.  The arrays are the ones trimesh computes,
# so every answer is the same as from the mesh itself.


@dataclass(frozen=True, eq=False)
class _Topology:
    """What depends only on a mesh's faces: unique edges, their faces, and per-vertex groupings."""

    faces: np.ndarray  # (F, 3) int
    edges: np.ndarray  # (E, 2) int, trimesh's edges_unique
    edge_faces: tuple[np.ndarray, np.ndarray]  # two adjacent faces per edge (the same twice on a border)
    # both directions of every edge, grouped by their first vertex: (2E, 2) int in stable-sorted order
    half_edges: np.ndarray
    # the three corners of every face grouped by vertex: face index of each, in stable-sorted order
    corner_vertex: np.ndarray
    corner_face: np.ndarray


@dataclass(frozen=True, eq=False)
class _Surface:
    """A placed mesh's arrays, computed once: vertices, triangles and their boxes, normals, edge ends."""

    vertices: np.ndarray
    triangles: np.ndarray
    tri_lo: np.ndarray
    tri_hi: np.ndarray
    face_normals: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    topology: _Topology
    edge_ends: np.ndarray  # (E, 2, 3)
    edge_lo: np.ndarray
    edge_hi: np.ndarray
    edge_length: np.ndarray


def _cached(cache: OrderedDict[tuple[int, int], tuple[trimesh.Trimesh, _T]], mesh: trimesh.Trimesh,
            build: Callable[[trimesh.Trimesh], _T]) -> _T:
    key = (id(mesh), hash(mesh))
    entry = cache.get(key)
    if entry is None or entry[0] is not mesh:
        entry = (mesh, build(mesh))  # the mesh is held so that its id is not reused while cached
        cache[key] = entry
        while len(cache) > _SURFACE_CACHE_SIZE:
            cache.popitem(last=False)
    cache.move_to_end(key)
    return entry[1]


def _build_topology(mesh: trimesh.Trimesh) -> _Topology:
    edges = np.asarray(mesh.edges_unique)
    inverse = mesh.edges_unique_inverse
    order = np.argsort(inverse, kind="stable")
    ranked = inverse[order]
    first = np.searchsorted(ranked, np.arange(len(edges)), side="left")
    last = np.searchsorted(ranked, np.arange(len(edges)), side="right") - 1
    edges_face = mesh.edges_face[order]
    both = np.concatenate([edges, edges[:, ::-1]])
    faces = np.asarray(mesh.faces)
    corners = faces.ravel()
    corner_order = np.argsort(corners, kind="stable")
    return _Topology(
        faces, edges, (edges_face[first], edges_face[last]), both[np.argsort(both[:, 0], kind="stable")],
        corners[corner_order], np.repeat(np.arange(len(faces)), 3)[corner_order],
    )


def _surface(body: PlacedBody) -> _Surface:
    """The body's surface arrays (its topology from the local mesh when it was placed from one)."""

    def build(mesh: trimesh.Trimesh) -> _Surface:
        local = body.local_mesh
        same_faces = local is not None and len(local.faces) == len(mesh.faces) and np.array_equal(local.faces, mesh.faces)
        topology = _cached(_TOPOLOGY, local if same_faces else mesh, _build_topology)
        vertices = np.asarray(mesh.vertices)
        triangles = vertices[topology.faces]
        ends = vertices[topology.edges]
        bounds = np.asarray(mesh.bounds)
        return _Surface(
            vertices, triangles, *corner_extremes(triangles), np.asarray(mesh.face_normals),
            bounds[0], bounds[1], topology, ends, *corner_extremes(ends),
            np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1),
        )

    return _cached(_SURFACES, body.mesh, build)


# --- features ----------------------------------------------------------------


def _faces_in_box(surface: _Surface, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Indices of the faces whose bounding boxes meet the box ``[lo, hi]``."""
    return np.nonzero(np.all(surface.tri_lo <= hi, axis=1) & np.all(surface.tri_hi >= lo, axis=1))[0]


def _box_pairs(amin: np.ndarray, amax: np.ndarray, bmin: np.ndarray, bmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)`` of overlapping boxes ``a[i]`` and ``b[j]``, each (k, 3).

    Small sets are tested all against all.  Otherwise the boxes much larger
    than is typical for their side are tested all against all and the rest by
    a k-d tree over box centres (two boxes can only meet if their centres are
    within the sum of their half-diagonals).
    """
    empty = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(amin) == 0 or len(bmin) == 0:
        return empty
    if len(amin) * len(bmin) <= _DENSE_PAIRS:
        return _dense_box_pairs(amin, amax, bmin, bmax)
    ra = 0.5 * np.linalg.norm(amax - amin, axis=1)
    rb = 0.5 * np.linalg.norm(bmax - bmin, axis=1)
    big_a = ra > 4.0 * np.median(ra)
    big_b = rb > 4.0 * np.median(rb)
    small_a, small_b = np.nonzero(~big_a)[0], np.nonzero(~big_b)[0]
    found = []
    for sel_a, sel_b in ((np.nonzero(big_a)[0], np.arange(len(bmin))), (small_a, np.nonzero(big_b)[0])):
        if len(sel_a) and len(sel_b):
            ia, ib = _dense_box_pairs(amin[sel_a], amax[sel_a], bmin[sel_b], bmax[sel_b])
            found.append((sel_a[ia], sel_b[ib]))
    if len(small_a) and len(small_b):
        radius = float(ra[small_a].max() + rb[small_b].max())
        tree_a = cKDTree(0.5 * (amin[small_a] + amax[small_a]))
        tree_b = cKDTree(0.5 * (bmin[small_b] + bmax[small_b]))
        near = tree_a.sparse_distance_matrix(tree_b, radius, output_type="ndarray")
        ia, ib = small_a[near["i"]], small_b[near["j"]]
        hit = np.all(amin[ia] <= bmax[ib], axis=1) & np.all(amax[ia] >= bmin[ib], axis=1)
        found.append((ia[hit], ib[hit]))
    if not found:
        return empty
    return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])


def _dense_box_pairs(
    amin: np.ndarray, amax: np.ndarray, bmin: np.ndarray, bmax: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All-against-all box overlap, in chunks of ``a`` of at most ``_DENSE_PAIRS`` tests."""
    step = max(1, _DENSE_PAIRS // max(1, len(bmin)))
    out_a, out_b = [], []
    for start in range(0, len(amin), step):
        lo, hi = amin[start : start + step], amax[start : start + step]
        # the six comparisons of each pair, coordinate by coordinate (the booleans of np.all along the last axis)
        hit = lo[:, None, 0] <= bmax[None, :, 0]
        for k in range(3):
            if k:
                hit &= lo[:, None, k] <= bmax[None, :, k]
            hit &= hi[:, None, k] >= bmin[None, :, k]
        ia, ib = np.nonzero(hit)
        out_a.append(ia + start)
        out_b.append(ib)
    return np.concatenate(out_a), np.concatenate(out_b)


def _grouped_min_dot(
    keys: np.ndarray, direction: Callable[[np.ndarray], np.ndarray], vertex: np.ndarray, normal: np.ndarray
) -> np.ndarray:
    """For each query ``(vertex[k], normal[k])``, the least ``direction(e) . normal[k]`` over ``keys[e] == vertex[k]``.

    ``keys`` are sorted; ``direction(e)`` gives the unit vectors of entries ``e``.  A vertex with no entry gives 1.
    """
    start = np.searchsorted(keys, vertex, side="left")
    counts = np.searchsorted(keys, vertex, side="right") - start
    out = np.ones(len(vertex))
    has = counts > 0
    if not has.any():
        return out
    counts_has = counts[has]
    query = np.repeat(np.nonzero(has)[0], counts_has)
    within = np.arange(len(query)) - np.repeat(np.cumsum(counts_has) - counts_has, counts_has)
    offsets = np.repeat(start[has], counts_has) + within
    dots = np.einsum("ij,ij->i", direction(offsets), normal[query])
    reduced = np.full(len(vertex), np.inf)
    np.minimum.at(reduced, query, dots)
    out[has] = reduced[has]
    return out


def _supports_along(surface: _Surface, vertex: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Whether each vertex can be pushed along its ``normal`` by a surface below it.

    The vertex's body must lie locally on the ``+normal`` side (no mesh edge
    leaving the vertex dips more than ``_EDGE_SLACK`` below the plane) and some
    face at the vertex must look at the pusher (its outward normal within
    ``_FACING`` of ``-normal``): the top vertices of a flat face lie flush with
    a surface above them too, but that surface cannot push them up.
    """
    topology, vertices = surface.topology, surface.vertices
    half = topology.half_edges

    def edge_direction(entries: np.ndarray) -> np.ndarray:
        direction = vertices[half[entries, 1]] - vertices[half[entries, 0]]
        length = np.linalg.norm(direction, axis=1)
        return direction / np.where(length > 0, length, 1.0)[:, None]

    edge_ok = _grouped_min_dot(half[:, 0], edge_direction, vertex, normal) >= -_EDGE_SLACK
    facing = _grouped_min_dot(
        topology.corner_vertex, lambda entries: surface.face_normals[topology.corner_face[entries]], vertex, normal
    ) <= -_FACING
    return edge_ok & facing


def _vertex_face_features(
    owner: _Surface, other: _Surface, lo: np.ndarray, hi: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of ``owner`` touching faces of ``other``: midpoints and ``other``'s outward face normals."""
    empty = np.zeros((0, 3)), np.zeros((0, 3))
    verts = owner.vertices
    vi = np.nonzero(np.all((verts >= lo) & (verts <= hi), axis=1))[0]
    fi = _faces_in_box(other, lo, hi)
    if len(vi) == 0 or len(fi) == 0:
        return empty
    pv, pf = _box_pairs(verts[vi] - margin, verts[vi] + margin, other.tri_lo[fi], other.tri_hi[fi])
    if len(pv) == 0:
        return empty
    vertex = vi[pv]
    face = fi[pf]
    points = verts[vertex]
    closest = trimesh.triangles.closest_point(other.triangles[face], points)
    offset = points - closest
    dist = np.linalg.norm(offset, axis=1)
    normal = other.face_normals[face]
    along = np.einsum("ij,ij->i", offset, normal)
    lateral = np.linalg.norm(offset - along[:, None] * normal, axis=1)
    keep = (dist <= margin) & (along >= -_BEHIND * margin) & ((dist <= 1e-7) | (lateral <= _LATERAL_SLACK * dist))
    if not keep.any():
        return empty
    vertex, closest, normal, points = vertex[keep], closest[keep], normal[keep], points[keep]
    keep = _supports_along(owner, vertex, normal)
    return 0.5 * (points[keep] + closest[keep]), normal[keep]


def _segment_closest(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points between segments ``p1 q1`` and ``p2 q2`` and their parameters ``s, t`` in [0, 1].

    Row-wise; the segments must be non-parallel and non-degenerate.
    """
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0)
    t = (b * s + f) / e
    low = t < 0.0
    high = t > 1.0
    s = np.where(low, np.clip(-c / a, 0.0, 1.0), np.where(high, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    return p1 + s[:, None] * d1, p2 + t[:, None] * d2, s, t


def _opposite_vertex(surface: _Surface, face: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """(k, 3) float, the vertex of each face that is not on its edge."""
    corners = surface.topology.faces[face]
    off = (corners != edge[:, :1]) & (corners != edge[:, 1:])
    return surface.vertices[corners[np.arange(len(face)), np.argmax(off, axis=1)]]


def _edge_edge_features(
    ma: _Surface, mb: _Surface, lo: np.ndarray, hi: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Crossings of an edge of ``ma`` with an edge of ``mb``: midpoints and normals pushing ``ma`` away.

    Only edges longer than ``_EDGE_MIN_LENGTH`` margins take part: where an edge
    is shorter, its end vertices are within that length of the crossing and the
    vertex features already span (nearly all of) the patch; leaving a sliver out
    only shrinks the patch.
    """
    empty = np.zeros((0, 3)), np.zeros((0, 3))
    sides = []
    for surface in (ma, mb):
        pick = np.nonzero(
            np.all(surface.edge_lo <= hi, axis=1)
            & np.all(surface.edge_hi >= lo, axis=1)
            & (surface.edge_length > _EDGE_MIN_LENGTH * margin)
        )[0]
        if len(pick) == 0:
            return empty
        sides.append((pick, surface.edge_ends[pick]))
    (ea, sa), (eb, sb) = sides
    ia, ib = _box_pairs(sa.min(axis=1) - margin, sa.max(axis=1) + margin, sb.min(axis=1), sb.max(axis=1))
    if len(ia) == 0:
        return empty
    p1, q1, p2, q2 = sa[ia, 0], sa[ia, 1], sb[ib, 0], sb[ib, 1]
    ea, eb = ea[ia], eb[ib]
    cross = np.cross(q1 - p1, q2 - p2)
    norm = np.linalg.norm(cross, axis=1)
    scale = np.linalg.norm(q1 - p1, axis=1) * np.linalg.norm(q2 - p2, axis=1)
    ok = norm > _PARALLEL_SINE * scale
    if not ok.any():
        return empty
    p1, q1, p2, q2, ea, eb, cross, norm = (x[ok] for x in (p1, q1, p2, q2, ea, eb, cross, norm))
    c1, c2, s, t = _segment_closest(p1, q1, p2, q2)
    # Closest points at an edge's end are a vertex touching something: vertex features cover them.
    inside = (s > 1e-6) & (s < 1 - 1e-6) & (t > 1e-6) & (t < 1 - 1e-6)
    near = (np.linalg.norm(c1 - c2, axis=1) <= margin) & inside
    if not near.any():
        return empty
    ea, eb, cross, norm, c1, c2 = (x[near] for x in (ea, eb, cross, norm, c1, c2))
    n = cross / norm[:, None]
    mid = 0.5 * (c1 + c2)
    plus = np.ones(len(mid), dtype=bool)
    minus = np.ones(len(mid), dtype=bool)
    prefer = np.zeros(len(mid))
    for surface, edge_ids, side in ((ma, ea, 1.0), (mb, eb, -1.0)):
        edge = surface.topology.edges[edge_ids]
        for faces in surface.topology.edge_faces:
            face = faces[edge_ids]
            opposite = _opposite_vertex(surface, face, edge)
            height = side * np.einsum("ij,ij->i", opposite - mid, n)
            tol = 1e-9 + 1e-6 * np.linalg.norm(opposite - mid, axis=1)
            # Body a must lie on the +n side near its edge, body b on the -n side.
            plus &= height >= -tol
            minus &= height <= tol
            prefer -= side * np.einsum("ij,ij->i", surface.face_normals[face], n)
    # Both signs pass only when every adjacent face lies in one plane: the normals decide.
    sign = np.where(plus & minus, np.sign(prefer), np.where(plus, 1.0, np.where(minus, -1.0, 0.0)))
    keep = sign != 0.0
    return mid[keep], n[keep] * sign[keep, None]


# --- patch reduction -----------------------------------------------------------


def _reduce_patches(points: np.ndarray, normals: np.ndarray, max_points: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Group features by normal, keep each group's hull in its tangent plane (at most ``max_points``).

    At most ``_MAX_PATCHES`` groups are kept, the ones with the most features:
    on a scanned mesh stray facets make small groups of doubtful normal, and
    dropping a group only removes support.
    """
    groups: list[tuple[np.ndarray, np.ndarray]] = []
    remaining = np.arange(len(points))
    while len(remaining):
        # Seed each group with the normal most features agree with.
        sub = normals[remaining]
        votes = (sub @ sub[:: max(1, len(sub) // 64)].T >= _PATCH_COS).sum(axis=0)
        seed = sub[:: max(1, len(sub) // 64)][int(np.argmax(votes))]
        close = sub @ seed >= _PATCH_COS
        groups.append((remaining[close], seed))
        remaining = remaining[~close]
    groups.sort(key=lambda g: -len(g[0]))
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for group, _ in groups[:_MAX_PATCHES]:
        mean = normals[group].sum(axis=0)
        normal = mean / np.linalg.norm(mean)
        for p in _patch_hull(points[group], normal, max_points):
            out.append((p, normal.copy()))
    return out


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing a unit ``normal`` to a right-handed orthonormal frame.

    Examples
    --------
    >>> t1, t2 = tangent_basis(np.array([0.0, 0.0, 1.0]))
    >>> bool(np.allclose(np.cross(t1, t2), [0.0, 0.0, 1.0])), round(float(t1 @ t2), 12)
    (True, 0.0)
    """
    reference = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, reference)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def _patch_hull(points: np.ndarray, normal: np.ndarray, max_points: int) -> list[np.ndarray]:
    """The hull vertices (as 3-D points) of a patch projected on its tangent plane."""
    t1, t2 = tangent_basis(normal)
    uv = np.column_stack((points @ t1, points @ t2))
    _, first = np.unique(np.round(uv / _MERGE).astype(np.int64), axis=0, return_index=True)
    points, uv = points[np.sort(first)], uv[np.sort(first)]
    hull = _hull_2d(uv)
    if len(hull) > max_points:
        hull = _thin_polygon(uv, hull, max_points)
    return [points[i].copy() for i in hull]


def _hull_2d(uv: np.ndarray) -> list[int]:
    """Indices of the convex hull of 2-D points, counter-clockwise; collinear sets give their two ends."""
    if len(uv) <= 2:
        return list(range(len(uv)))
    centred = uv - uv.mean(axis=0)
    _, spread, axes = np.linalg.svd(centred, full_matrices=False)
    # A patch thinner than this (metres) is a line contact: keep its two ends.
    along = centred @ axes[0]
    ends = [int(np.argmin(along)), int(np.argmax(along))]
    if spread[1] / np.sqrt(len(uv)) < 1e-6:
        return ends
    try:
        return [int(i) for i in ConvexHull(uv).vertices]
    except QhullError:  # too flat for qhull after all
        return ends


def _thin_polygon(uv: np.ndarray, hull: list[int], max_points: int) -> list[int]:
    """Drop hull vertices one at a time, each time the one whose triangle with its neighbours is smallest."""
    hull = list(hull)
    while len(hull) > max_points:
        k = len(hull)
        prev = uv[[hull[(i - 1) % k] for i in range(k)]]
        cur = uv[hull]
        nxt = uv[[hull[(i + 1) % k] for i in range(k)]]
        before, after = cur - prev, nxt - prev
        area = np.abs(before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0])
        hull.pop(int(np.argmin(area)))
    return hull
