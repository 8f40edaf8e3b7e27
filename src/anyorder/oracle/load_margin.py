"""The support margin of a load-bearing item on the floor: its load must act well inside what it stands on.

An item lying on the floor alone (nothing but the floor holds it up) may rest
with its centre of mass barely inside the points that really touch: the
resting-pose rule asks 1 mm, and settling's 2 mm margin (``MIN_MARGIN``) is
asked only of an item resting on others.  Unloaded, such an item stays.  Under
a load it may rock: a 10 g fork whose floor contacts within 0.1 mm form a thin
triangle 5 mm across, with the 61 g clamp laid over it, turned 10 degrees in
the physics replay although the model balanced it (the centre of mass of fork
and load 1.0 mm inside that triangle).  Where the load presses depends on
contact points that the scans and any engine's collision shapes place to about
1 mm, and a load six times the item's weight moves their combined centre of
mass by nearly as much.

So an item that stands on the floor alone and carries another item must
balance with its floor reaction acting at least ``LOAD_MARGIN`` (2 mm, the
margin settling asks of an item resting on others) inside the polygon of its
floor contacts within ``TOUCH_TOLERANCE``: the pile must stand with those
contacts replaced by contacts at the corners of the polygon shrunk by the
margin.  A force at the shrunk polygon's corners is a force anywhere inside it,
so the pile stands iff some equilibrium puts the combined centre of mass of the
item and what it carries (the resultant of its weight and its loads, where it
meets the floor) at least the margin inside its real support.  An item whose
polygon has no point that far inside carries nothing.  Items without a load are
not asked (their own rest is settling's and the resting pose's), nor items that
rest on other items or lean on walls for support (their body-body contacts
within 0.1 mm are not found reliably; see ``planner._touching_contacts``).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field

import numpy as np

from anyorder.oracle.contacts import ENVIRONMENT, FLOOR, Contact
from anyorder.oracle.geometry import hull_ring
from anyorder.oracle.stability import SUPPORT_MIN_NZ

LOAD_MARGIN = 0.002
"""Metres: a load-bearing item on the floor must balance with its load at least this far inside the polygon of its
floor contacts within ``TOUCH_TOLERANCE`` (settling's ``MIN_MARGIN``: four contact tolerances)."""
_UP = np.array([0.0, 0.0, 1.0])


def shrink_polygon(points_xy: np.ndarray, margin: float) -> np.ndarray:
    """The convex hull of ``points_xy`` shrunk by ``margin``: the points at least that far inside it.

    Parameters
    ----------
    points_xy : (k, 2) float
        The support points.
    margin : float
        How far inside (metres, positive).

    Returns
    -------
    (m, 2) float
        The corners of the shrunk polygon, counter-clockwise; empty (``(0, 2)``) when no point lies
        ``margin`` inside the hull (a hull thinner than twice the margin, a segment or a point).

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    >>> shrink_polygon(square, 0.25).round(6).tolist()
    [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]]
    >>> shrink_polygon(square, 0.6).shape
    (0, 2)
    """
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    corners = hull_ring(points)
    if len(corners) < 3:  # collinear or coincident: no inside
        return np.zeros((0, 2))
    ring = points[corners]  # counter-clockwise
    polygon = ring
    for start, end in zip(ring, np.roll(ring, -1, axis=0)):
        edge = end - start
        inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        polygon = _clip(polygon, inward, float(inward @ start) + margin)
        if not len(polygon):
            break
    return polygon


def _clip(polygon: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """The part of a convex polygon where ``normal . x >= offset`` (Sutherland-Hodgman against one line)."""
    side = polygon @ normal - offset
    out = []
    for k in range(len(polygon)):
        p, q, sp, sq = polygon[k], polygon[(k + 1) % len(polygon)], side[k], side[(k + 1) % len(polygon)]
        if sp >= 0.0:
            out.append(p)
        if (sp >= 0.0) != (sq >= 0.0):
            out.append(p + (q - p) * (sp / (sp - sq)))
    if len(out) < 3:
        return np.zeros((0, 2))
    return np.array(out)


@dataclass(frozen=True)
class LoadSupports:
    """The contacts of the load margin's balance, and the items it could not give a support.

    Attributes
    ----------
    contacts : list of Contact
        The contacts given, with each load-bearing floor item's floor contacts replaced by contacts at the
        corners of their polygon shrunk by the margin.
    carriers : tuple of str
        The load-bearing items standing on the floor alone whose floor contacts were replaced.
    narrow : tuple of str
        ... of them, those whose polygon has no point the margin inside (they cannot carry a load).
    """

    contacts: list = field(default_factory=list)
    carriers: tuple[str, ...] = ()
    narrow: tuple[str, ...] = ()


def floor_carriers(ids: Collection[str], contacts: Sequence[Contact]) -> list[str]:
    """The items of ``ids`` that carry another item of ``ids`` and stand on the floor alone, in the order of ``ids``.

    An item carries another when a contact between them pushes the other up (a normal at most about 84 degrees
    from vertical, ``SUPPORT_MIN_NZ``); it stands on the floor alone when the floor pushes it up and nothing else
    does.

    Examples
    --------
    >>> up = np.array([0.0, 0.0, 1.0])
    >>> floor = Contact("low", "floor", np.zeros(3), up)
    >>> on_it = Contact("high", "low", np.array([0.0, 0.0, 0.05]), up)
    >>> floor_carriers(["low", "high"], [floor, on_it])
    ['low']
    """
    present = set(ids)
    held_by: dict[str, set[str]] = {v: set() for v in present}
    for c in contacts:
        nz = float(c.normal[2])
        if c.a in present and nz >= SUPPORT_MIN_NZ and (c.b in present or c.b in ENVIRONMENT):
            held_by[c.a].add(c.b)
        if c.b in present and c.a in present and -nz >= SUPPORT_MIN_NZ:
            held_by[c.b].add(c.a)
    carrying = {w for v, below in held_by.items() for w in below if w in present}
    return [v for v in ids if v in carrying and held_by[v] == {FLOOR}]


def load_supports(ids: Collection[str], contacts: Sequence[Contact], margin: float = LOAD_MARGIN) -> LoadSupports:
    """The contacts on which the pile ``ids`` must stand for the load margin (see the module docstring).

    Parameters
    ----------
    ids : collection of str
        The bodies of the pile.
    contacts : sequence of Contact
        Its contacts, those with the floor within ``TOUCH_TOLERANCE`` (the planner's balance on the points that
        touch).
    margin : float
        Metres (``LOAD_MARGIN``).

    Returns
    -------
    LoadSupports

    Examples
    --------
    A slab 3 mm wide on the floor cannot carry a load 2 mm inside its edges; one 10 cm wide can:

    >>> up = np.array([0.0, 0.0, 1.0])
    >>> def pile(width):
    ...     corners = [(x, y, 0.0) for x in (0.0, 0.1) for y in (0.0, width)]
    ...     floor = [Contact("slab", "floor", np.array(p), up) for p in corners]
    ...     return floor + [Contact("brick", "slab", np.array([0.05, width / 2, 0.01]), up)]
    >>> load_supports(["slab", "brick"], pile(0.003)).narrow
    ('slab',)
    >>> wide = load_supports(["slab", "brick"], pile(0.1))
    >>> wide.carriers, wide.narrow, len(wide.contacts)
    (('slab',), (), 5)
    """
    carriers = floor_carriers(ids, contacts)
    if not carriers:
        return LoadSupports(list(contacts))
    chosen = set(carriers)
    kept = [c for c in contacts if not (c.a in chosen and c.b == FLOOR)]
    narrow = []
    for v in carriers:
        points = np.array([c.point for c in contacts if c.a == v and c.b == FLOOR])
        corners = shrink_polygon(points[:, :2], margin)
        if not len(corners):
            narrow.append(v)
            continue
        z = float(points[:, 2].mean())
        kept.extend(Contact(v, FLOOR, np.array([x, y, z]), _UP.copy()) for x, y in corners)
    return LoadSupports(kept, tuple(carriers), tuple(narrow))
