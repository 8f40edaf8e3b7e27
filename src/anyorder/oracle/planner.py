"""Offline-Pack on heightmaps: constructive placement scored by HM + DC, every placement verified.

Items are placed one at a time (paper Sec. V-A, VI-A, VI-B).  For an item, every
orientation (resting rotation x yaw) and every cell position is scored at once
on the heightmap (:mod:`anyorder.oracle.heightmap`):

* **HM** (heightmap minimisation): the height the item's top reaches, plus the
  mean empty gap left beneath it, both over the container height;
* **DC** (dependency count): how many placed items would become its
  ancestors, i.e. the items under its footprint and their own ancestors,
  times ``dc_weight``;
* a small pull towards the ``(0, 0)`` corner to break ties.

Scoring runs on heightmaps pooled over ``score_pool`` cells (a safe
over-estimate of resting heights, much cheaper); the chosen positions are then
evaluated exactly.  The prior plan's pose of a free item is tried before
anything else (Sec. VI-B matching).  Candidates are then verified best first,
at most ``max_tries`` per item (neighbours of a rejected position are skipped,
and so, without using a try, is an orientation in which the gripper finds no grasp
at all: a function of the item and the orientation alone, kept per planner, so a
planner's answer never depends on what it planned before); a
heightmap position (or a prior pose) is first settled onto the real surfaces
below it (:mod:`anyorder.oracle.settle`: lowered, then turned about its contact
until it rests on three points or a face, or rejected), and the settled pose is
checked for containment, non-interference (python-fcl, touching within the penetration
tolerance), a collision-free top-down load of item plus gripper (the first
grasp that loads; it is recorded in ``plan.grasps``), and static equilibrium
(active-set NNLS) of the bodies the new one touches, directly or through others (the
rest of the pile is unchanged), with the planner's margins: friction ``mu / 1.25``,
gravity tilted 3 degrees, the floor and walls within 0.1 mm, and an item on the
floor that carries another balanced with its load 2 mm inside its floor contacts
(:mod:`anyorder.oracle.load_margin`).  Finally the plan's CDG is built from the
placed bodies and repaired so that every down-set is a stable, loadable pile
(:func:`anyorder.oracle.cdg.exact_cdg`).  Before any of this, cheap capacity bounds
(:mod:`anyorder.oracle.capacity`: extents of every orientation, total volume) refute a request
the container cannot hold.

Order and buffer
----------------
With ``buffer = 0`` the plan's order puts the fixed items first and extends
``precedences``; among the items free to go next the planner prefers those
named in ``precedences``, then the prior plan's order, then the largest volume.
When the preferred item cannot be placed, the next free-to-go item is tried
(deferral keeps the order an extension of the precedences); when no free item
can be placed, packing starts again with the item that failed first among the
items free to go, and the items that failed in earlier attempts before it
(``retries`` times at most, 3 by default: flat lids that fit only on the floor
must go in before the items that would take the floor).  A restart that would
repeat its attempt step for step (the failing item was tried at every step where
it was free to go, as the next item of a required prefix is) is skipped: that
attempt counts as the last.  When the last attempt
reaches such a dead end, it is searched further before anything is refuted
(bounded backtracking): the last placement is undone and that item placed
elsewhere, away from the undone position (its next-best candidates in other
cells or orientations), then packing goes on; a dead end again undoes the
placement one further back (the last few placements are revisited, each once),
``backtracks`` times per plan call at most (6 by default).
A refutation names the item that failed in the natural order and lists the
placements undone and the restarts tried.

Floor only
----------
With ``floor_only`` (:meth:`HeightmapPlanner.floor_only_planner`) every item
goes on the container floor: only positions whose resting height is the floor
are candidates, the items are packed in the order of the floor they need at
least (their smallest footprint over the orientations, largest first), and a
position scores the share of the floor its footprint covers (plus a hundredth
of its height over the container's).  Such a plan has no supports but the
floor, so its CDG holds only the rolling items a neighbour stops and the loads a
neighbour is in the way of; often it has no edge at all and packs in every order.
A request whose items' smallest footprints (over the orientations low enough for
the container) cover more cells than the floor has is refused at once: not a
proof (an overhang may lie over another item's cells), but this planner would
find no floor for one of them.

With ``buffer = k > 0`` (Offline-Pack-Buf, Sec. VIII-A) the precedences describe
an *arrival* order: the arrival order ``a`` is the fixed items, then a linear
extension of ``precedences`` chosen as above (reported in ``stats["arrival"]``).
Items are packed while they arrive, and up to k arrived items may wait in the
buffer: one is held back while a larger item is still to come (and the buffer
has room), or while it does not fit yet.  The returned plan promises: packing
``plan.order`` while items arrive in ``a`` never holds more than k arrived,
unpacked items, so ``a`` is k-buffer-compatible with ``plan.cdg``
(:func:`buffer_load` measures it).  ``plan.order`` need not extend the
precedences then.
"""

from __future__ import annotations

import copy
import heapq
import itertools
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import fcl
import numpy as np
import trimesh

from anyorder.deadline import check_planning_deadline
from anyorder.errors import Infeasible, InputError
from anyorder.graphs import connected_components
from anyorder.model import CDG, Container, Edge, Item, ItemId, Plan, Pose
from anyorder.oracle.base import FRICTION_SAFETY, TILT_MARGIN_DEGREES, TOUCH_TOLERANCE, PhysicsParams, PlanFailure
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.capacity import capacity_refutation, shape_orientations
from anyorder.oracle.cdg import exact_cdg
from anyorder.oracle.collision import CollisionScene, contained, fcl_object
from anyorder.oracle.contacts import ENVIRONMENT, environment_contacts, pair_contacts
from anyorder.oracle.correlation import MapCorrelation
from anyorder.oracle.geometry import ItemShape, make_pose, place
from anyorder.oracle.gripper import Gripper, grasp_candidates, gripper_mesh
from anyorder.oracle.heightmap import DEFAULT_RESOLUTION, Heightmap, OrientedMaps, cached_oriented_maps
from anyorder.oracle.items import load_shape
from anyorder.oracle.load_margin import LOAD_MARGIN, load_supports
from anyorder.oracle.loading import loading_blocked, loading_obstructions
from anyorder.oracle.request import check_request, linear_extension
from anyorder.oracle.settle import Settled, out_of_reach, settle
from anyorder.oracle.stability import pile_equilibrium
from anyorder.oracle.triangle_grid import column_extremes

# Rasterised orientations by (source, mass, density, yaw steps, resolution), least recently used first.
_MAPS_CACHE: OrderedDict[tuple, tuple[trimesh.Trimesh, list[OrientedMaps]]] = OrderedDict()
_MAPS_CACHE_SIZE = 256
_CORNER_WEIGHT = 1e-3
# With ``floor_only`` a position scores the share of the floor the item covers, plus this weight times its
# height over the container's: of two orientations with one footprint, the lower (it stands more steadily).
_FLOOR_TOP_WEIGHT = 0.01
# Added to the score of a position whose centre of mass is not over its support: more than
# any HM difference, so such positions are tried only after every supported one.
_UNSUPPORTED_PENALTY = 10.0
_UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
_DIRECTIONS = np.array([[np.cos(t), np.sin(t)] for t in np.arange(8) * np.pi / 8])
# Settled poses a planner keeps, by (item mesh, start pose, drop limit), least recently asked first.
_SETTLE_MEMO_SIZE = 4096
_SETTLE_ENTRIES_PER_START = 8
_FIXED_PILES = 64  # containers with their fixed items kept by a planner
_PLACEMENT_MEMO_SIZE = 1024  # answers of one item's placement search a planner keeps, least recently asked first


