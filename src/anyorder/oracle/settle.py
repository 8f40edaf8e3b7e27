"""Settling a placement onto what is beneath it: lowered, then turned about its contact until it rests.

A heightmap position sets an item in one of its discrete resting orientations
above the pile, conservatively high.  :func:`settle` moves it as gravity would,
quasi-statically and without sliding:

1. **lowered** straight down until it touches the floor or an item below (at
   most ``drop_limit``: the heightmap over-estimates by about one cell's slope);
2. the points where it **touches** (vertical gap at most ``touch``, 0.1 mm)
   span a support polygon; if the centre of mass lies over it, the item rests;
3. otherwise it is **turned** about the support feature nearest the centre of
   mass (the contact point, or the edge between two contacts) in the direction
   gravity's torque pulls it, until a new point touches; then back to 2.

A placement is rejected when it would turn more than ``max_tilt_degrees`` in
all, needs more than ``max_turns`` turns (a ball that keeps rolling), or
nothing beneath stops it from tipping.  A rolling or tipping item is thus
accepted only where something stops it.  And a rest on other items (not on the
bare floor, which is flat and never moves) must have a margin: a tilt of
``min_tip_degrees`` (3) must not carry the centre of mass over the border of
the touching points' polygon, and the centre of mass must lie at least
``min_margin`` (2 mm) inside it.  A round item on a round one touches over a
patch a few millimetres across; that holds its centre of mass only in the
rigid model, and the first small shock rolls it off (an apple on a toy
airplane's back rolled 25 mm in the physics replay).

Contacts are found exactly on the meshes: the vertical gaps at the item's
vertices (and points along its long edges) above the surfaces below
(:func:`~anyorder.oracle.geometry.surface_heights`), and at the vertices of the
surfaces below under the item's own underside.  Each turn's angle comes from
the gaps and the rate at which each closes (a Newton step, repeated until the
new point touches); an angle that would push any point more than ``touch``
below its support is halved, so settling never interpenetrates beyond the gap
sampled.  The pose it returns is then checked like any other (collision,
loading, equilibrium with the friction margin), which also catches an edge
crossing an edge between the sampled points.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh

from anyorder.oracle.base import TOUCH_TOLERANCE
from anyorder.oracle.geometry import fresh_surface_heights, support_margin, surface_heights
from anyorder.oracle.triangle_grid import PoseFaces, column_extremes
from anyorder.oracle.triangle_kernel import facing_samples, points_in_box

SETTLE_CLEARANCE = 5e-5
"""Metres: a settled item is left this far above the surface it was lowered or turned onto."""
TOUCH = TOUCH_TOLERANCE
"""Metres: a point of the item at most this far above a surface touches it (for the resting rule; 0.1 mm, the
tolerance of the planner's balance on the points that touch)."""
MAX_TILT_DEGREES = 10.0
"""Settling turns an item at most this far (degrees, in all) from its resting orientation."""
MAX_TURNS = 8
"""Settling turns an item at most this many times about a new contact."""
MIN_TIP_DEGREES = 3.0
"""An item resting on other items must stand a tilt of this many degrees before it would tip: its centre of mass
lies inside the polygon of the points it touches by at least its height over them times tan(3 degrees)."""
MIN_MARGIN = 0.002
"""Metres: ... and by at least 2 mm, four contact tolerances (scans and any engine's collision shapes differ by about
1 mm from the solid)."""
_EDGE_SPACING = 0.005  # points every 5 mm along edges longer than this (primitives have few vertices)
_NEWTON_STEPS = 6
_FACING = 0.5  # a face turned down has a normal z below this (60 degrees from vertical, beyond any tilt)
_ON_AXIS = 1e-4  # metres from the turning axis: a point this close neither falls nor rises
_HALVINGS = 8
_SAMPLES_CACHE: OrderedDict[int, tuple[trimesh.Trimesh, np.ndarray]] = OrderedDict()
_SAMPLES_CACHE_SIZE = 512


@dataclass(frozen=True)
class Settled:
    """Where settling left an item, or why it cannot rest there.

    Attributes
    ----------
    transform : (4, 4) float or None
        Local frame -> container frame at rest; None when rejected.
    reason : str or None
        Why it cannot rest (None when it rests).
    tilt_degrees : float
        How far it was turned from the orientation it started in.
    turns : int
        How many times it was turned about a contact.
    support : (k, 3) float
        The points it touches at rest.
    """

    transform: np.ndarray | None
    reason: str | None
    tilt_degrees: float = 0.0
    turns: int = 0
    support: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def turned(self) -> bool:
        """Whether the orientation changed (the pose is no longer a discrete resting orientation)."""
        return self.turns > 0


def sample_points(mesh: trimesh.Trimesh, spacing: float = _EDGE_SPACING) -> np.ndarray:
    """The vertices of a mesh and points every ``spacing`` along its longer edges, (k, 3) float.

    Cached per mesh object (meshes of placed bodies and item shapes are never changed in place).

    Examples
    --------
    >>> len(sample_points(trimesh.creation.box((0.003, 0.003, 0.003))))
    8
    >>> len(sample_points(trimesh.creation.box((0.02, 0.003, 0.003)))) > 8
    True
    """
    return _samples(mesh, spacing)[0]


def _samples(mesh: trimesh.Trimesh, spacing: float = _EDGE_SPACING) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_points` and, for each point, the two vertices of the edge it lies on (a vertex: itself twice)."""
    key = id(mesh)
    cached = _SAMPLES_CACHE.get(key)
    if cached is not None and cached[0] is mesh:
        _SAMPLES_CACHE.move_to_end(key)
        return cached[1], cached[2]
    vertices = np.asarray(mesh.vertices, dtype=float)
    edges = np.asarray(mesh.edges_unique)
    ends = vertices[edges]
    steps = np.ceil(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1) / spacing).astype(int)
    points = [vertices]
    owners = [np.repeat(np.arange(len(vertices))[:, None], 2, axis=1)]
    for count in np.unique(steps[steps >= 2]):
        pick = steps == count
        t = (np.arange(1, count) / count)[None, :, None]
        start, end = ends[pick, :1], ends[pick, 1:]
        points.append((start + t * (end - start)).reshape(-1, 3))
        owners.append(np.repeat(edges[pick], count - 1, axis=0))
    out, owner = np.concatenate(points), np.concatenate(owners)
    _SAMPLES_CACHE[key] = (mesh, out, owner)
    while len(_SAMPLES_CACHE) > _SAMPLES_CACHE_SIZE:
        _SAMPLES_CACHE.popitem(last=False)
    return out, owner


_POSE_FACES: OrderedDict[int, tuple[trimesh.Trimesh, PoseFaces]] = OrderedDict()
_POSE_FACES_SIZE = 256


def _pose_faces(mesh: trimesh.Trimesh) -> PoseFaces:
    """The item's faces with their own unit normals, which choose its underside at every pose tried (kept with
    the mesh, which is never changed in place)."""
    key = id(mesh)
    cached = _POSE_FACES.get(key)
    if cached is None or cached[0] is not mesh:
        cached = (mesh, PoseFaces(np.asarray(mesh.vertices), np.asarray(mesh.faces)))
        _POSE_FACES[key] = cached
        while len(_POSE_FACES) > _POSE_FACES_SIZE:
            _POSE_FACES.popitem(last=False)
    _POSE_FACES.move_to_end(key)
    return cached[1]


def _facing(faces: np.ndarray, vertex_count: int, owner: np.ndarray, normal_z: np.ndarray, down: bool) -> np.ndarray:
    """Which sample points lie next to a face turned down (``down``) or up, given each face's normal z (the
    mesh's ``faces`` and its number of vertices).

    Only such points can meet a surface below (for the item) or an item above (for a support):
    a point whose every face looks the other way is never the first to touch.
    """
    return facing_samples(faces, vertex_count, owner, np.ascontiguousarray(normal_z, dtype=np.float64), down,
                          _FACING)


def _upper(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sample points of a support next to a face not turned down, their order by x and their x in that
    order (cached with the mesh)."""
    key = ("upper", id(mesh))
    cached = _SAMPLES_CACHE.get(key)  # type: ignore[call-overload]
    if cached is not None and cached[0] is mesh:
        return cached[1]
    points, owner = _samples(mesh)
    upper = points[_facing(np.asarray(mesh.faces), len(mesh.vertices), owner, np.asarray(mesh.face_normals)[:, 2],
                           down=False)]
    by_x = np.argsort(upper[:, 0], kind="stable")
    _SAMPLES_CACHE[key] = (mesh, (upper, by_x, upper[by_x, 0]), owner)  # type: ignore[index]
    return upper, by_x, upper[by_x, 0]


def _upper_within(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The upper sample points of a support (:func:`_upper`) with ``lo <= x, y <= hi`` and ``z <= hi[2]``, in
    their own order (a slice of the x order, then sorted back)."""
    upper, by_x, xs = _upper(mesh)
    return points_in_box(upper, by_x, xs, float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]), float(hi[2]))


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]


def _turn(transform: np.ndarray, axis: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """``transform`` followed by a turn of ``angle`` about the line through ``pivot`` along ``axis``."""
    turn = np.eye(4)
    turn[:3, :3] = _rotation(axis, angle)
    turn[:3, 3] = pivot - turn[:3, :3] @ pivot
    return turn @ transform


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a[:3, :3] @ b[:3, :3].T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def out_of_reach(bounds: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Settling's bounds test: a support whose bounds miss the box of the item's points seen from above, or lie
    wholly above it, is not asked about.

    Examples
    --------
    >>> box = (np.zeros(3), np.ones(3))
    >>> out_of_reach(np.array([[2.0, 0.0, 0.0], [3.0, 1.0, 1.0]]), *box)  # beside it
    True
    >>> out_of_reach(np.array([[0.5, 0.5, 0.0], [3.0, 3.0, 0.5]]), *box)  # under it
    False
    """
    s_lo, s_hi = bounds
    return bool(np.any(s_lo[:2] > high[:2]) or np.any(s_hi[:2] < low[:2]) or s_lo[2] > high[2])


class _Gaps:
    """Vertical gaps between an item (at a transform) and the floor and surfaces below it."""

    def __init__(self, mesh: trimesh.Trimesh, supports: Sequence[trimesh.Trimesh], band: float) -> None:
        self.mesh = mesh
        self.local, self.owner = _samples(mesh)
        self.supports = list(supports)
        # what every pose asks of the meshes, read once (trimesh checks its cache's data hash at every access)
        self.bounds = [np.asarray(support.bounds) for support in self.supports]
        self.normals = np.asarray(mesh.face_normals)
        self.vertices, self.faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        self.band = band
        # what the answers depended on: the supports that passed the bounds test at some pose asked, and the box
        # of the item's points over every pose asked (a support outside it never passes the test)
        self.consulted: set[int] = set()
        self.box_low = np.full(3, np.inf)
        self.box_high = np.full(3, -np.inf)

    def __call__(self, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sample points (k, 3), their gaps (negative: below the surface) and which are the item's own.

        Samples far below the surface over them (beside or under it, not on it) are left out.
        """
        rotation, shift = transform[:3, :3], transform[:3, 3]
        facing = _facing(self.faces, len(self.vertices), self.owner, self.normals @ rotation[2], down=True)
        points = self.local[facing] @ rotation.T + shift
        lo, hi = column_extremes(points)
        self.box_low, self.box_high = np.minimum(self.box_low, lo), np.maximum(self.box_high, hi)
        below = np.zeros(len(points))  # the floor
        under = []
        for index, (support, bounds) in enumerate(zip(self.supports, self.bounds)):
            s_lo, s_hi = bounds
            if out_of_reach(bounds, lo, hi):
                continue
            self.consulted.add(index)
            px, py = points[:, 0], points[:, 1]  # the four comparisons, column by column
            over = (px >= s_lo[0]) & (px <= s_hi[0]) & (py >= s_lo[1]) & (py <= s_hi[1])
            if over.any():
                heights = surface_heights(support, points[over, :2], side="top")
                index = np.nonzero(over)[0]
                found = np.isfinite(heights)
                below[index[found]] = np.maximum(below[index[found]], heights[found])
            under.append(_upper_within(support, lo, hi))
        gaps = points[:, 2] - below
        theirs = np.concatenate(under) if under else np.zeros((0, 3))
        if len(theirs):
            moved = self.vertices @ rotation.T + shift  # this pose is asked about once
            # the heights of the grid side_grid builds for the moved mesh (the same faces, chosen from the turned
            # normals), without building its arrays
            underside = fresh_surface_heights(_pose_faces(self.mesh).triangles(moved, rotation, "bottom"),
                                              theirs[:, :2], side="bottom")
            found = np.isfinite(underside)
            gaps = np.concatenate([gaps, underside[found] - theirs[found, 2]])
            points = np.concatenate([points, theirs[found]])
        own = np.zeros(len(gaps), dtype=bool)
        own[: len(below)] = True
        keep = gaps >= -self.band
        return points[keep], gaps[keep], own[keep]


def _pivot(
    touching: np.ndarray, centre: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray | None]:
    """The margin of ``centre`` over the touching points' polygon, and the pivot point and axis to turn about.

    The axis is None when the centre is over the polygon.  Otherwise it is the
    hull edge nearest the centre (through both its contacts), or, when the
    nearest hull point is a contact, the horizontal line through it across the
    direction to the centre; its sense makes gravity's torque about it positive.
    """
    margin, nearest, feature = support_margin(touching[:, :2], centre[:2])
    if margin >= 0.0:
        return margin, touching[feature[0]], None
    if len(feature) == 2 and np.linalg.norm(touching[feature[1], :2] - touching[feature[0], :2]) > _ON_AXIS:
        pivot, other = touching[feature[0]], touching[feature[1]]
        axis = other - pivot
    else:
        pivot = touching[feature[0]]
        away = centre[:2] - nearest
        axis = np.array([-away[1], away[0], 0.0])
    axis = axis / np.linalg.norm(axis)
    torque = np.cross(centre - pivot, [0.0, 0.0, -1.0]) @ axis
    return margin, pivot, axis if torque >= 0.0 else -axis


def settle(
    mesh: trimesh.Trimesh,
    transform: np.ndarray,
    supports: Sequence[trimesh.Trimesh],
    drop_limit: float,
    *,
    max_tilt_degrees: float = MAX_TILT_DEGREES,
    max_turns: int = MAX_TURNS,
    min_tip_degrees: float = MIN_TIP_DEGREES,
    min_margin: float = MIN_MARGIN,
    touch: float = TOUCH,
    clearance: float = SETTLE_CLEARANCE,
    report: dict | None = None,
) -> Settled:
    """Lower an item onto the floor and the surfaces ``supports``, then turn it about its contact until it rests.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The item in its local frame, centre of mass at the origin.
    transform : (4, 4) float
        Its starting pose (local -> container frame), above whatever is beneath.
    supports : sequence of trimesh.Trimesh
        Closed meshes in the container frame it may come to rest on (the floor ``z = 0`` always counts).
    drop_limit : float
        Lower it by at most this much (metres).
    max_tilt_degrees : float
        Reject a placement that turns further in all.
    max_turns : int
        Reject a placement that needs more turns.
    min_tip_degrees : float
        Reject a rest, other than on the bare floor, that a smaller tilt would tip
        (the centre of mass too near the border of the touching points' polygon for its height).
    min_margin : float
        ... or whose centre of mass lies less than this inside that polygon.
    touch : float
        A point within this vertical gap of a surface touches it.
    clearance : float
        The gap left under the point it was lowered or turned onto.
    report : dict, optional
        Filled with what the answer depended on: ``"consulted"``, the sorted indices of the supports
        that passed the bounds test at some pose tried (the others were never asked about), and
        ``"box"``, the low and high corners of the box of the item's points over every pose tried (a
        support whose bounds miss this box, as the test tells, would not have been asked either).
        So the same item, start and drop limit on supports that hold the consulted ones, in the
        same relative order, and otherwise only supports the test rejects against the box, settle the
        same way (:class:`~anyorder.oracle.planner.HeightmapPlanner` keeps such answers).

    Returns
    -------
    Settled

    Examples
    --------
    A brick whose centre of mass is 4 cm past the edge of a block tips; one
    that hangs 1 cm over the edge is only lowered:

    >>> import numpy as np, trimesh
    >>> block = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.1, 0.1, 0.05]])
    >>> brick = trimesh.creation.box((0.1, 0.05, 0.02))
    >>> start = np.eye(4)
    >>> start[:3, 3] = (0.14, 0.05, 0.062)
    >>> settle(brick, start, [block], 0.01).reason
    'it would tilt more than 10 degrees before resting'
    >>> start[:3, 3] = (0.06, 0.05, 0.062)
    >>> rest = settle(brick, start, [block], 0.01)
    >>> rest.reason, rest.turns, round(float(rest.transform[2, 3]), 3)
    (None, 0, 0.06)

    An item set on two blocks of different heights is turned about the higher
    one until it rests on both:

    >>> low = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.05, 0.1, 0.05]])
    >>> high = trimesh.creation.box(bounds=[[0.15, 0.0, 0.0], [0.2, 0.1, 0.055]])
    >>> plank = trimesh.creation.box((0.2, 0.08, 0.01))
    >>> start[:3, 3] = (0.1, 0.05, 0.0601)
    >>> rest = settle(plank, start, [low, high], 0.01)
    >>> rest.reason, rest.turns, round(rest.tilt_degrees, 2)
    (None, 1, 1.91)
    """
    band = max(4.0 * touch, 0.002)
    gaps_at = _Gaps(mesh, supports, band)
    try:
        return _settle(gaps_at, transform, drop_limit, max_tilt_degrees, max_turns, min_tip_degrees, min_margin,
                       touch, clearance)
    finally:
        if report is not None:
            report["consulted"] = sorted(gaps_at.consulted)
            report["box"] = (gaps_at.box_low.copy(), gaps_at.box_high.copy())


def _settle(
    gaps_at: _Gaps, transform: np.ndarray, drop_limit: float, max_tilt_degrees: float, max_turns: int,
    min_tip_degrees: float, min_margin: float, touch: float, clearance: float,
) -> Settled:
    """:func:`settle` with its gap function built."""
    current = np.array(transform, dtype=float)
    points, gaps, own = gaps_at(current)
    if not len(gaps):  # every sample lies deeper than the band below the surfaces over it: it starts inside them
        return Settled(None, "it starts inside the items beneath it", 0.0, 0)
    drop = min(float(gaps.min()) - clearance, drop_limit)
    if drop > 0.0:
        current[2, 3] -= drop
        points = points.copy()
        points[own, 2] -= drop  # the item's points move down, the surfaces' stay; every gap closes by ``drop``
        gaps = gaps - drop
    turns = 0
    while True:
        touching = points[gaps <= touch]
        tilt = _angle_between(current, transform)
        if not len(touching):
            return Settled(None, "nothing beneath it within reach to rest on", tilt, turns)
        margin, pivot, axis = _pivot(touching, current[:3, 3])
        if axis is None:
            tip = _tip_degrees(margin, touching, current[:3, 3])
            off_floor = float(touching[:, 2].max()) > touch + clearance
            if off_floor and tip < min_tip_degrees:
                return Settled(None, f"the points it rests on are too close together: a tilt of {tip:.1f} degrees "
                               f"would tip it (at least {min_tip_degrees:g} needed off the floor)", tilt, turns)
            if off_floor and margin < min_margin:
                return Settled(None, f"its centre of mass is {1000 * margin:.1f} mm inside the points it rests on "
                               f"(at least {1000 * min_margin:g} mm needed off the floor)", tilt, turns)
            return Settled(current, None, tilt, turns, touching)
        if turns >= max_turns:
            reason = f"it does not come to rest within {max_turns} turns about new contacts (it rolls)"
            return Settled(None, reason, tilt, turns)
        turned = _turn_to_contact(gaps_at, current, points, gaps, pivot, axis, touch, clearance,
                                  max_tilt_degrees, transform)
        if isinstance(turned, str):
            return Settled(None, turned, tilt, turns)
        current, points, gaps = turned
        turns += 1


def _tip_degrees(margin: float, touching: np.ndarray, centre: np.ndarray) -> float:
    """The tilt (degrees) that would carry the centre of mass over the border of the support polygon."""
    height = max(float(centre[2] - touching[:, 2].mean()), 1e-9)
    return float(np.degrees(np.arctan2(max(margin, 0.0), height)))


def _turn_to_contact(
    gaps_at: _Gaps,
    current: np.ndarray,
    points: np.ndarray,
    gaps: np.ndarray,
    pivot: np.ndarray,
    axis: np.ndarray,
    touch: float,
    clearance: float,
    max_tilt_degrees: float,
    start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | str:
    """Turn about ``axis`` through ``pivot`` until a point off the axis comes within ``touch``; else why not."""
    lowest = min(-touch, float(gaps.min()))  # never deeper than it was, nor than ``touch``
    moved = False
    for _ in range(_NEWTON_STEPS):
        # how fast each gap closes per radian: the downward speed of the item's surface there
        offset = points - pivot
        rate = -(axis[0] * offset[:, 1] - axis[1] * offset[:, 0])  # np.cross(axis, offset)[:, 2], the same floats
        closing = rate > _ON_AXIS
        if not closing.any():
            return f"it tips over with nothing beneath to stop it"
        if moved and np.any(closing & (gaps <= touch)):
            break
        angle = float(np.min((np.maximum(gaps[closing], clearance) - clearance) / rate[closing]))
        for _ in range(_HALVINGS):
            candidate = _turn(current, axis, pivot, max(angle, 1e-7))
            if _angle_between(candidate, start) > max_tilt_degrees:
                return f"it would tilt more than {max_tilt_degrees:g} degrees before resting"
            new_points, new_gaps, _ = gaps_at(candidate)
            if len(new_gaps) and float(new_gaps.min()) >= lowest:
                break
            angle *= 0.5
        else:
            return "turning it about its contact would push it into the surface beneath"
        current, points, gaps = candidate, new_points, new_gaps
        moved = True
    return current, points, gaps
