"""Recheck the geometry of one plan, on every down-set of its CDG, with the checker's own geometry.

For a plan (poses, grasps, CDG) the checker rebuilds every body from the
certificate's own mesh data (the centre of mass is recomputed from the mesh,
never read from the certificate) and verifies, with
:mod:`anyorder.proofs.shapes`, :mod:`anyorder.proofs.contact_points`,
:mod:`anyorder.proofs.gripper_model` and :mod:`anyorder.proofs.equilibrium_lp`
(no planner code):

* containment of every vertex in ``[0, L] x [0, W] x [0, H]`` within the
  penetration tolerance ``tol``;
* non-interference: the two bodies shrunk by ``tol / 2`` have disjoint
  surfaces (python-fcl) and neither holds the other;
* the grasp: valid for the gripper on the item's surface
  (:func:`~anyorder.proofs.gripper_model.grasp_problem`);
* top-down loadability: the region swept by item ``v`` and the gripper
  holding it (both shrunk by ``tol / 2``) while they come down from above
  the container.  A wall in the way rejects the plan.  An item ``u`` in the
  way is allowed only if ``v`` is an ancestor of ``u``; otherwise the
  down-set ``anc(u) + {u} + anc(v)`` lets ``v`` come next with ``u`` in the
  box;
* equilibrium of every down-set of the CDG (every set of items in the box at
  some moment of some compatible order), one LP per connected group, with
  contacts found once per plan at gaps up to
  :data:`~anyorder.proofs.contact_points.RESTING_GAP`, whatever margin the
  certificate declares.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from anyorder.model import CDG, Container
from anyorder.proofs.contact_points import RESTING_GAP, ContactPoint, environment_contacts, pair_contacts
from anyorder.proofs.equilibrium_lp import RESIDUAL_TOLERANCE, DownSetEquilibrium
from anyorder.proofs.gripper_model import GripperModel, grasp_problem, gripper_shape
from anyorder.proofs.shapes import (Body, fcl_object, place, point_inside, shrunk, surface_heights,
                                    surfaces_meet, sweep_boundary)

SWEEP_CLEARANCE = 0.05
WALL_THICKNESS = 0.05


class TooManyDownSets(Exception):
    """The CDG has more down-sets than the checker agreed to enumerate."""


@dataclass(frozen=True)
class Solid:
    """An item's mesh in its local frame and its mass, as the certificate gives them.

    ``key`` names the content (mesh hash and mass): equal keys, equal solids.
    """

    vertices: np.ndarray
    faces: np.ndarray
    mass: float
    key: str = ""


class GeometryCache:
    """Pairwise geometric answers keyed by everything they depend on, so checks may share them.

    A loading, collision or contact answer depends only on the bodies
    involved (item id, mesh content, mass, pose), the grasp, the gripper, the
    container and the tolerances, and that whole content is the key; sharing
    one cache between plans, or between certificates (a tampered copy and its
    original), is therefore sound.  When it holds more than ``max_entries``
    answers it is emptied.

    Examples
    --------
    >>> cache = GeometryCache()
    >>> cache.get(("k",), lambda: 42), cache.get(("k",), lambda: 0), len(cache)
    (42, 42, 1)
    """

    def __init__(self, max_entries: int = 200_000) -> None:
        self.max_entries = max_entries
        self._answers: dict[Any, Any] = {}
        self.hits = 0

    def __len__(self) -> int:
        return len(self._answers)

    def get(self, key: Any, compute: Any) -> Any:
        """The answer stored under ``key``, computing (and storing) it with ``compute()`` when absent."""
        if key in self._answers:
            self.hits += 1
            return self._answers[key]
        if len(self._answers) >= self.max_entries:
            self._answers.clear()
        value = self._answers[key] = compute()
        return value


def enumerate_down_sets(cdg: CDG, limit: int | None = None) -> list[frozenset[str]]:
    """Every down-set (order ideal) of the CDG, the empty set included, smallest first.

    Raises
    ------
    TooManyDownSets
        When there are more than ``limit``.

    Examples
    --------
    >>> g = CDG(("a", "b", "c"), [("a", "c"), ("b", "c")])
    >>> sorted(sorted(s) for s in enumerate_down_sets(g))
    [[], ['a'], ['a', 'b'], ['a', 'b', 'c'], ['b']]
    """
    parents: dict[str, set[str]] = {v: set() for v in cdg.items}
    for u, v in cdg.edges:
        parents[v].add(u)
    seen: set[frozenset[str]] = {frozenset()}
    layer = [frozenset()]
    out = [frozenset()]
    while layer:
        nxt = []
        for s in layer:
            for v in cdg.items:
                if v not in s and parents[v] <= s:
                    t = s | {v}
                    if t not in seen:
                        seen.add(t)
                        nxt.append(t)
                        out.append(t)
                        if limit is not None and len(out) > limit:
                            raise TooManyDownSets(f"more than {limit} down-sets")
        layer = nxt
    return out


def ancestors_of(cdg: CDG) -> dict[str, frozenset[str]]:
    """Each item's ancestors (items that must come before it), by a walk of its own.

    Examples
    --------
    >>> ancestors_of(CDG(("a", "b", "c"), [("a", "b"), ("b", "c")]))["c"] == {"a", "b"}
    True
    """
    parents: dict[str, list[str]] = {v: [] for v in cdg.items}
    for u, v in cdg.edges:
        parents[v].append(u)
    out: dict[str, frozenset[str]] = {}

    def visit(v: str) -> frozenset[str]:
        if v not in out:
            acc: set[str] = set()
            for p in parents[v]:
                acc.add(p)
                acc |= visit(p)
            out[v] = frozenset(acc)
        return out[v]

    for v in cdg.items:
        visit(v)
    return out


def _name_set(ids: frozenset[str], order: Sequence[str]) -> str:
    return "{" + ", ".join(v for v in order if v in ids) + "}"


def check_plan_geometry(
    index: int,
    order: Sequence[str],
    poses: Mapping[str, np.ndarray],
    grasps: Mapping[str, Any],
    cdg: CDG,
    solids: Mapping[str, Solid],
    container: Container,
    physics: Mapping[str, float],
    gripper: GripperModel,
    max_down_sets: int | None = None,
    cache: GeometryCache | None = None,
    deadline: Callable[[], None] | None = None,
) -> tuple[list[str], dict[str, Any]]:
    """Every reason plan ``index`` is not feasible on every down-set of its CDG, and counts and times.

    Parameters
    ----------
    index : int
        The plan's position in the certificate (named in reasons).
    order : sequence of str
        Its packing order (fixes the ``a`` / ``b`` sides of contacts).
    poses : mapping of str to (4, 4) float
        Rigid transforms, local frame -> container frame.
    grasps : mapping of str to sequence of float
        The grasp point of each item at its pose.
    cdg : CDG
    solids : mapping of str to Solid
    container : Container
    physics : mapping
        ``mu``, ``contact_margin``, ``penetration_tolerance``.
    gripper : GripperModel
    max_down_sets : int, optional
        Refuse to enumerate more.
    cache : GeometryCache, optional
        Pairwise answers shared with other plans or checks.
    deadline : callable, optional
        Polled between items and down-sets; it raises to stop the check.

    Returns
    -------
    (list of str, dict)
        Reasons (empty: feasible) and ``stats``.

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> solid = {"a": Solid(box.vertices, box.faces, 1.0, "box")}
    >>> m = np.eye(4); m[:3, 3] = (0.1, 0.1, 0.05)
    >>> physics = {"mu": 0.5, "contact_margin": 0.0025, "penetration_tolerance": 0.0005}
    >>> args = (["a"], {"a": m}, {"a": [0.1, 0.1, 0.1]}, CDG(("a",)), solid, Container("c", 0.2, 0.2, 0.2), physics)
    >>> check_plan_geometry(0, *args, GripperModel())[0]
    []
    >>> m2 = m.copy(); m2[2, 3] += 0.01
    >>> check_plan_geometry(0, ["a"], {"a": m2}, {"a": [0.1, 0.1, 0.11]}, *args[3:], GripperModel())[0]
    ["plan 0: down-set {a} is not in equilibrium: item 'a' is unbalanced (residual 1, tolerance 0.001)"]
    """
    cache = GeometryCache() if cache is None else cache
    poll = deadline if deadline is not None else (lambda: None)
    tol = float(physics["penetration_tolerance"])
    mu = float(physics["mu"])
    context = (container.length, container.width, container.height, tol, RESTING_GAP,
               tuple(sorted(vars(gripper).items())))
    where = f"plan {index}"
    reasons: list[str] = []
    stats: dict[str, Any] = {}
    times: dict[str, float] = {}
    hits_before = cache.hits

    clock = time.perf_counter()
    bodies: dict[str, Body] = {}
    keys: dict[str, tuple] = {}
    top = np.array([container.length, container.width, container.height])
    for v in order:
        matrix = np.asarray(poses[v], dtype=float)
        keys[v] = (v, solids[v].key or id(solids[v]), matrix.tobytes())
        bodies[v] = cache.get(("body", keys[v]), lambda v=v, m=matrix: place(
            v, solids[v].vertices, solids[v].faces, solids[v].mass, m))
        lo, hi = bodies[v].bounds
        if np.any(lo < -tol) or np.any(hi > top + tol):
            reasons.append(f"{where}: item {v!r} sticks out of the container (bounds {np.round(lo, 4).tolist()} "
                           f"to {np.round(hi, 4).tolist()})")
    times["containment"] = time.perf_counter() - clock

    clock = time.perf_counter()
    inner = {v: cache.get(("shrunk", tol, keys[v]), lambda v=v: _Shrunk(bodies[v].mesh, tol)) for v in order}
    pairs = 0
    for j, v in enumerate(order):
        for u in order[:j]:
            pairs += 1
            if cache.get(("overlap", context, keys[u], keys[v]), lambda u=u, v=v: inner[u].overlaps(inner[v])):
                reasons.append(f"{where}: items {u!r} and {v!r} interpenetrate by more than {1000 * tol:.2f} mm")
    stats["pairs"] = pairs
    times["collision"] = time.perf_counter() - clock

    clock = time.perf_counter()
    contacts: list[ContactPoint] = []
    for v in order:
        contacts.extend(cache.get(("environment", context, keys[v]), lambda v=v: environment_contacts(
            bodies[v], container.length, container.width, container.height)))
    for i, u in enumerate(order):
        for v in order[i + 1:]:
            contacts.extend(cache.get(("contacts", context, keys[u], keys[v]),
                                      lambda u=u, v=v: pair_contacts(bodies[u], bodies[v])))
    stats["contacts"] = len(contacts)
    times["contacts"] = time.perf_counter() - clock

    clock = time.perf_counter()
    anc = ancestors_of(cdg)
    walls = cache.get(("walls", context), lambda: _walls(container))
    for v in order:
        poll()
        grasp = grasps.get(v)
        if grasp is None:
            reasons.append(f"{where}: item {v!r} has no grasp")
            continue
        load = (keys[v], repr(grasp))
        problem = cache.get(("grasp", context, load), lambda v=v, g=grasp: grasp_problem(gripper, bodies[v], g))
        if problem is not None:
            reasons.append(f"{where}: the grasp of item {v!r} is invalid: {problem}")
            continue
        sweep = cache.get(("sweep", context, load), lambda v=v, g=grasp: _Sweep.into(
            container, inner[v].mesh, shrunk(gripper_shape(gripper, bodies[v], g), tol / 2)))
        blockers = [u for u in order if u != v and cache.get(
            ("loading", context, load, keys[u]), lambda u=u: sweep.meets(inner[u]))]
        blockers += cache.get(("wall-loading", context, load),
                              lambda: [name for name, wall in walls if sweep.meets(wall)])
        for blocker in blockers:
            if blocker in bodies:
                if v not in anc[blocker]:
                    state = anc[blocker] | {blocker} | anc[v]
                    reasons.append(f"{where}: item {blocker!r} blocks the top-down load of {v!r}, but the CDG lets "
                                   f"{v!r} come next with {blocker!r} in the box (down-set {_name_set(state, order)})")
            else:
                reasons.append(f"{where}: the {blocker} blocks the top-down load of item {v!r}")
    times["loading"] = time.perf_counter() - clock

    clock = time.perf_counter()
    try:
        states = enumerate_down_sets(cdg, max_down_sets)
    except TooManyDownSets:
        reasons.append(f"{where}: its CDG has more than {max_down_sets} down-sets, more than the checker enumerates")
        states = []
    lp = DownSetEquilibrium(bodies, contacts, mu)
    unstable = 0
    for count, state in enumerate(states):
        if count % 64 == 0:
            poll()
        if not state:
            continue
        group_key = ("equilibrium", context, mu, frozenset(keys[v] for v in state))
        result = cache.get(group_key, lambda state=state: lp(state))
        if not result.stable:
            unstable += 1
            if unstable <= 10:
                reasons.append(f"{where}: down-set {_name_set(state, order)} is not in equilibrium: item "
                               f"{result.worst_body!r} is unbalanced (residual {result.residual:.3g}, "
                               f"tolerance {RESIDUAL_TOLERANCE:g})")
    if unstable > 10:
        reasons.append(f"{where}: {unstable - 10} more down-sets are not in equilibrium")
    stats["down_sets"] = len(states)
    stats["lp_solves"] = lp.solved
    stats["cache_hits"] = cache.hits - hits_before
    times["equilibrium"] = time.perf_counter() - clock
    stats["seconds"] = {k: round(t, 6) for k, t in times.items()}
    return reasons, stats


class _Shrunk:
    """A body shrunk by ``tol / 2``, with its fcl BVH."""

    def __init__(self, mesh: trimesh.Trimesh, tol: float) -> None:
        self.mesh = shrunk(mesh, tol / 2)
        self.fcl = fcl_object(self.mesh)
        v = np.asarray(self.mesh.vertices)
        self.bounds = np.array([v.min(axis=0), v.max(axis=0)])

    def overlaps(self, other: _Shrunk) -> bool:
        """Do the shrunk solids meet: surfaces crossing, or one inside the other?"""
        if np.any(self.bounds[1] < other.bounds[0]) or np.any(other.bounds[1] < self.bounds[0]):
            return False
        if surfaces_meet(self.fcl, other.fcl):
            return True
        return (point_inside(other.mesh, self.mesh.vertices[0])
                or point_inside(self.mesh, other.mesh.vertices[0]))


class _Sweep:
    """The region an item and the gripper holding it pass through from above the container down to the pose."""

    def __init__(self, parts: Sequence[trimesh.Trimesh], rise: float) -> None:
        """``parts`` swept straight down to their pose from ``rise`` (plus the clearance) above it."""
        self.parts = list(parts)
        held = trimesh.util.concatenate(self.parts)
        self.lift = float(rise + SWEEP_CLEARANCE)
        self.fcl = fcl_object(trimesh.util.concatenate([sweep_boundary(part, self.lift) for part in self.parts]))
        v = np.asarray(held.vertices)
        self.bounds = np.array([v.min(axis=0), v.max(axis=0) + [0.0, 0.0, self.lift]])

    @classmethod
    def into(cls, container: Container, item: trimesh.Trimesh, tool: trimesh.Trimesh) -> _Sweep:
        """An item and its tool lowered from above the container's rim (their own height over it)."""
        z = np.concatenate([np.asarray(item.vertices)[:, 2], np.asarray(tool.vertices)[:, 2]])
        return cls([item, tool], container.height + float(z.max() - z.min()))

    def meets(self, other: _Shrunk) -> bool:
        """Does ``other`` reach into the swept region (surfaces crossing, or wholly inside it)?"""
        if np.any(self.bounds[1] < other.bounds[0]) or np.any(other.bounds[1] < self.bounds[0]):
            return False
        if surfaces_meet(self.fcl, other.fcl):
            return True
        p = np.asarray(other.mesh.vertices[0])
        for part in self.parts:
            low = surface_heights(part, p[None, :2], "bottom")[0]
            high = surface_heights(part, p[None, :2], "top")[0]
            if not np.isnan(low) and low <= p[2] <= high + self.lift:
                return True
        return False


def _walls(container: Container) -> list[tuple[str, _Shrunk]]:
    """The floor and the four walls as closed boxes outside the inner space, rising to the rim."""
    L, W, H, t = container.length, container.width, container.height, WALL_THICKNESS
    boxes = {"floor": ((-t, -t, -t), (L + t, W + t, 0.0)), "wall x-": ((-t, -t, -t), (0.0, W + t, H)),
             "wall x+": ((L, -t, -t), (L + t, W + t, H)), "wall y-": ((-t, -t, -t), (L + t, 0.0, H)),
             "wall y+": ((-t, W, -t), (L + t, W + t, H))}
    return [(name, _Shrunk(trimesh.creation.box(bounds=np.array(b, dtype=float)), 0.0)) for name, b in boxes.items()]