def _body_key(body: PlacedBody) -> tuple:
    """What a placed body's mesh is made from: its item's mesh (by identity) and its pose, or the mesh itself."""
    if body.local_mesh is not None and body.transform is not None:
        return (id(body.local_mesh), np.asarray(body.transform, dtype=float).tobytes())
    return (id(body.mesh),)


@dataclass
class _SettleEntry:
    """One settling answer and what it depended on (:func:`~anyorder.oracle.settle.settle`'s ``report``)."""

    mesh: trimesh.Trimesh  # the item's mesh (held, so that its id is not reused while kept)
    consulted: tuple[tuple, ...]  # the keys of the supports asked about, in the order given
    low: np.ndarray  # the box of the item's points over every pose tried
    high: np.ndarray
    settled: Settled
    held: list  # the meshes the keys name

    def holds_for(self, bodies: Sequence[PlacedBody]) -> bool:
        """Would settling on ``bodies`` ask about the same supports, in the same order, and no other?"""
        wanted = set(self.consulted)
        found = []
        for body in bodies:
            key = _body_key(body)
            if key in wanted:
                found.append(key)
                continue
            if out_of_reach(body.mesh.bounds, self.low, self.high):  # settling's test, against every pose it tried
                continue
            return False
        return tuple(found) == self.consulted


@dataclass(frozen=True)
class _PlacementEntry:
    """One item's placement search answered: why it failed, or what joined the pile (the arguments of
    :meth:`HeightmapPlanner._accept` after the item's id)."""

    mesh: trimesh.Trimesh  # the item's mesh, and the pile's (held, so that the ids in the key stay theirs)
    held: tuple[trimesh.Trimesh, ...]
    reason: str | None
    accepted: tuple[Any, ...] | None  # (body, pose, verdict, grid) on success


def _touching_group(start: ItemId, contacts: Sequence[Any], environment: Sequence[str]) -> set[ItemId]:
    """The bodies linked to ``start`` by chains of body-body contacts (the floor and walls do not link)."""
    links: dict[ItemId, set[ItemId]] = {}
    for c in contacts:
        if c.b not in environment:
            links.setdefault(c.a, set()).add(c.b)
            links.setdefault(c.b, set()).add(c.a)
    return set(next(g for g in connected_components({start, *links}, links) if start in g))


def _touching_contacts(contacts: Sequence[Any], environment_touching: Sequence[Any]) -> list:
    """The contacts of the balance on the points that touch: between bodies as found (within the contact margin),
    with the floor and walls those within ``TOUCH_TOLERANCE`` (``environment_touching``).

    The floor and walls are planes, so their contacts within 0.1 mm are found exactly (every vertex within 0.1 mm);
    between two meshes the vertex and edge features found within 0.1 mm miss an edge that lies across a face
    between its end vertices (a can on the rim of the cups: one point found against settling's 55), so those keep
    the 0.5 mm tolerance.
    """
    return [c for c in contacts if c.b not in ENVIRONMENT] + list(environment_touching)


def buffer_load(arrival: Sequence[ItemId], order: Sequence[ItemId]) -> int:
    """The most arrived-but-unpacked items held when packing ``order`` as items arrive in ``arrival``.

    Items are packed greedily: after each arrival, the next items of ``order``
    are packed as long as they have arrived.

    Examples
    --------
    >>> buffer_load(["a", "b", "c"], ["a", "b", "c"])
    0
    >>> buffer_load(["a", "b", "c"], ["c", "a", "b"])
    2
    """
    arrived: set[ItemId] = set()
    packed = 0
    worst = 0
    for v in arrival:
        arrived.add(v)
        while packed < len(order) and order[packed] in arrived:
            packed += 1
        worst = max(worst, len(arrived) - packed)
    return worst


def _least_footprint(maps: Sequence[OrientedMaps], height: float) -> float:
    """The fewest heightmap cells the item covers in an orientation low enough for the container (inf: none is)."""
    cells = [float(m.footprint.sum()) for m in maps if m.extents[2] <= height + 1e-9]
    return min(cells, default=float("inf"))


def most_frequent(reasons: Sequence[str]) -> str:
    """The reason given most often, the first of them to occur on a tie (never the order of a set of strings,
    which changes from one process to the next).

    Examples
    --------
    >>> most_frequent(["too high", "blocked", "blocked", "too high"])
    'too high'
    >>> most_frequent(["too high", "blocked", "blocked"])
    'blocked'
    """
    return max(reasons, key=reasons.count)


@dataclass
class _Candidate:
    score: float
    orientation: int
    i: int
    j: int
    z: float


@dataclass
class _Verdict:
    """The outcome of verifying one placement: why not, or the gripper mesh and new contacts."""

    reason: str | None
    tool: Any = None
    grasp: tuple[float, ...] = ()
    contacts: list = field(default_factory=list)
    touching: list = field(default_factory=list)  # the new contacts with the floor and walls within TOUCH_TOLERANCE


@dataclass
class _Pile:
    """What is in the container while one plan is built."""

    container: Container
    heightmap: Heightmap
    scene: CollisionScene
    bodies: dict[ItemId, PlacedBody] = field(default_factory=dict)
    poses: dict[ItemId, Pose] = field(default_factory=dict)
    contacts: list = field(default_factory=list)
    touching: list = field(default_factory=list)  # the contacts with the floor and walls within TOUCH_TOLERANCE
    cells: dict[ItemId, tuple[int, int, int, int]] = field(default_factory=dict)
    ancestors: dict[ItemId, frozenset[ItemId]] = field(default_factory=dict)
    tools: dict[ItemId, Any] = field(default_factory=dict)
    grasps: dict[ItemId, tuple[float, ...]] = field(default_factory=dict)
    order: list[ItemId] = field(default_factory=list)
    # heightmap positions (orientation, i, j) an item may not take: a backtracking search undid them
    banned: dict[ItemId, frozenset[tuple[int, int, int]]] = field(default_factory=dict)
    # what was put in, in order: (item, id of its mesh, mass, pose, how) with how "fixed", "pose" (placed at a pose
    # the heightmap rasterises anew) or the heightmap cell (i, j, z) it was placed at; the pile is a function of it
    trail: tuple[tuple[Any, ...], ...] = ()
    held: tuple[trimesh.Trimesh, ...] = ()  # the meshes of the trail, in order, so that their ids stay theirs

    def snapshot(self) -> _Pile:
        """A copy that :meth:`restore` can bring back (the bodies and meshes themselves are shared)."""
        return _Pile(
            self.container, self.heightmap.copy(), self.scene.copy(), dict(self.bodies), dict(self.poses),
            list(self.contacts), list(self.touching), dict(self.cells), dict(self.ancestors), dict(self.tools),
            dict(self.grasps), list(self.order), dict(self.banned), self.trail, self.held,
        )

    def restore(self, saved: _Pile) -> None:
        """Go back to ``saved`` (a :meth:`snapshot`), in place."""
        fresh = saved.snapshot()
        for name in self.__dataclass_fields__:
            setattr(self, name, getattr(fresh, name))


