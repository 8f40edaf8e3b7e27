"""QOP-Solve (Alg. 3 / 4, with classes Alg. 6 and a buffer Alg. 8): a policy tree.

A node of the tree is an arrival; it records what is packed on that arrival
(at most one item, at a pose that never changes afterwards) and what is held
in the buffer.  One implementation serves all four variants:

* without classes every item is its own class, so branching on classes is
  branching on items (Alg. 3);
* with ``buffer = 0`` the buffer never holds anything, so the item packed on
  an arrival is the arrival itself (Alg. 3 / 6);
* with ``buffer = k`` an arrival is held while the buffer has room, and once
  it is full one of the held items or the arrival is packed (Alg. 8).

Every node keeps the *plan states* still usable below it: a plan and the set
of its items already packed (a down-set of its CDG, each at the pose the tree
chose).  The location chosen for a packed item is the one compatible with the
most plan states (line 6 of Alg. 3); when no state can pack the arrival the
oracle is called with the packed items fixed and the previous plan as prior
(matching heuristic), and the new plan is shared with every ancestor (line 13).

A leaf is a node where some plan state, after packing every buffered item it
can (cleaning), has at most ``k`` non-root items left: the greedy rule "pack an
arrival at the plan's pose of a free root of its class, else hold it" then
never holds more than ``k`` items, whatever arrives.  With ``k = 0`` that is
the paper's base case "the remaining CDG has no edges".
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from anyorder.deadline import deadline_after, now, planning_deadline, remaining
from anyorder.errors import InputError, OracleError, TimeLimitReached
from anyorder.model import Container, Item, ItemId, Plan, Pose
from anyorder.options import CertifyOptions
from anyorder.orders import prefix_cover
from anyorder.oracle.base import Oracle, PlanFailure
from anyorder.policy import GreedyRunner, PolicyNode

POSE_DECIMALS = 6


def pose_key(pose: Pose) -> tuple[float, ...]:
    """A hashable key of a pose, rounded to a micrometre / micro-radian scale.

    Examples
    --------
    >>> pose_key(Pose.identity())[:4]
    (1.0, 0.0, 0.0, 0.0)
    """
    flat = [x for row in pose.rotation for x in row] + list(pose.translation)
    return tuple(round(float(x), POSE_DECIMALS) + 0.0 for x in flat)


@dataclass(frozen=True)
class QopResult:
    """The outcome of :func:`certify_qop`.

    Attributes
    ----------
    certified : bool
        True iff the tree answers every arrival sequence.
    root : PolicyNode or None
        The policy tree.
    plans : tuple of Plan
        Every plan the leaves (and matching) refer to.
    container : Container
    buffer : int
    classes : dict or None
    failure : PlanFailure or None
        Why the oracle failed, when not certified.
    failed_prefix : tuple of str
        The arrival sequence (item ids) at which it failed.
    stats : dict
        ``nodes``, ``leaves``, ``plans``, ``oracle_calls``, ``oracle_seconds``, ``seconds``.
    """

    certified: bool
    root: PolicyNode | None
    plans: tuple[Plan, ...]
    container: Container
    buffer: int = 0
    classes: Mapping[ItemId, str] | None = None
    failure: PlanFailure | None = None
    failed_prefix: tuple[ItemId, ...] = ()
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class _State:
    """A plan still usable at a node: which of its items are packed (a down-set)."""

    plan: int
    packed: frozenset[ItemId]
    assignment: dict[ItemId, ItemId]  # tree id -> plan id


class _Failed(Exception):
    def __init__(self, failure: PlanFailure, prefix: tuple[ItemId, ...]) -> None:
        super().__init__(failure.reason)
        self.failure = failure
        self.prefix = prefix


@dataclass
class _Frame:
    """A node on the current path: its plan states and how many items are packed there."""

    states: list[_State]
    packed_count: int


class _QopSearch:
    def __init__(
        self,
        items: Sequence[Item],
        container: Container,
        oracle: Oracle,
        buffer: int,
        classes: Mapping[ItemId, str] | None,
        max_nodes: int | None,
        time_limit: float | None,
        progress: Callable[[dict[str, Any]], None] | None,
    ) -> None:
        self.items = tuple(items)
        self.ids = tuple(i.id for i in items)
        self.cls = dict(classes) if classes is not None else {v: v for v in self.ids}
        self.container = container
        self.oracle = oracle
        self.k = buffer
        self.max_nodes = max_nodes
        self.time_limit = time_limit
        self.deadline = deadline_after(time_limit)
        self.progress = progress
        self.plans: list[Plan] = []
        # Grasp of each placement made in the tree, so plans planned around it can record it too.
        self.grasp_at: dict[tuple[ItemId, tuple[float, ...]], tuple[float, float, float]] = {}
        self.stats: dict[str, Any] = {"nodes": 1, "leaves": 0, "plans": 0, "oracle_calls": 0, "oracle_seconds": 0.0}

    # --- plan-state helpers -------------------------------------------------

    def free_roots(self, state: _State) -> list[ItemId]:
        cdg = self.plans[state.plan].cdg
        return [v for v in cdg.items if v not in state.packed and cdg.ancestors[v] <= state.packed]

    def cleaned(self, state: _State, held: Sequence[ItemId]) -> frozenset[ItemId]:
        """The plan's packed set after packing every held item it can take, repeatedly."""
        runner = GreedyRunner(self.plans[state.plan], self.cls, self.k, state.packed, held)
        runner.clean()
        return frozenset(runner.used)

    def is_leaf(self, state: _State, held: Sequence[ItemId]) -> bool:
        packed = self.cleaned(state, held)
        cdg = self.plans[state.plan].cdg
        non_roots = sum(1 for v in cdg.items if v not in packed and not cdg.ancestors[v] <= packed)
        return non_roots <= self.k

    # --- the search -----------------------------------------------------------

    def check_budget(self) -> None:
        if self.deadline is not None and now() > self.deadline:
            raise TimeLimitReached(self.time_limit or 0.0, dict(self.stats))
        if self.max_nodes is not None and self.stats["nodes"] > self.max_nodes:
            raise _Failed(PlanFailure(f"policy tree cap of {self.max_nodes} nodes reached"), ())

    def call_oracle(self, fixed: list[tuple[ItemId, Pose]], prior: Plan | None, nxt: ItemId,
                    arrivals: tuple[ItemId, ...]) -> Plan:
        t0 = time.perf_counter()
        try:
            with planning_deadline(remaining(self.deadline)):
                answer = self.oracle.plan(
                    self.items, self.container, fixed=dict(fixed), prior=prior,
                    precedences=prefix_cover(self.ids, [v for v, _ in fixed] + [nxt]).edges, buffer=0,
                )
        finally:  # a call stopped at the deadline counts too
            self.stats["oracle_calls"] += 1
            self.stats["oracle_seconds"] += time.perf_counter() - t0
        if isinstance(answer, PlanFailure):
            raise _Failed(answer, arrivals)
        placed = {v for v, _ in fixed} | {nxt}
        if not answer.cdg.is_down_set(placed):
            raise OracleError(f"the oracle's plan does not pack {nxt!r} right after the fixed items")
        for v, pose in fixed:
            if pose_key(answer.poses[v]) != pose_key(pose):
                raise OracleError(f"the oracle's plan moved fixed item {v!r}")
        missing = {v: self.grasp_at[(v, pose_key(p))] for v, p in fixed
                   if v not in answer.grasps and (v, pose_key(p)) in self.grasp_at}
        return replace(answer, grasps={**answer.grasps, **missing}) if missing else answer

    def make_leaf(self, node: PolicyNode, state: _State) -> None:
        node.leaf_plan = state.plan
        node.leaf_assignment = dict(state.assignment)
        self.stats["leaves"] += 1

    def recurse(self, node: PolicyNode, path: list[_Frame], packed: list[tuple[ItemId, Pose]],
                arrived: tuple[ItemId, ...], held: tuple[ItemId, ...]) -> None:
        self.check_budget()
        states = path[-1].states
        for s in states:
            if self.is_leaf(s, held):
                self.make_leaf(node, s)
                return
        remaining = [v for v in self.ids if v not in set(arrived)]
        if not remaining:
            # Everything has arrived, only held items are left, and no plan places them yet.
            x, _pose, child_states = self.plan_new(states, path, packed, held, arrived)
            self.make_leaf(node, child_states[0])
            node.leaf_assignment = {v: v for v, _ in packed}
            return
        by_class: dict[str, ItemId] = {}
        for v in remaining:
            by_class.setdefault(self.cls[v], v)
        for c, sigma in by_class.items():
            child = PolicyNode(arrival=c, item=sigma)
            node.children[c] = child
            self.stats["nodes"] += 1
            if self.progress and self.stats["nodes"] % 50 == 0:
                self.progress({"stage": "qop", "nodes": self.stats["nodes"], "plans": len(self.plans),
                               "container": self.container.name})
            new_arrived = arrived + (sigma,)
            if len(held) < self.k:
                child.buffer = held + (sigma,)
                path.append(_Frame(list(states), len(packed)))
                self.recurse(child, path, packed, new_arrived, child.buffer)
                path.pop()
                continue
            candidates = (sigma,) + held  # the arrival first: prefer packing it
            choice = self.best_match(states, candidates)
            if choice is None:
                choice = self.plan_new(states, path, packed, candidates, new_arrived)
            x, pose, child_states = choice
            child.packed = [(x, pose)]
            child.buffer = tuple(v for v in held + (sigma,) if v != x)
            path.append(_Frame(child_states, len(packed) + 1))
            self.recurse(child, path, packed + [(x, pose)], new_arrived, child.buffer)
            path.pop()

    def best_match(self, states: list[_State], candidates: tuple[ItemId, ...]):
        """The (item, pose) packable by the most plan states, with those states advanced."""
        groups: dict[tuple[ItemId, tuple[float, ...]], list[tuple[_State, ItemId]]] = {}
        for s in states:
            plan = self.plans[s.plan]
            for r in self.free_roots(s):
                for x in candidates:
                    if self.cls[r] == self.cls[x]:
                        groups.setdefault((x, pose_key(plan.poses[r])), []).append((s, r))
        if not groups:
            return None
        rank = {x: i for i, x in enumerate(candidates)}
        (x, _), members = max(groups.items(), key=lambda kv: (len(kv[1]), -rank[kv[0][0]]))
        first_state, first_root = members[0]
        plan = self.plans[first_state.plan]
        pose = plan.poses[first_root]
        if first_root in plan.grasps:
            self.grasp_at[(x, pose_key(pose))] = plan.grasps[first_root]
        advanced = [_State(s.plan, s.packed | {r}, {**s.assignment, x: r}) for s, r in members]
        return x, pose, advanced

    def plan_new(self, states, path, packed, candidates, arrived):
        """Ask the oracle for a plan packing one of ``candidates`` next; share it with the ancestors."""
        prior = self.plans[states[0].plan] if states else None
        last: _Failed | None = None
        for x in candidates:
            try:
                plan = self.call_oracle(packed, prior, x, arrived)
            except _Failed as exc:
                last = exc
                continue
            self.plans.append(plan)
            idx = len(self.plans) - 1
            # Its first items are the path's packed items, so every ancestor can use it (line 13).
            for frame in path:
                done = [v for v, _ in packed[: frame.packed_count]]
                frame.states.append(_State(idx, frozenset(done), {v: v for v in done}))
            placed = [v for v, _ in packed] + [x]
            if x in plan.grasps:
                self.grasp_at[(x, pose_key(plan.poses[x]))] = plan.grasps[x]
            return x, plan.poses[x], [_State(idx, frozenset(placed), {v: v for v in placed})]
        if last is None:
            raise OracleError("no item to pack")
        raise last


