"""Recheck the geometry of one plan exactly, on every down-set of its CDG.

For a plan (poses, grasps, CDG) the checker rebuilds every body from the
certificate's own mesh data (the centre of mass is recomputed from the mesh,
never read from the certificate) and verifies:

* containment of every body in ``[0, L] x [0, W] x [0, H]`` within the
  penetration tolerance;
* pairwise non-interference (python-fcl; touching within the tolerance);
* top-down loadability: the swept volume of item ``v`` with the gripper at the
  plan's grasp point for ``v``.  A wall in the way rejects the plan.  An item
  ``u`` in the way is allowed only if ``v`` is an ancestor of ``u``; otherwise
  the down-set ``anc(u) + {u} + anc(v)`` lets ``v`` come next with ``u`` in the
  box, so the check is exact;
* equilibrium of every down-set of the CDG (every set of items that is in the
  box at some moment of some compatible order), one LP per connected group
  (:mod:`anyorder.proofs.equilibrium_lp`), contacts computed once per plan.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from anyorder.model import CDG, Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import CollisionScene, contained
from anyorder.oracle.contacts import Contact, environment_contacts, pair_contacts
from anyorder.oracle.gripper import Gripper, gripper_mesh
from anyorder.oracle.loading import loading_obstructions
from anyorder.proofs.equilibrium_lp import RESIDUAL_TOLERANCE, DownSetEquilibrium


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


def placed_body(item_id: str, solid: Solid, matrix: np.ndarray) -> PlacedBody:
    """The item at a (4, 4) pose; the centre of mass is that of the transformed solid mesh.

    Examples
    --------
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> m = np.eye(4); m[:3, 3] = (0.05, 0.05, 0.05)
    >>> placed_body("b", Solid(box.vertices, box.faces, 1.0), m).com.round(6).tolist()
    [0.05, 0.05, 0.05]
    """
    mesh = trimesh.Trimesh(np.asarray(solid.vertices, dtype=float), np.asarray(solid.faces), process=False)
    mesh.apply_transform(matrix)
    return PlacedBody(item_id, mesh, float(solid.mass), np.asarray(mesh.center_mass, dtype=float))


def check_plan_geometry(
    index: int,
    order: Sequence[str],
    poses: Mapping[str, np.ndarray],
    grasps: Mapping[str, Any],
    cdg: CDG,
    solids: Mapping[str, Solid],
    container: Container,
    physics: Mapping[str, float],
    gripper: Gripper,
    max_down_sets: int | None = None,
    cache: GeometryCache | None = None,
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
    gripper : Gripper
    max_down_sets : int, optional
        Refuse to enumerate more.
    cache : GeometryCache, optional
        Pairwise answers shared with other plans or checks.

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
    >>> check_plan_geometry(0, *args, Gripper())[0]
    []
    >>> m2 = m.copy(); m2[2, 3] += 0.01
    >>> check_plan_geometry(0, ["a"], {"a": m2}, *args[2:], Gripper())[0]
    ["plan 0: down-set {a} is not in equilibrium: item 'a' is unbalanced (residual 1, tolerance 0.001)"]
    """
    cache = GeometryCache() if cache is None else cache
    tol = float(physics["penetration_tolerance"])
    margin = float(physics["contact_margin"])
    mu = float(physics["mu"])
    context = (container.length, container.width, container.height, tol, margin,
               tuple(sorted(gripper.to_json().items())))
    where = f"plan {index}"
    reasons: list[str] = []
    stats: dict[str, Any] = {}
    times: dict[str, float] = {}
    hits_before = cache.hits

    clock = time.perf_counter()
    bodies: dict[str, PlacedBody] = {}
    keys: dict[str, tuple] = {}
    for v in order:
        matrix = np.asarray(poses[v], dtype=float)
        bodies[v] = placed_body(v, solids[v], matrix)
        keys[v] = (v, solids[v].key or id(solids[v]), matrix.tobytes())
        if not contained(bodies[v].mesh, container, tol):
            lo, hi = bodies[v].mesh.bounds
            reasons.append(f"{where}: item {v!r} sticks out of the container (bounds {np.round(lo, 4).tolist()} "
                           f"to {np.round(hi, 4).tolist()})")
    times["containment"] = time.perf_counter() - clock

    clock = time.perf_counter()
    pairs = 0
    for j, v in enumerate(order):
        for u in order[:j]:
            pairs += 1
            depth = cache.get(("penetration", context, keys[u], keys[v]),
                              lambda u=u, v=v: _penetration(bodies[u], bodies[v], tol))
            if depth > tol:
                reasons.append(f"{where}: items {u!r} and {v!r} interpenetrate by {1000 * depth:.2f} mm "
                               f"(tolerance {1000 * tol:.2f} mm)")
    stats["pairs"] = pairs
    times["collision"] = time.perf_counter() - clock

    clock = time.perf_counter()
    contacts: list[Contact] = []
    for v in order:  # the order of find_contacts: environment first, then pairs with the earlier body as a
        contacts.extend(cache.get(("environment", context, keys[v]),
                                  lambda v=v: environment_contacts(bodies[v], container, margin)))
    for i, u in enumerate(order):
        for v in order[i + 1:]:
            contacts.extend(cache.get(("contacts", context, keys[u], keys[v]),
                                      lambda u=u, v=v: pair_contacts(bodies[u], bodies[v], margin)))
    stats["contacts"] = len(contacts)
    times["contacts"] = time.perf_counter() - clock

    clock = time.perf_counter()
    anc = ancestors_of(cdg)
    for v in order:
        grasp = grasps.get(v)
        if grasp is None:
            reasons.append(f"{where}: item {v!r} has no grasp point")
            continue
        try:
            grasp_array = np.asarray(grasp, dtype=float)
            tool = gripper_mesh(gripper, bodies[v], grasp_array)
        except (ValueError, TypeError) as exc:
            reasons.append(f"{where}: the grasp of item {v!r} is unusable ({exc})")
            continue
        load = (keys[v], grasp_array.tobytes())
        blockers = [u for u in order if u != v and cache.get(
            ("loading", context, load, keys[u]),
            lambda u=u: bool(loading_obstructions(bodies[v], tool, [bodies[u]], None, tol)))]
        blockers += cache.get(("walls", context, load),
                              lambda: loading_obstructions(bodies[v], tool, [], container, tol))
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
    solved = 0
    for state in states:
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
    solved += lp.solved
    stats["down_sets"] = len(states)
    stats["lp_solves"] = solved
    stats["cache_hits"] = cache.hits - hits_before
    times["equilibrium"] = time.perf_counter() - clock
    stats["seconds"] = {k: round(t, 6) for k, t in times.items()}
    return reasons, stats


def _penetration(a: PlacedBody, b: PlacedBody, tol: float) -> float:
    """How deep ``b`` interpenetrates ``a`` beyond touching (0 when apart or within the tolerance)."""
    scene = CollisionScene(None)
    scene.add(a)
    hits = scene.penetrations(b.mesh, tol)
    return max((depth for _, depth in hits), default=0.0)