class HeightmapPlanner:
    """The geometric Offline-Pack oracle: constructive HM + DC search on heightmaps, verified.

    Parameters
    ----------
    resolution : float
        Heightmap cell side, metres.
    yaw_steps : int
        Yaw angles tried per resting rotation.
    gripper : Gripper, optional
        The tool loaded with each item (default ``Gripper()``).
    params : PhysicsParams
        Friction, contact margin and penetration tolerance of every check.
    dc_weight : float
        Weight of one would-be ancestor against HM (which is in container heights).
    gap_weight : float
        Weight of the mean empty gap beneath the item.
    max_tries : int
        Verified candidates per item before it is declared not to fit.
    retries : int
        Without a buffer: when an item does not fit, pack again from the start
        with it first among the items free to go (at most this many times).
    score_pool : int
        Positions are scored on heightmaps pooled over this many cells a side
        (a safe over-estimate of the resting height, much faster); the chosen
        ones are then evaluated exactly.  1 scores exactly.
    backtracks : int
        Without a buffer, before a refutation: when no item free to go can be
        placed in the last attempt, undo the last placement and place that item
        elsewhere (its next-best candidates, away from the undone position), at
        most this many times per plan call.
    tilt_margin : float
        Degrees; every pile must also balance with gravity tilted this much
        towards eight directions (``TILT_MARGIN_DEGREES``, 3).  0 checks
        upright balance only (a frictionless model, where any tilt slides).
    touching_balance : bool
        Every pile must also balance upright with its contacts with the floor
        and walls within ``TOUCH_TOLERANCE`` (0.1 mm) alone, the points that
        really touch (default True).
    load_margin : float
        Metres; with ``touching_balance``, an item standing on the floor alone
        that carries another must also balance with its load at least this far
        inside the polygon of its floor contacts within ``TOUCH_TOLERANCE``
        (``LOAD_MARGIN``, 2 mm; :mod:`anyorder.oracle.load_margin`).  0 leaves
        it out.
    floor_only : bool
        Every item on the container floor (no item on another), the items needing the most floor first,
        each position scored by the share of the floor it covers; see :meth:`floor_only_planner`.

    Attributes
    ----------
    stats : dict
        Of the last :meth:`plan` call: ``candidates`` (positions scored),
        ``verifications`` (candidates verified), ``rejections`` (by check),
        ``ungraspable`` (candidates passed over: their orientation offers no
        grasp), ``seconds``, ``arrival`` (buffered requests).  Apart from the
        timings and ``settles_reused``, the same whatever the planner planned
        before.

    Examples
    --------
    >>> from anyorder.model import Container, Item
    >>> planner = HeightmapPlanner(resolution=0.01)
    >>> items = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05")]
    >>> plan = planner.plan(items, Container("c", 0.3, 0.2, 0.1))
    >>> sorted(plan.order), plan.cdg.edges
    (['a', 'b'], ())
    """

    name = "heightmap"  # recorded in a certificate's informational solver block
    # Skip a restart that would repeat its attempt step for step (see _pack_unbuffered); False restarts anyway,
    # as the planner did before, which the tests compare against.
    skip_repeated_restarts = True

    def __init__(
        self,
        resolution: float = DEFAULT_RESOLUTION,
        yaw_steps: int = 4,
        gripper: Gripper | None = None,
        params: PhysicsParams = PhysicsParams(),
        dc_weight: float = 0.1,
        gap_weight: float = 1.0,
        max_tries: int = 12,
        retries: int = 3,
        score_pool: int = 3,
        backtracks: int = 6,
        tilt_margin: float = TILT_MARGIN_DEGREES,
        touching_balance: bool = True,
        load_margin: float = LOAD_MARGIN,
        floor_only: bool = False,
    ) -> None:
        if not resolution > 0:
            raise InputError(f"the heightmap resolution must be positive, got {resolution!r}")
        from anyorder.limits import MAX_YAW_STEPS

        if not 1 <= yaw_steps <= MAX_YAW_STEPS:
            raise InputError(f"yaw_steps must lie in 1..{MAX_YAW_STEPS}, got {yaw_steps!r}")
        if max_tries < 1:
            raise InputError(f"max_tries must be at least 1, got {max_tries!r}")
        if score_pool < 1:
            raise InputError(f"score_pool must be at least 1, got {score_pool!r}")
        if retries < 0:
            raise InputError(f"retries must be non-negative, got {retries!r}")
        if backtracks < 0:
            raise InputError(f"backtracks must be non-negative, got {backtracks!r}")
        if not 0.0 <= tilt_margin < 45.0:
            raise InputError(f"tilt_margin must lie in [0, 45) degrees, got {tilt_margin!r}")
        if not 0.0 <= load_margin < 0.05:
            raise InputError(f"load_margin must lie in [0, 0.05) metres, got {load_margin!r}")
        self.resolution = float(resolution)
        self.yaw_steps = int(yaw_steps)
        self.gripper = gripper if gripper is not None else Gripper()
        self.params = params
        # every equilibrium the planner checks (placements and the CDG's down-sets) has a friction margin
        self._balance_params = replace(params, mu=params.mu / FRICTION_SAFETY)
        self.dc_weight = float(dc_weight)
        self.gap_weight = float(gap_weight)
        self.max_tries = int(max_tries)
        self.retries = int(retries)
        self.score_pool = int(score_pool)
        self.backtracks = int(backtracks)
        self.tilt_margin = float(tilt_margin)
        self.touching_balance = bool(touching_balance)
        self.load_margin = float(load_margin)
        self.floor_only = bool(floor_only)
        self._backtracks_left = 0
        self._repeat_skipped = False  # the last unbuffered attempt searched its dead end at once (see below)
        self.stats: dict[str, Any] = {}
        # grasp candidates by item and rotation, computed with the centre of mass at the origin (see _turned_grasps)
        self._grasp_cache: dict[tuple, tuple[trimesh.Trimesh, list[np.ndarray]]] = {}
        # settling answers by (item mesh, start, drop limit), each with the supports it depended on (exact reuse)
        self._settled: OrderedDict[tuple, list[_SettleEntry]] = OrderedDict()
        # the container with its fixed items, by container and fixed items (see _start_pile)
        self._fixed_piles: OrderedDict[tuple, tuple[tuple[trimesh.Trimesh, ...], _Pile]] = OrderedDict()
        # one item's placement answers by the pile's trail and the request (see _place_item)
        self._placements: OrderedDict[tuple, _PlacementEntry] = OrderedDict()

    def reduced_effort(self) -> HeightmapPlanner:
        """A planner for speculative requests: the same settings and caches, no backtracking.

        The two planners share their kept answers (settling, grasps), so a
        request asked of one and then of the other costs less the second time.  Where the reduced planner
        finds a plan, this planner finds the same one (backtracking starts only at a dead end that would
        otherwise be reported); where it fails, this planner may still pack the request.

        Examples
        --------
        >>> planner = HeightmapPlanner(resolution=0.01)
        >>> quick = planner.reduced_effort()
        >>> quick.backtracks, planner.backtracks, quick._settled is planner._settled
        (0, 6, True)
        """
        quick = copy.copy(self)  # shallow: the caches are the same objects
        quick.backtracks = 0
        quick.stats = {}
        return quick

    def floor_only_planner(self) -> HeightmapPlanner:
        """A planner that puts every item on the container floor: plans whose CDG has few edges, often none.

        Only rolling items stopped by a neighbour (and a neighbour in the way of a load) then depend on
        another item, so such a plan packs in nearly any arrival order; a plan with no edges at all
        packs in every order, which certifies QOP and NDOP at once.  The items needing the most floor
        go first.  The two planners share their settling and grasp answers, not their kept
        placements (a placement's answer depends on the rule).

        Examples
        --------
        >>> from anyorder.model import Container, Item
        >>> flat = HeightmapPlanner(resolution=0.01).floor_only_planner()
        >>> items = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05")]
        >>> plan = flat.plan(items, Container("c", 0.3, 0.2, 0.1))
        >>> sorted(round(p.translation[2], 3) for p in plan.poses.values()), plan.cdg.edges  # each on a side face
        ([0.05, 0.05], ())
        """
        flat = copy.copy(self)  # shallow: the settling and grasp caches are the same objects
        flat.floor_only = True
        flat.stats = {}
        flat._placements = OrderedDict()
        return flat

    # --- shapes -------------------------------------------------------------

    def _key(self, shape: ItemShape) -> tuple[str, float, float, int]:
        item = shape.item
        return (item.source, -1.0 if item.mass is None else item.mass, item.density, self.yaw_steps)

    def _orientations(self, shape: ItemShape) -> list[OrientedMaps]:
        """Every orientation of the item, rasterised (shared by all planners: a mesh's maps never change; kept on
        disk too, :func:`~anyorder.oracle.heightmap.cached_oriented_maps`)."""
        key = (*self._key(shape), self.resolution)
        cached = _MAPS_CACHE.get(key)
        if cached is None or cached[0] is not shape.mesh:  # a mesh file edited on disk is a new mesh
            maps = cached_oriented_maps(shape.mesh, shape_orientations(shape, self.yaw_steps), self.resolution)
            cached = (shape.mesh, maps)
            _MAPS_CACHE[key] = cached
            while len(_MAPS_CACHE) > _MAPS_CACHE_SIZE:
                _MAPS_CACHE.popitem(last=False)
        _MAPS_CACHE.move_to_end(key)
        return cached[1]

    # --- the public entry ---------------------------------------------------

    def plan(
        self,
        items: Sequence[Item],
        container: Container,
        *,
        fixed: Mapping[ItemId, Pose] | None = None,
        prior: Plan | None = None,
        precedences: Sequence[Edge] = (),
        buffer: int = 0,
    ) -> Plan | PlanFailure:
        """Pack ``items`` into ``container`` (see the module docstring for the order and buffer rules).

        Returns
        -------
        Plan or PlanFailure
            A failure names the first item that could not be placed.

        Raises
        ------
        InputError
            On a malformed request (unknown or duplicate items, cyclic precedences,
            a free item required before a fixed one) or a bad item source.
        TimeLimitReached
            When the caller's :func:`~anyorder.deadline.planning_deadline`
            passes before the plan is done (checked before every placement tried).
        """
        start = time.perf_counter()
        fixed = dict(fixed or {})
        ids, required = check_request(items, fixed, precedences, buffer)
        by_id = {it.id: it for it in items}
        shapes = {v: load_shape(by_id[v]) for v in ids}
        self.stats = {"candidates": 0, "verifications": 0, "rejections": {}, "seconds": 0.0, "backtracks": []}
        self._backtracks_left = self.backtracks
        try:
            refuted = capacity_refutation(
                shapes, container, yaw_steps=self.yaw_steps, tolerance=self.params.penetration_tolerance, fixed=fixed
            )
            if refuted is not None:
                self.stats["refuted_by"] = "capacity bound"
                return self._fail(refuted[1], refuted[0], start)
            named = {v for e in required.edges for v in e}
            prior_rank = {v: i for i, v in enumerate(prior.order)} if prior is not None else {}
            urgent: list[ItemId] = []  # items that failed late in an earlier attempt go first when free to
            if self.floor_only:  # the floor is what runs out: the items that need most of it go first
                size = {v: _least_footprint(self._orientations(shapes[v]), container.height) for v in ids}
                floor = Heightmap(container, self.resolution).heights.size
                if sum(size[v] for v in ids if v not in fixed) > floor:
                    # Their smallest footprints cover more cells than the floor has.  Not a proof (an item's
                    # overhang may lie over another's cells), but this planner would find no floor for some item.
                    self.stats["refuted_by"] = "floor area"
                    return self._fail("the items' smallest footprints need more floor than the container has",
                                      None, start)
            else:  # the largest volume first
                size = {v: float(shapes[v].mesh.volume) for v in ids}

            def priority(v: ItemId) -> tuple[int, int, int, float]:
                rank = urgent.index(v) if v in urgent else len(urgent)
                return (rank, 0 if v in named else 1, prior_rank.get(v, len(ids)), -size[v])

            prior_poses = {} if prior is None else dict(prior.poses)
            first_failure: tuple[str, ItemId | None] = ("", None)
            for attempt in range(self.retries + 1):
                pile = self._start_pile(container, fixed, shapes)
                if buffer == 0:
                    def last(failure: tuple[str, ItemId], attempt: int = attempt) -> bool:
                        return failure[1] in urgent or attempt == self.retries

                    failure = self._pack_unbuffered(pile, required, fixed, shapes, priority, prior_poses, last)
                    final = self._repeat_skipped
                else:
                    arrival = linear_extension(required, list(fixed), priority)
                    self.stats["arrival"] = list(arrival)
                    failure = self._pack_buffered(pile, arrival, fixed, shapes, priority, prior_poses, buffer)
                    final = False
                if failure is None:
                    break
                first_failure = failure if attempt == 0 else first_failure
                if buffer or final or failure[1] is None or failure[1] in urgent or attempt == self.retries:
                    reason = first_failure[0]  # the reason in the natural order, then what else was tried
                    tried = []
                    if self.stats["backtracks"]:
                        undone = self.stats["backtracks"]
                        plural = "s" if len(undone) > 1 else ""
                        tried.append(f"{len(undone)} placement{plural} undone and placed elsewhere ({', '.join(undone)})")
                    if urgent:
                        restarts = "; ".join(f"{', '.join(urgent[: k + 1])} first" for k in range(len(urgent)))
                        tried.append(f"packed again {len(urgent)} times: {restarts}")
                    if tried:
                        reason += f" ({'; '.join(tried)}; each failed)"
                    return self._fail(reason, first_failure[1], start)
                urgent.append(failure[1])
                self.stats["retries"] = attempt + 1
            try:
                cdg = self._cdg(pile)
            except Infeasible as exc:  # every prefix was verified, so this flags a disagreement between checks
                return self._fail(f"the packed plan fails its own dependency check: {exc.reason}", None, start)
        finally:
            self.stats["seconds"] = time.perf_counter() - start
        poses = {v: pile.poses[v] for v in pile.order}
        return Plan(tuple(pile.order), poses, cdg, {v: pile.grasps[v] for v in pile.order if v in pile.grasps})

    # --- request-level steps --------------------------------------------------

    def _fail(self, reason: str, item: ItemId | None, start: float) -> PlanFailure:
        self.stats["seconds"] = time.perf_counter() - start
        return PlanFailure(reason, item=item, stats=dict(self.stats))

    def _start_pile(
        self, container: Container, fixed: Mapping[ItemId, Pose], shapes: Mapping[ItemId, ItemShape]
    ) -> _Pile:
        """The container with the fixed items in it, placed in their order.

        A function of the container, the fixed items (id, mesh, mass, pose) in order and the planner's settings
        alone, so it is kept and given as a copy; a new one starts from the kept pile of its longest kept
        prefix (QOP asks for plans around the prefixes of its policy tree, each a node's parent's and one item
        more) and places the rest, as a fresh build would after that prefix.
        """
        entries = tuple((v, id(shapes[v].mesh), shapes[v].mass, pose) for v, pose in fixed.items())
        meshes = tuple(shapes[v].mesh for v in fixed)
        start = 0
        pile = None
        for length in range(len(entries), 0, -1):
            kept = self._fixed_piles.get((container, entries[:length]))
            if kept is not None and all(a is b for a, b in zip(kept[0], meshes)):  # the ids are still theirs
                self._fixed_piles.move_to_end((container, entries[:length]))
                start, pile = length, kept[1].snapshot()
                break
        if pile is None:
            pile = _Pile(container, Heightmap(container, self.resolution), CollisionScene())
        if start == len(entries):
            return pile
        for v, pose in list(fixed.items())[start:]:
            self._accept(pile, v, place(shapes[v], pose), pose, None, None)
        self._fixed_piles[(container, entries)] = (meshes, pile.snapshot())  # the meshes held: their ids stay theirs
        while len(self._fixed_piles) > _FIXED_PILES:
            self._fixed_piles.popitem(last=False)
        return pile

    def _pack_unbuffered(
        self,
        pile: _Pile,
        required: CDG,
        fixed: Mapping[ItemId, Pose],
        shapes: Mapping[ItemId, ItemShape],
        priority: Callable[[ItemId], tuple],
        prior_poses: Mapping[ItemId, Pose],
        last: Callable[[tuple[str, ItemId]], bool],
    ) -> tuple[str, ItemId] | None:
        """Place items as the precedences allow, best priority first; None, or (reason, item) on failure.

        A dead end (no item free to go can be placed) of the last attempt (``last(failure)``)
        is searched further before it is reported: the last placement is undone and its item
        placed elsewhere, up to the planner's ``backtracks`` budget.  So is a dead end whose
        restart would repeat this attempt step for step: its failing item was tried at every
        step where it was free to go (never passed over for another item), so putting it first
        changes no choice: every placement meets the same pile and the same candidates (whether an
        orientation offers a grasp is a function of the item and the orientation alone, the same
        in every attempt).  The restart is then skipped (``self._repeat_skipped``); the plan or
        failure is the one the restart would have found.
        """
        waiting = {v: len(required.parents[v]) for v in required.items}
        for v in fixed:
            for w in required.children[v]:
                waiting[w] -= 1
        ready = [v for v in required.items if v not in fixed and waiting[v] == 0]
        # the state before each placement of this attempt, for backtracking
        trail: list[tuple[_Pile, list[ItemId], dict[ItemId, int], ItemId]] = []
        dead_end: tuple[str, ItemId] | None = None  # the first failure, reported if backtracking does not help
        undo_level: int | None = None  # the trail position undone last
        passed_over: set[ItemId] = set()  # items free to go at a step that placed an item tried before them
        self._repeat_skipped = False
        while ready:
            ready.sort(key=priority)
            first_failure: tuple[str, ItemId] | None = None
            before = pile.snapshot() if self._backtracks_left else None  # cheap: the bodies are shared
            for k, v in enumerate(ready):
                # an item placed again after an undo does not take its prior pose again either
                reason = self._place_item(pile, shapes[v], None if v in pile.banned else prior_poses.get(v))
                if reason is None:
                    if dead_end is None:
                        passed_over.update(ready[k + 1:])
                    if before is not None:
                        trail.append((before, list(ready), dict(waiting), v))
                    ready.remove(v)
                    for w in required.children[v]:
                        waiting[w] -= 1
                        if waiting[w] == 0:
                            ready.append(w)
                    break
                if first_failure is None:
                    first_failure = (f"item {v} does not fit: {reason}", v)
            else:
                if dead_end is None:
                    dead_end = first_failure
                    # the restart with this item first would repeat this attempt: search the dead end now
                    self._repeat_skipped = (self.skip_repeated_restarts and dead_end[1] not in passed_over
                                            and not last(dead_end))
                if not trail or not self._backtracks_left or not (self._repeat_skipped or last(dead_end)):
                    return dead_end
                # Undo a placement, one further back at each dead end (the last one first): its item
                # must take another position (not its cell or the neighbouring ones, which the
                # candidate loop would skip anyway) or orientation.
                level = len(trail) - 1 if undo_level is None else min(len(trail), undo_level) - 1
                if level < 0:
                    return dead_end
                self._backtracks_left -= 1
                saved, ready, waiting, undone = trail[level]
                del trail[level:]
                undo_level = level
                position = self._grid_position(pile, undone, shapes[undone])
                pile.restore(saved)
                banned = set(pile.banned.get(undone, frozenset()))
                if position is not None:
                    k, i, j = position
                    banned |= {(k, i + di, j + dj) for di, dj in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))}
                pile.banned[undone] = frozenset(banned)
                self.stats["backtracks"].append(undone)
        return None

    def _grid_position(self, pile: _Pile, v: ItemId, shape: ItemShape) -> tuple[int, int, int] | None:
        """The heightmap position (orientation, i, j) of a placed item, or None if it is off the grid."""
        pose = pile.poses[v]
        rotation = np.asarray(pose.rotation, dtype=float)
        translation = np.asarray(pose.translation, dtype=float)
        for k, m in enumerate(self._orientations(shape)):
            if np.allclose(m.rotation, rotation, atol=1e-9):
                cell = (translation[:2] - m.shift[:2]) / self.resolution
                i, j = (int(round(float(c))) for c in cell)
                if np.allclose(cell, (i, j), atol=1e-6):
                    return k, i, j
        return None

    def _pack_buffered(
        self,
        pile: _Pile,
        arrival: Sequence[ItemId],
        fixed: Mapping[ItemId, Pose],
        shapes: Mapping[ItemId, ItemShape],
        priority: Callable[[ItemId], tuple],
        prior_poses: Mapping[ItemId, Pose],
        buffer: int,
    ) -> tuple[str, ItemId] | None:
        """Place items while they arrive, holding up to ``buffer`` of them; None, or (reason, item) on failure."""
        held: list[ItemId] = []
        stuck: dict[ItemId, str] = {}
        incoming = [v for v in arrival if v not in fixed]
        for step, v in enumerate(incoming):
            held.append(v)
            future = incoming[step + 1 :]
            best_future = min(future, key=priority) if future else None
            progress = True
            while held and progress:
                progress = False
                for u in sorted(held, key=priority):
                    room = len(held) <= buffer
                    if room and best_future is not None and priority(best_future) < priority(u):
                        break  # a better item is still to come and u may wait for it
                    if u in stuck and room:
                        continue
                    reason = self._place_item(pile, shapes[u], prior_poses.get(u))
                    if reason is None:
                        held.remove(u)
                        stuck.clear()  # the pile changed: retry waiting items
                        progress = True
                        break
                    stuck[u] = reason
                if len(held) > buffer and not progress:
                    u = min(held, key=priority)
                    return f"item {u} does not fit (buffer of {buffer} full): {stuck.get(u, 'no placement')}", u
        while held:
            for u in sorted(held, key=priority):
                reason = self._place_item(pile, shapes[u], prior_poses.get(u))
                if reason is None:
                    held.remove(u)
                    break
                stuck[u] = reason
            else:
                u = min(held, key=priority)
                return f"item {u} does not fit: {stuck[u]}", u
        return None

    def _cdg(self, pile: _Pile) -> CDG:
        start = time.perf_counter()
        try:
            return self._exact_cdg(pile)
        finally:
            self.stats["cdg_seconds"] = time.perf_counter() - start

    def _exact_cdg(self, pile: _Pile) -> CDG:
        tol = self.params.penetration_tolerance

        # Loading is blocked item by item, so one sweep per loaded item against the others
        # answers every pair (n sweeps instead of n^2).  The items placed before it were
        # checked when it was placed (same tool, same tolerance) and none blocked: only the
        # later ones are swept.
        blockers: dict[ItemId, set[ItemId]] = {}
        position = {u: k for k, u in enumerate(pile.order)}

        def blocks(present: ItemId, loaded: ItemId) -> bool:
            if loaded not in blockers:
                # A fixed item (already in the box: QOP's placed items) is swept without a tool, since the call
                # loads nothing for it: a later item over it must still come after it in the CDG.
                later = [pile.bodies[u] for u in pile.order[position[loaded] + 1 :]]
                blockers[loaded] = set(loading_obstructions(pile.bodies[loaded], pile.tools.get(loaded), later, None,
                                                            tol))
            return present in blockers[loaded]

        repaired = exact_cdg(
            pile.order, pile.bodies, pile.container, blocks_loading=blocks, params=self._balance_params,
            contacts=pile.contacts, tilt_degrees=self.tilt_margin,
            touching=_touching_contacts(pile.contacts, pile.touching) if self.touching_balance else None,
        )
        self.stats["cdg"] = dict(repaired.stats)
        self.stats["cdg_repairs"] = len(repaired.added)
        return repaired.cdg

    # --- one item -------------------------------------------------------------

    def _place_item(self, pile: _Pile, shape: ItemShape, prior_pose: Pose | None) -> str | None:
        """Place one item (prior pose first, then the best candidates); None on success, else why not.

        The search (:meth:`_search_placement`) is a function of the pile (its trail), the item (mesh, mass), the
        prior pose, the positions banned for it and the planner's settings alone, so its answer is kept and given
        again where the same request meets the same pile: restarts, backtracking and the next planner calls
        (NDOP's orders with a common start, QOP's requests around one node) repeat placements step for step.
        """
        v = shape.item.id
        key = (pile.container, pile.trail, v, id(shape.mesh), shape.mass, prior_pose, pile.banned.get(v, frozenset()))
        kept = self._placements.get(key)
        if kept is not None and kept.mesh is shape.mesh and all(a is b for a, b in zip(kept.held, pile.held)):
            self._placements.move_to_end(key)
            self.stats["placements_reused"] = self.stats.get("placements_reused", 0) + 1
        else:
            reason, accepted = self._search_placement(pile, shape, prior_pose)
            kept = _PlacementEntry(shape.mesh, pile.held, reason, accepted)
            self._placements[key] = kept
            while len(self._placements) > _PLACEMENT_MEMO_SIZE:
                self._placements.popitem(last=False)
        if kept.accepted is not None:
            self._accept(pile, v, *kept.accepted)
        return kept.reason

    def _search_placement(
        self, pile: _Pile, shape: ItemShape, prior_pose: Pose | None
    ) -> tuple[str | None, tuple[Any, ...] | None]:
        """(None, what :meth:`_accept` takes) for the first placement that passes, else (why not, None).

        The prior pose first, then the best candidates.  The pile is left as it was.
        """
        v = shape.item.id
        reasons: list[str] = []
        check_planning_deadline(self.stats)
        if prior_pose is not None:
            start = np.asarray(prior_pose.matrix(), dtype=float)
            settled = self._settle(pile, shape, start, 4.0 * self.resolution)
            if settled.reason is None:
                pose = prior_pose
                if not np.allclose(settled.transform, start, rtol=0.0, atol=1e-9):
                    pose = make_pose(settled.transform[:3, :3], np.round(settled.transform[:3, 3], 9))
                body = place(shape, pose)
                verdict = self._verify(pile, body, self._grasps(shape, pose))
                if verdict.reason is None:
                    return None, (body, pose, verdict, None)
                reasons.append(f"prior pose rejected ({verdict.reason})")
            else:
                self._rejected("settling", settled.reason)
                reasons.append(f"prior pose rejected ({settled.reason})")
        maps = self._orientations(shape)
        candidates = self._candidates(pile, maps, pile.banned.get(v, frozenset()))
        first = next(candidates, None)
        if first is None:
            return "no free position leaves it inside the container", None
        tried: list[_Candidate] = []
        for cand in itertools.chain([first], candidates):
            if len(tried) >= self.max_tries:
                break
            if any(t.orientation == cand.orientation and abs(t.i - cand.i) + abs(t.j - cand.j) <= 1 for t in tried):
                continue
            m = maps[cand.orientation]
            if not self._turned_grasps(shape, m.rotation):
                # No grasp in this orientation, wherever the item stands: passed over before settling, without a
                # try (a settle that turned it could offer one; such a turn is not searched for)
                self.stats["ungraspable"] = self.stats.get("ungraspable", 0) + 1
                continue
            check_planning_deadline(self.stats)
            tried.append(cand)
            start = np.eye(4)
            start[:3, :3] = m.rotation
            start[:3, 3] = pile.heightmap.translation(m, cand.i, cand.j, cand.z)
            # the heightmap over-estimates the resting height by up to a cell's slope; on the bare
            # floor a resting orientation already stands on a face
            settled = Settled(start, None) if cand.z <= 0.0 else self._settle(
                pile, shape, start, min(cand.z, 4.0 * self.resolution))
            if settled.reason is not None:
                self._rejected("settling", settled.reason)
                reasons.append(settled.reason)
                continue
            rotation = settled.transform[:3, :3] if settled.turned else m.rotation
            # rounding to a nanometre keeps poses readable (0.15, not 0.15000000000000002)
            pose = make_pose(rotation, np.round(settled.transform[:3, 3], 9))
            body = place(shape, pose)
            verdict = self._verify(pile, body, self._grasps(shape, pose))
            if verdict.reason is None:
                z = float(pose.translation[2] - m.shift[2])
                return None, (body, pose, verdict, None if settled.turned else (m, cand.i, cand.j, z))
            reasons.append(verdict.reason)
        if not reasons:  # every candidate orientation is one the gripper cannot grasp
            return "the gripper finds no grasp on it in any orientation that fits", None
        common = most_frequent(reasons)
        return f"{len(tried)} best placements rejected, most often: {common}", None

    def _scored_candidates(self, pile: _Pile, maps: Sequence[OrientedMaps]) -> Iterator[_Candidate]:
        """Every orientation x position scored; the best few per orientation, best first.

        The order is that of ``score + penalty`` (the penalty for a position whose centre
        of mass is not over its support), but the exact resting height and the support
        test are evaluated lazily, as the caller takes candidates: unsupported ones wait
        in a heap until every better-scoring one has been given out.
        """
        hm = pile.heightmap
        height = pile.container.height
        placed = list(pile.cells)
        closure = np.zeros((len(placed), len(placed)))
        for a, u in enumerate(placed):
            for b, w in enumerate(placed):
                closure[a, b] = 1.0 if (w == u or w in pile.ancestors[u]) else 0.0
        ranked: list[tuple[float, int, int, int]] = []
        # the map's spectra shared by the orientations (the gap beneath an item; none on the bare floor)
        correlation = None if self.floor_only else MapCorrelation(hm.heights)
        grids: dict = {}  # and its padded, pooled grids
        for index, m in enumerate(maps):
            z = hm.resting_heights(m, self.score_pool, grids)
            if z.size == 0:
                continue
            valid = np.isfinite(z) & (z <= 0.0) if self.floor_only else np.isfinite(z)
            if not valid.any():
                continue
            count_x, count_y = z.shape
            self.stats["candidates"] += int(valid.sum())
            footprint = m.footprint
            cells = float(footprint.sum())
            if correlation is None:  # floor only: every position is on the floor; spend as little of it as possible
                score = np.full(z.shape, cells / float(hm.heights.size)) + _FLOOR_TOP_WEIGHT * m.extents[2] / height
            else:
                zz = np.where(valid, z, 0.0)
                under = correlation(footprint, m.bottom)[:count_x, :count_y]
                gap = (cells * zz + float(m.bottom[footprint].sum()) - under) / cells
                score = (zz + m.extents[2]) / height + self.gap_weight * np.maximum(gap, 0.0) / height
            if placed:
                na, nb = m.cell_shape
                ii, jj = np.arange(count_x), np.arange(count_y)
                overlap = np.stack(
                    [
                        ((ii < x1) & (ii + na > x0))[:, None] & ((jj < y1) & (jj + nb > y0))[None, :]
                        for (x0, x1, y0, y1) in (pile.cells[u] for u in placed)
                    ],
                    axis=-1,
                ).astype(float)
                dc = ((overlap @ closure) > 0).sum(axis=-1)
                score = score + self.dc_weight * dc
            corner = np.arange(count_x)[:, None] / max(count_x, 1) + np.arange(count_y)[None, :] / max(count_y, 1)
            score = score + _CORNER_WEIGHT * corner
            score = np.where(valid, score, np.inf)
            flat = score.ravel()
            keep = min(self.max_tries * 3, int(valid.sum()))
            best = np.argpartition(flat, keep - 1)[:keep]
            rows, columns = np.divmod(best, count_y)  # the same (score, orientation, i, j) tuples, made at once
            ranked.extend(zip(flat[best].tolist(), itertools.repeat(index), rows.tolist(), columns.tolist()))
        ranked.sort()
        waiting: list[tuple[float, int, int, int, float]] = []
        for score, index, i, j in ranked:
            m = maps[index]
            exact = hm.resting_height_at(m, i, j)
            if not np.isfinite(exact) or (self.floor_only and exact > 0.0):
                continue
            if not self._supported(hm, m, i, j, exact):
                heapq.heappush(waiting, (score + _UNSUPPORTED_PENALTY, index, i, j, exact))
                continue
            while waiting and waiting[0][:4] < (score, index, i, j):
                yield _Candidate(*heapq.heappop(waiting))
            yield _Candidate(score, index, i, j, exact)
        while waiting:
            yield _Candidate(*heapq.heappop(waiting))

    def _candidates(
        self, pile: _Pile, maps: Sequence[OrientedMaps], banned: frozenset[tuple[int, int, int]] = frozenset()
    ) -> Iterator[_Candidate]:
        """Every orientation x position scored; the best few per orientation, best first (none banned).

        ``banned``: the (orientation, i, j) positions a backtracking search took from the item being placed.
        """
        for cand in self._scored_candidates(pile, maps):
            if (cand.orientation, cand.i, cand.j) not in banned:
                yield cand

    def _supported(self, hm: Heightmap, m: OrientedMaps, i: int, j: int, z: float) -> bool:
        """Does the centre of mass lie over the cells where the item touches what is below?

        A cheap filter, not the equilibrium check: the touching cells (bottom within
        the contact margin of the heightmap) are the support, and the centre of mass
        must lie inside their outline as seen along 8 directions.  Positions that
        fail go to the back of the queue (walls and friction may still hold them).
        """
        sx, sy = hm.window(m, i, j)
        bottom = m.bottom[: sx.stop - sx.start, : sy.stop - sy.start]
        touching = np.argwhere(z + bottom <= hm.heights[sx, sy] + self.params.contact_margin)
        if len(touching) == 0:
            return False
        corners = (touching[:, None, :] + _UNIT_SQUARE[None, :, :]).reshape(-1, 2)
        centre = m.shift[:2] / self.resolution
        reach = corners @ _DIRECTIONS.T
        offset = centre @ _DIRECTIONS.T
        low, high = column_extremes(reach)
        return bool(np.all(high >= offset) and np.all(low <= offset))

    def _settle(self, pile: _Pile, shape: ItemShape, start: np.ndarray, drop_limit: float) -> Settled:
        """Settle the item from ``start`` onto the floor and the bodies placed (:mod:`anyorder.oracle.settle`).

        The answer depends on the item's mesh, the start, the drop limit and the supports settling asks
        about (its ``report``); it is kept with them, and given again where the same item starts from the
        same pose among supports that hold the same consulted ones in the same order and no other that
        settling would ask about (restarts, backtracking and the next planner calls in the same box meet
        the same neighbourhoods again).
        """
        bodies = list(pile.bodies.values())
        start = np.asarray(start, dtype=float)
        key = (id(shape.mesh), start.tobytes(), float(drop_limit))
        entries = self._settled.get(key)
        if entries is not None:
            self._settled.move_to_end(key)
            for entry in entries:
                if entry.mesh is shape.mesh and entry.holds_for(bodies):
                    self.stats["settles_reused"] = self.stats.get("settles_reused", 0) + 1
                    return entry.settled
        report: dict = {}
        settled = settle(shape.mesh, start, [body.mesh for body in bodies], drop_limit=drop_limit, report=report)
        chosen = [bodies[k] for k in report["consulted"]]
        held = [body.local_mesh if body.local_mesh is not None else body.mesh for body in chosen]
        entry = _SettleEntry(shape.mesh, tuple(_body_key(b) for b in chosen), report["box"][0], report["box"][1],
                             settled, held)
        kept = self._settled.setdefault(key, [])
        kept.append(entry)
        del kept[:-_SETTLE_ENTRIES_PER_START]  # the latest neighbourhoods of this start
        self._settled.move_to_end(key)
        while len(self._settled) > _SETTLE_MEMO_SIZE:
            self._settled.popitem(last=False)
        return settled

    def _turned_grasps(self, shape: ItemShape, rotation: Any) -> list[np.ndarray]:
        """Grasp candidates of the item turned by ``rotation`` with its centre of mass at the origin.

        A function of the item's mesh, the rotation (its exact floats) and the gripper alone, computed once
        and kept: the same list whenever it is asked, whatever the planner planned before.  An empty list is
        an orientation the gripper cannot grasp wherever the item stands.
        """
        turned = np.asarray(rotation, dtype=float)
        key = (*self._key(shape), turned.tobytes())
        kept = self._grasp_cache.get(key)
        if kept is None or kept[0] is not shape.mesh:  # a mesh file edited on disk is a new mesh
            matrix = np.eye(4)
            matrix[:3, :3] = turned
            found = [np.asarray(g, dtype=float).copy() for g in grasp_candidates(self.gripper, place(shape, matrix))]
            kept = (shape.mesh, found)
            self._grasp_cache[key] = kept
        return kept[1]

    def _grasps(self, shape: ItemShape, pose: Pose) -> list[np.ndarray]:
        """Grasp candidates of the item at ``pose``: those of its rotation (:meth:`_turned_grasps`), moved with it."""
        t = np.asarray(pose.translation, dtype=float)
        out = []
        for g in self._turned_grasps(shape, pose.rotation):
            moved = g.copy()
            moved[:3] += t
            out.append(moved)
        return out

    def _verify(self, pile: _Pile, body: PlacedBody, grasps: Sequence[np.ndarray]) -> _Verdict:
        """Check that the body can join the pile; the verdict names the first failed check."""
        self.stats["verifications"] += 1
        tol = self.params.penetration_tolerance
        if not contained(body.mesh, pile.container, tol):
            return self._rejected("containment", "it sticks out of the container")
        hits = pile.scene.penetrations(body, tol)
        if hits:
            depths = ", ".join(f"{name} by {1000 * depth:.1f} mm" for name, depth in hits)
            return self._rejected("collision", f"it interpenetrates {depths}")
        others = list(pile.bodies.values())
        tool, chosen = None, ()
        if not grasps:
            return self._rejected("loading", "the gripper finds no grasp on it in this orientation")
        for grasp in grasps:
            candidate = gripper_mesh(self.gripper, body, grasp)
            if not loading_blocked(body, candidate, others, pile.container, tol):
                tool, chosen = candidate, tuple(float(g) for g in grasp)
                break
        if tool is None:
            return self._rejected("loading", "no collision-free top-down load of item and gripper")
        contacts = self._new_contacts(pile, body)
        # Only the bodies connected to the new one through body-body contacts can change
        # their balance; the rest of the pile stood before and still does.
        group = _touching_group(body.id, pile.contacts + contacts, ENVIRONMENT)
        result = pile_equilibrium(
            [b for b in others if b.id in group] + [body], pile.contacts + contacts, self._balance_params,
            tilt_degrees=self.tilt_margin,
        )
        if not result.stable:
            return self._rejected("equilibrium", f"the pile is not in equilibrium ({result.worst_body} moves)")
        touching: list = []
        if self.touching_balance:
            # within 0.5 mm a thin item's line of contact with the floor widens into a strip that can hold a load
            # from above; the same pile must stand on the floor and walls within 0.1 mm
            touching = environment_contacts(body, pile.container, TOUCH_TOLERANCE)
            members = [b for b in others if b.id in group] + [body]
            held = _touching_contacts(pile.contacts + contacts, pile.touching + touching)
            result = pile_equilibrium(members, held, self._balance_params)
            if not result.stable:
                return self._rejected("touching", f"the pile is not in equilibrium on the floor and walls within "
                                      f"{1000 * TOUCH_TOLERANCE:g} mm ({result.worst_body} moves)")
            if self.load_margin > 0.0:
                reason = self._load_margin_reason(members, held)
                if reason is not None:
                    return self._rejected("load", reason)
        return _Verdict(None, tool, chosen, contacts, touching=touching)

    def _load_margin_reason(self, members: Sequence[PlacedBody], held: Sequence[Any]) -> str | None:
        """Why the group ``members`` fails the load margin on its contacts ``held`` (the points that touch), or None.

        An item standing on the floor alone that carries another must balance with its load at least
        ``load_margin`` inside its floor contacts (:func:`~anyorder.oracle.load_margin.load_supports`).
        """
        supports = load_supports([b.id for b in members], held, self.load_margin)
        margin = f"{1000 * self.load_margin:g} mm"
        if supports.narrow:
            return (f"{supports.narrow[0]} carries a load on floor contacts with no point {margin} inside them "
                    f"(within {1000 * TOUCH_TOLERANCE:g} mm)")
        if not supports.carriers:
            return None
        result = pile_equilibrium(members, supports.contacts, self._balance_params)
        if result.stable:
            return None
        return (f"the pile is not in equilibrium with the load of {', '.join(supports.carriers)} {margin} inside "
                f"its floor contacts ({result.worst_body} moves)")

    def _rejected(self, check: str, reason: str) -> _Verdict:
        self.stats["rejections"][check] = self.stats["rejections"].get(check, 0) + 1
        return _Verdict(reason)

    def _new_contacts(self, pile: _Pile, body: PlacedBody) -> list:
        margin = self.params.contact_margin
        out = list(environment_contacts(body, pile.container, margin))
        probe = None
        lo, hi = body.mesh.bounds
        for other in pile.bodies.values():
            o_lo, o_hi = other.mesh.bounds
            if np.any(o_lo > hi + margin) or np.any(lo > o_hi + margin):
                continue  # boxes apart by more than the margin: no contact (pair_contacts says the same)
            # fcl's exact mesh distance (hierarchies built once per shape) rules out most
            # neighbours whose bounding boxes meet but whose surfaces stay beyond the margin
            probe = fcl_object(body) if probe is None else probe
            if fcl.distance(probe, fcl_object(other), fcl.DistanceRequest(), fcl.DistanceResult()) > margin:
                continue
            out.extend(pair_contacts(other, body, margin))
        return out

    def _accept(
        self,
        pile: _Pile,
        v: ItemId,
        body: PlacedBody,
        pose: Pose,
        verdict: _Verdict | None,
        grid: tuple[OrientedMaps, int, int, float] | None,
    ) -> None:
        """Put the body in the pile (``verdict`` None for a fixed item: nothing is loaded)."""
        if verdict is None:
            pile.contacts.extend(self._new_contacts(pile, body))
            if self.touching_balance:
                pile.touching.extend(environment_contacts(body, pile.container, TOUCH_TOLERANCE))
        else:
            pile.contacts.extend(verdict.contacts)
            pile.touching.extend(verdict.touching)
            pile.tools[v] = verdict.tool
            pile.grasps[v] = verdict.grasp
        if grid is None:
            pile.heightmap.add_mesh(body.mesh)
        else:
            pile.heightmap.place(*grid)
        r = self.resolution
        lo, hi = body.mesh.bounds
        cells = (int(np.floor(lo[0] / r)), int(np.ceil(hi[0] / r)), int(np.floor(lo[1] / r)), int(np.ceil(hi[1] / r)))
        under = [
            u for u, (x0, x1, y0, y1) in pile.cells.items()
            if x0 < cells[1] and cells[0] < x1 and y0 < cells[3] and cells[2] < y1
        ]
        ancestors: set[ItemId] = set(under)
        for u in under:
            ancestors |= pile.ancestors[u]
        pile.cells[v] = cells
        pile.ancestors[v] = frozenset(ancestors)
        pile.scene.add(body)
        pile.bodies[v] = body
        pile.poses[v] = pose
        pile.order.append(v)
        how = "fixed" if verdict is None else "pose" if grid is None else grid[1:]
        mesh = body.local_mesh if body.local_mesh is not None else body.mesh
        pile.trail = (*pile.trail, (v, id(mesh), body.mass, pose, how))
        pile.held = (*pile.held, mesh)