def certify_qop(
    items: Sequence[Item],
    container: Container,
    oracle: Oracle,
    options: CertifyOptions = CertifyOptions(),
    *,
    classes: Mapping[ItemId, str] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> QopResult:
    """QOP-Solve: a policy tree whose placements never change once made.

    Parameters
    ----------
    items : sequence of Item
    container : Container
    oracle : Oracle
        The offline planner; called with the packed items fixed and the arrival next.
    options : CertifyOptions
        Uses ``buffer`` (k-item buffer, Alg. 8), ``max_nodes`` (give up uncertified
        past this many tree nodes) and ``time_limit`` (seconds; raises
        :class:`~anyorder.errors.TimeLimitReached`).
    classes : dict, optional
        Item id -> class name (Alg. 6): the tree branches on classes.
    progress : callable, optional
        Called now and then with ``nodes``, ``plans``, ``container``.

    Returns
    -------
    QopResult

    Examples
    --------
    >>> from anyorder.model import Item, Container
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]
    >>> r = certify_qop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=0.0, seed=0))
    >>> r.certified, r.stats["leaves"], r.stats["plans"]
    (True, 3, 1)
    """
    ids = tuple(i.id for i in items)
    if len(set(ids)) != len(ids):
        raise InputError("item ids must be distinct")
    time_limit = options.time_limit
    start = time.perf_counter()
    search = _QopSearch(items, container, oracle, options.buffer, classes, options.max_nodes, time_limit, progress)
    root = PolicyNode()
    try:
        search.recurse(root, [_Frame([], 0)], [], (), ())
    except _Failed as exc:
        return _result(search, start, False, None, exc.failure, exc.prefix)
    except TimeLimitReached:  # from the search or a planner call: carry the search's counts
        raise TimeLimitReached(time_limit or 0.0, dict(search.stats)) from None
    return _result(search, start, True, root, None, ())


def _result(search: _QopSearch, start: float, ok: bool, root, failure, prefix) -> QopResult:
    stats = dict(search.stats)
    stats["plans"] = len(search.plans)
    stats["oracle_seconds"] = round(stats["oracle_seconds"], 6)
    stats["seconds"] = round(time.perf_counter() - start, 6)
    return QopResult(ok, root, tuple(search.plans), search.container, search.k,
                     None if search.cls == {v: v for v in search.ids} else dict(search.cls),
                     failure, tuple(prefix), stats)
