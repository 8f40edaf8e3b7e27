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
accepted only where something stops it.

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

from anyorder.oracle.geometry import support_margin, surface_heights

SETTLE_CLEARANCE = 5e-5
"""Metres: a settled item is left this far above the surface it was lowered or turned onto."""
TOUCH = 1e-4
"""Metres: a point of the item at most this far above a surface touches it (for the resting rule)."""
MAX_TILT_DEGREES = 10.0
"""Settling turns an item at most this far (degrees, in all) from its resting orientation."""
MAX_TURNS = 8
"""Settling turns an item at most this many times about a new contact."""
_EDGE_SPACING = 0.005  # points every 5 mm along edges longer than this (primitives have few vertices)
_NEWTON_STEPS = 6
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
    key = id(mesh)
    cached = _SAMPLES_CACHE.get(key)
    if cached is not None and cached[0] is mesh:
        _SAMPLES_CACHE.move_to_end(key)
        return cached[1]
    vertices = np.asarray(mesh.vertices, dtype=float)
    ends = vertices[mesh.edges_unique]
    length = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    points = [vertices]
    for count in np.unique(np.ceil(length[length > spacing] / spacing).astype(int)):
        pick = ends[np.ceil(length / spacing).astype(int) == count]
        if count < 2 or not len(pick):
            continue
        t = (np.arange(1, count) / count)[None, :, None]
        points.append((pick[:, :1] + t * (pick[:, 1:] - pick[:, :1])).reshape(-1, 3))
    out = np.concatenate(points)
    _SAMPLES_CACHE[key] = (mesh, out)
    while len(_SAMPLES_CACHE) > _SAMPLES_CACHE_SIZE:
        _SAMPLES_CACHE.popitem(last=False)
    return out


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


class _Gaps:
    """Vertical gaps between an item (at a transform) and the floor and surfaces below it."""

    def __init__(self, mesh: trimesh.Trimesh, supports: Sequence[trimesh.Trimesh], band: float) -> None:
        self.mesh = mesh
        self.local = sample_points(mesh)
        self.supports = list(supports)
        self.band = band

    def __call__(self, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k, 3) sample points and (k,) gaps (negative: below the surface), samples well inside dropped."""
        rotation, shift = transform[:3, :3], transform[:3, 3]
        points = self.local @ rotation.T + shift
        lo, hi = points.min(axis=0), points.max(axis=0)
        below = np.zeros(len(points))  # the floor
        out_points, out_gaps = [points], []
        moved: trimesh.Trimesh | None = None
        for support in self.supports:
            s_lo, s_hi = support.bounds
            if np.any(s_lo[:2] > hi[:2]) or np.any(s_hi[:2] < lo[:2]) or s_lo[2] > hi[2]:
                continue
            over = np.all((points[:, :2] >= s_lo[:2]) & (points[:, :2] <= s_hi[:2]), axis=1)
            if over.any():
                heights = surface_heights(support, points[over, :2], side="top")
                index = np.nonzero(over)[0]
                found = np.isfinite(heights)
                below[index[found]] = np.maximum(below[index[found]], heights[found])
            theirs = sample_points(support)
            theirs = theirs[np.all((theirs[:, :2] >= lo[:2]) & (theirs[:, :2] <= hi[:2]), axis=1)]
            theirs = theirs[theirs[:, 2] <= hi[2]]
            if len(theirs):
                if moved is None:
                    moved = trimesh.Trimesh(np.asarray(self.mesh.vertices) @ rotation.T + shift, self.mesh.faces,
                                            process=False)
                underside = surface_heights(moved, theirs[:, :2], side="bottom")
                found = np.isfinite(underside)
                out_points.append(theirs[found])
                out_gaps.append(underside[found] - theirs[found, 2])
        gaps = np.concatenate([points[:, 2] - below, *out_gaps])
        points = np.concatenate(out_points)
        # a point far below the surface over it is beside or under that surface, not on it
        keep = gaps >= -self.band
        return points[keep], gaps[keep]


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
    if len(feature) == 2:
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
    touch: float = TOUCH,
    clearance: float = SETTLE_CLEARANCE,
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
    touch : float
        A point within this vertical gap of a surface touches it.
    clearance : float
        The gap left under the point it was lowered or turned onto.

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
    current = np.array(transform, dtype=float)
    points, gaps = gaps_at(current)
    drop = min(float(gaps.min()) - clearance, drop_limit)
    if drop > 0.0:
        current[2, 3] -= drop
        points, gaps = _lowered(points, gaps, len(gaps_at.local), drop)
    turns = 0
    while True:
        touching = points[gaps <= touch]
        tilt = _angle_between(current, transform)
        if not len(touching):
            return Settled(None, "nothing beneath it within reach to rest on", tilt, turns)
        margin, pivot, axis = _pivot(touching, current[:3, 3])
        if axis is None:
            return Settled(current, None, tilt, turns, touching)
        if turns >= max_turns:
            return Settled(None, f"it keeps rolling after {max_turns} turns about new contacts", tilt, turns)
        turned = _turn_to_contact(gaps_at, current, points, gaps, pivot, axis, touch, clearance,
                                  max_tilt_degrees, transform)
        if isinstance(turned, str):
            return Settled(None, turned, tilt, turns)
        current, points, gaps = turned
        turns += 1


def _lowered(points: np.ndarray, gaps: np.ndarray, own: int, drop: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples after lowering the item by ``drop``: its own points move, every gap closes by ``drop``."""
    points = points.copy()
    # the item's own sample points come first (the surfaces' vertices stay where they are)
    mine = np.zeros(len(points), dtype=bool)
    mine[: min(own, len(points))] = True
    points[mine, 2] -= drop
    return points, gaps - drop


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
        rate = -np.cross(axis, points - pivot)[:, 2]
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
            new_points, new_gaps = gaps_at(candidate)
            if len(new_gaps) and float(new_gaps.min()) >= lowest:
                break
            angle *= 0.5
        else:
            return "turning it about its contact would push it into the surface beneath"
        current, points, gaps = candidate, new_points, new_gaps
        moved = True
    return current, points, gaps