def first_fitting_container(
    planner: HeightmapPlanner, items: Sequence[Item], containers: Sequence[Container]
) -> tuple[Container | None, Plan | PlanFailure, list[tuple[str, str]]]:
    """Plan in each container, cheapest (length + girth) first; stop at the first that packs.

    Returns
    -------
    container : Container or None
        The first container that packs, else None.
    result : Plan or PlanFailure
        Its plan, or the failure in the last container tried.
    tried : list of (str, str)
        ``(container name, outcome)`` for each container tried.

    Raises
    ------
    InputError
        If ``containers`` is empty.

    Examples
    --------
    >>> from anyorder.model import Container, Item
    >>> boxes = [Container("small", 0.1, 0.1, 0.1), Container("large", 0.3, 0.2, 0.1)]
    >>> found, plan, tried = first_fitting_container(
    ...     HeightmapPlanner(resolution=0.01), [Item("brick", "box:0.2,0.1,0.05")], boxes)
    >>> found.name, [name for name, _ in tried]
    ('large', ['small', 'large'])
    """
    if not containers:
        raise InputError("the container catalogue is empty")
    tried: list[tuple[str, str]] = []
    result: Plan | PlanFailure = PlanFailure("no container tried")
    for container in sorted(containers, key=lambda c: (c.cost, c.name)):
        result = planner.plan(items, container)
        if isinstance(result, Plan):
            tried.append((container.name, "packed"))
            return container, result, tried
        tried.append((container.name, result.reason))
    return None, result, tried


