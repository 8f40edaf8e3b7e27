"""Top-down loading: can the item and the gripper holding it come straight down to the pose?

The paper's swept volume (eqs. 3-4) is ``SV = [0, h] e_z (+) (item u gripper)``:
everything the item and gripper pass through while descending from height
``h`` above the pose.  A body ``B`` blocks the load iff it reaches into ``SV``:
on some vertical line a point of ``B`` is above the lowest point of the
item-and-gripper union there.  The support under an item never blocks it, a
shelf above it, or a wall under the gripper's overhang, does.

Touching is allowed by offsetting before sweeping: the item, the gripper and
every item in the box are offset inwards by ``s = SHRINK_FRACTION * tolerance``
(:mod:`anyorder.oracle.offset`, 0.2 mm at the default 0.5 mm; the container's walls and
floor are not offset), and ``B`` blocks iff the offset ``B`` meets the region
swept by the offset item or gripper.  The test is exact on the triangles (no
sampling): the offset ``B``'s surface crossing the swept region's boundary (the
downward-facing triangles and the vertical walls over their silhouette,
:func:`sweep_walls`, fcl's triangle-triangle test) or ``B`` lying wholly inside
it.  A neighbour or a support touching the item, or interpenetrating it by less
than ``2 s``, does not block; an item more than ``s`` through a wall or the
floor is blocked by it.

The certificate checker (:mod:`anyorder.proofs.geometry_check`, its own code)
applies the same definition with every shape offset by ``tolerance / 2``.  The
planner's offset is smaller by a tenth of the tolerance (50 micrometres at the
default), so its offset shapes contain the checker's wherever the offset
moves the surface inwards (each vertex moves along the same normal by less;
not at features thinner than about twice the offset, see
:mod:`anyorder.oracle.offset`), its swept regions contain the checker's, and
whatever the checker finds in a load's way the planner has found first
(``tests/oracle/test_stricter_than_checker.py`` on real item pairs near
touching).
It also rejects a little more: overlaps between ``0.8`` and ``1`` tolerance.

The offset shape of an item (and the fcl hierarchy of its sweep walls, as a
load) is built once per shape and orientation and moved to each position tried
(:func:`~anyorder.oracle.offset.placed_offset`); as an obstacle it is offset
once per shape and moved by its pose.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence

import numpy as np
import trimesh

from anyorder.model import Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import DEFAULT_TOLERANCE, cached_walls
from anyorder.oracle.geometry import surface_heights
from anyorder.oracle.offset import PlacedOffset, placed_offset, planner_offset

SWEEP_MARGIN = 0.05
#: How far the sweep walls rise above the load's own points, metres: above anything in any container.
LIFT = 10.0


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


def sweep_walls(mesh: trimesh.Trimesh, lift: float = LIFT) -> trimesh.Trimesh:
    """The boundary of :func:`swept_volume` below the lifted copy: the downward-facing triangles and the vertical
    walls rising ``lift`` from their silhouette (the edges of exactly one downward triangle).

    Something below the lifted copy reaches into the swept region iff its surface crosses this boundary or it
    lies wholly inside.

    Examples
    --------
    >>> walls = sweep_walls(trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), 0.5)
    >>> walls.bounds.round(6).tolist(), len(walls.faces)
    ([[0.0, 0.0, 0.0], [0.1, 0.1, 0.5]], 10)
    """
    vertices = np.asarray(mesh.vertices, dtype=float)
    down = np.asarray(mesh.faces)[np.asarray(mesh.face_normals)[:, 2] < -1e-12]
    edges = np.concatenate([down[:, [0, 1]], down[:, [1, 2]], down[:, [2, 0]]])
    n = len(vertices)
    ends = np.sort(edges, axis=1)
    # each undirected edge as one integer (the same groups as unique rows, without numpy's slow row sort)
    _, inverse, counts = np.unique(ends[:, 0].astype(np.int64) * n + ends[:, 1], return_inverse=True,
                                   return_counts=True)
    rim = edges[counts[inverse] == 1]
    quads = np.concatenate([np.c_[rim[:, 0], rim[:, 1], rim[:, 1] + n], np.c_[rim[:, 0], rim[:, 1] + n, rim[:, 0] + n]])
    return trimesh.Trimesh(np.concatenate([vertices, vertices + [0.0, 0.0, lift]]), np.concatenate([down, quads]),
                           process=False)


def _reaches_into(load: Sequence[PlacedOffset], obstacle: PlacedOffset) -> bool:
    """Does the (offset) obstacle reach into the region the (offset) load parts sweep: surfaces crossing, or the
    obstacle wholly inside it?"""
    for part in load:
        lo, hi = part.bounds[0], part.bounds[1] + [0.0, 0.0, LIFT]
        if np.any(hi < obstacle.bounds[0]) or np.any(obstacle.bounds[1] < lo):
            continue
        if part.collides(obstacle):
            return True
        p = obstacle.first_vertex()
        xy = (p[:2] - part.offset[:2])[None, :]
        low = surface_heights(part.shape.shrunk, xy, side="bottom")[0] + part.offset[2]
        if not np.isnan(low) and low <= p[2] <= hi[2]:
            return True
    return False


def loading_obstructions(
    body: PlacedBody,
    gripper_mesh: trimesh.Trimesh | None,
    others: Sequence[PlacedBody],
    container: Container | None,
    tolerance: float = DEFAULT_TOLERANCE,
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
        The penetration tolerance: the load and the items are offset inwards by
        :func:`~anyorder.oracle.offset.planner_offset` of it (the walls are not) before they are swept.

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
    return list(_blockers(body, gripper_mesh, others, container, tolerance, walls_first=False))


def loading_blocked(
    body: PlacedBody,
    gripper_mesh: trimesh.Trimesh | None,
    others: Sequence[PlacedBody],
    container: Container | None,
    tolerance: float = DEFAULT_TOLERANCE,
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
    return any(True for _ in _blockers(body, gripper_mesh, others, container, tolerance, walls_first=True))


def _blockers(body: PlacedBody, gripper_mesh: trimesh.Trimesh | None, others: Sequence[PlacedBody],
              container: Container | None, tolerance: float, walls_first: bool) -> Iterator[str]:
    """The ids of blocking items and the names of blocking walls, lazily, walls first or last."""
    distance = planner_offset(tolerance)
    load = [placed_offset(body, distance, sweep_walls)]
    if gripper_mesh is not None:
        load.append(placed_offset(gripper_mesh, distance, sweep_walls))
    items = (o.id for o in others if o.id != body.id and _reaches_into(load, placed_offset(o, distance)))
    walls = (name for name, wall in (cached_walls(container) if container is not None else ())
             if _reaches_into(load, placed_offset(wall, 0.0)))
    return itertools.chain(walls, items) if walls_first else itertools.chain(items, walls)


def blocks_loading(
    earlier: PlacedBody,
    later: PlacedBody,
    later_gripper: trimesh.Trimesh | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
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
    return bool(loading_obstructions(later, later_gripper, [earlier], None, tolerance))