def plan_to_json(
    plan: Plan, container: Container, stats: Mapping[str, Any] | None = None, items: Sequence[Item] = ()
) -> dict[str, Any]:
    """A plan as the JSON object ``anyorder plan -o`` writes.

    ``poses`` are (4, 4) matrices mapping the item's local frame (origin at its
    centre of mass, metres) to the container frame; ``cdg`` is the edge list;
    ``items`` (when given) names each item's source, unit and mass, so that the
    plan can be replayed on its own (``anyorder simulate``), and ``frames`` and
    ``placements`` give each pose for the user's own mesh file
    (:func:`anyorder.poses.placements`: matrix, position, quaternion xyzw).

    Examples
    --------
    >>> from anyorder.model import CDG, Pose
    >>> doc = plan_to_json(Plan(("a",), {"a": Pose.identity()}, CDG(("a",))), Container("c", 1, 1, 1))
    >>> doc["format"], doc["order"], doc["cdg"]
    ('anyorder-plan/1', ['a'], [])
    """
    doc: dict[str, Any] = {
        "format": "anyorder-plan/1",
        "container": {
            "name": container.name,
            "length": container.length,
            "width": container.width,
            "height": container.height,
        },
        "order": list(plan.order),
        "poses": {v: plan.poses[v].matrix() for v in plan.order},
        "cdg": plan.cdg.to_json(),
        "items": [{"id": it.id, "source": it.source, "unit": it.unit, "mass": load_shape(it).mass} for it in items],
        "stats": {k: v for k, v in (stats or {}).items() if isinstance(v, (int, float, str, list, dict))},
    }
    if items:
        from anyorder.oracle.items import mesh_frames
        from anyorder.poses import placements

        frames = mesh_frames(items)
        doc["frames"] = {v: frames[v].to_json() for v in plan.order}
        doc["placements"] = placements({v: plan.poses[v] for v in plan.order}, frames)
    return doc
