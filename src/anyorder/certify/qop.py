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

When the subtree under a placement fails (some arrival finds no placement with
the items above it fixed), the placement is revised before anything is refuted:
the oracle is asked for a plan with only the items packed above that node fixed
and the failing arrival sequence as precedences (so it packs exactly the
sequence that failed), the item takes its pose from that plan (shared with the
ancestors like any new plan), the failed subtree is discarded and searched
again; the other poses the plan states offer are tried next.  The deepest
placement on the failing path is revised first; once its revisions are spent
(``revisions_per_node``) the failure goes up to the placement above it, and the
whole search revises at most ``revisions`` placements.  A node's placement is
fixed once its subtree is complete, so every path still sees one pose per item.

An arrival that found no placement in a new plan is likely to fail again under
other prefixes, so every later new plan is first asked to pack up to ``ahead``
such arrivals still to come right after the arrival (most failures first): its
poses then leave them room.  That request is speculative, so it goes to the
oracle's ``reduced_effort()`` planner when it has one (the heightmap planner
without backtracking), and a refusal is followed by the plain request at full
effort; only full-effort refusals ever refute.

Before any of this the oracle's floor-only planner, when it offers one (``floor_only_planner()``: the
heightmap planner with every item on the container floor), is asked for one plan.  With no item on another,
only an item stopped from rolling by a neighbour or in the way of another's load depends on anything; when
the plan's CDG has no edges at all it packs in every arrival order at the same poses, so the root is a leaf
and the tree is that one plan.  Otherwise (no such plan, or one with edges) the search starts as below.

Two arrival prefixes that reach the same packed items at the same poses with the same items held
face the same future: the same remaining arrivals in the same box.  The search solves such a state
once (a transposition table keyed by the frozenset of (item, pose key) and the held tuple): a
completed subtree is kept with the *order pairs* its leaves need, the pairs (u, v) of packed items
where some leaf plan has u among v's ancestors, and another prefix reaching the key takes the subtree
(the same child nodes, shared) when it packed those items in an order that honours every pair, so
that every leaf plan still explains every placement on the new path, in its order.  Only completed
subtrees are kept, so nothing refuted is ever reused: a failure is searched again under each prefix
(with its own plan states and revisions), and a subtree completed under a placement that was revised
afterwards stays valid (its plans are kept).  The tree is then a DAG in memory; a certificate writes
each shared subtree once (:func:`anyorder.policy.policy_to_json`), the checker walks it under every
node naming it, and the node cap counts the nodes the search builds, a shared subtree once.

A leaf is a node where some plan state, after packing every buffered item it
can (cleaning), has at most ``k`` non-root items left: the greedy rule "pack an
arrival at the plan's pose of a free root of its class, else hold it" then
never holds more than ``k`` items, whatever arrives.  With ``k = 0`` that is
the paper's base case "the remaining CDG has no edges".
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from anyorder.deadline import deadline_after, now, planning_deadline, remaining
from anyorder.errors import InputError, OracleError, TimeLimitReached
from anyorder.model import Container, Item, ItemId, Plan, Pose
from anyorder.options import CertifyOptions
from anyorder.orders import prefix_cover
from anyorder.certify.caps import CapReached
from anyorder.certify.floor_plan import FloorAnswer, order_free_plan
from anyorder.oracle.base import Oracle, PlanFailure
from anyorder.policy import GreedyRunner, PolicyNode

POSE_DECIMALS = 6
REVISIONS_PER_NODE = 2
"""How many times one node's placement may be revised after the subtree under it failed."""
MAX_REVISIONS = 32
"""How many placements one search may revise in all (the time limit bounds it too)."""
TABLE_ENTRIES_PER_KEY = 4
"""How many completed subtrees (with different order pairs) the table keeps for one state."""
AHEAD = 2
"""How many of the arrivals that failed before a new plan is first asked to pack right after the arrival."""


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
        ``nodes`` (of the policy DAG, a shared subtree once), ``tree_nodes`` (of the tree it stands for,
        as a certificate writes it; certified results only), ``shared`` (nodes answered from the
        table of solved states), ``leaves`` (built), ``plans``, ``oracle_calls``, ``oracle_seconds``, ``seconds``, and
        ``revisions`` (placements revised after a failed subtree), ``revision_plans`` (new plans asked
        for the failing sequence that were used), ``revision_failures`` (such requests the oracle
        refused), ``discarded_nodes`` (nodes of the failed subtrees thrown away), ``ahead_plans`` and
        ``ahead_refusals`` (new plans asked to make room for arrivals that failed before: used, refused).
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


_Placement = tuple[ItemId, tuple[float, ...]]  # an item and its pose key
_Choice = tuple[ItemId, Pose, list[_State]]  # what to pack, where, and the child's plan states


_Pairs = frozenset[tuple[ItemId, ItemId]]  # (u, v): u must have been packed before v


@dataclass(frozen=True)
class _Solved:
    """A completed subtree kept in the table: what its node holds, and the order pairs it needs."""

    children: dict[str, PolicyNode]
    leaf_plan: int | None
    leaf_assignment: dict[ItemId, ItemId]
    before: _Pairs


def _honours(packed: Sequence[tuple[ItemId, Pose]], before: _Pairs) -> bool:
    """Whether the packing order ``packed`` puts u before v for every pair (u, v) of ``before``."""
    position = {v: i for i, (v, _) in enumerate(packed)}
    return all(position[u] < position[v] for u, v in before)


class _Failed(Exception):
    """A subtree could not be built: the oracle's failure at an arrival sequence, or a cap.

    Only an oracle failure at an arrival (``revisable``) is worth revising a placement for.
    """

    def __init__(self, failure: PlanFailure, prefix: tuple[ItemId, ...], revisable: bool = True) -> None:
        super().__init__(failure.reason)
        self.failure = failure
        self.prefix = prefix
        self.revisable = revisable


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
        revisions: int = MAX_REVISIONS,
        revisions_per_node: int = REVISIONS_PER_NODE,
        share: bool = True,
        ahead: int = AHEAD,
    ) -> None:
        self.items = tuple(items)
        self.ids = tuple(i.id for i in items)
        self.cls = dict(classes) if classes is not None else {v: v for v in self.ids}
        self.container = container
        self.oracle = oracle
        # the planner a speculative request is asked of: one whose refusal has a full request behind it
        reduced = getattr(oracle, "reduced_effort", None)
        self.quick: Oracle = reduced() if reduced is not None and ahead else oracle
        self.ahead = ahead
        # how often each item, arriving, found no placement in a new plan: the items to make room for
        self.trouble: dict[ItemId, int] = {}
        self.k = buffer
        self.max_nodes = max_nodes
        self.time_limit = time_limit
        self.deadline = deadline_after(time_limit)
        self.progress = progress
        self.plans: list[Plan] = []
        # Grasp of each placement made in the tree, so plans planned around it can record it too.
        self.grasp_at: dict[tuple[ItemId, tuple[float, ...]], tuple[float, float, float]] = {}
        self.revisions_left = revisions
        self.revisions_per_node = revisions_per_node
        self.stats: dict[str, Any] = {"nodes": 1, "leaves": 0, "plans": 0, "oracle_calls": 0, "oracle_seconds": 0.0,
                                      "revisions": 0, "revision_plans": 0, "revision_failures": 0, "revision_fruitless": 0,
                                      "discarded_nodes": 0, "shared": 0,
                                      "ahead_plans": 0, "ahead_refusals": 0}
        # The transposition table: (packed items with pose keys, held items) -> completed subtrees.
        self.sharing = share
        self.table: dict[tuple[frozenset[_Placement], tuple[ItemId, ...]], list[_Solved]] = {}
        self.floor = FloorAnswer(None, False)  # what the floor-only question found (floor_states)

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
            raise _Failed(CapReached(f"policy tree cap of {self.max_nodes} nodes reached"), (), revisable=False)

    def call_oracle(self, fixed: list[tuple[ItemId, Pose]], prior: Plan | None, nxt: ItemId,
                    arrivals: tuple[ItemId, ...], then: Sequence[ItemId] = (), oracle: Oracle | None = None) -> Plan:
        """A plan with ``fixed`` first at their poses, then ``nxt``, then the items ``then`` in that order.

        Asked of ``oracle`` (default: the search's oracle)."""
        t0 = time.perf_counter()
        try:
            with planning_deadline(remaining(self.deadline)):
                answer = (oracle or self.oracle).plan(
                    self.items, self.container, fixed=dict(fixed), prior=prior,
                    precedences=prefix_cover(self.ids, [v for v, _ in fixed] + [nxt, *then]).edges, buffer=0,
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

    def floor_states(self) -> list[_State]:
        """The root's plan state from a plan with every item on the floor, when it packs in every order.

        :func:`~anyorder.certify.floor_plan.order_free_plan`; nothing when there is none, so a refusal, or a
        plan with edges, refutes nothing: the search starts without it.  The plan has no edges, so the root is
        its leaf and no later plan is asked for around its placements (their grasps need no recording).
        """
        try:
            self.floor = order_free_plan(self.oracle, self.items, self.container, remaining(self.deadline))
        except TimeLimitReached:  # a call stopped at the deadline counts too
            self.stats["oracle_calls"] += 1
            raise
        self.stats["oracle_calls"] += self.floor.asked
        self.stats["oracle_seconds"] += self.floor.seconds
        if self.floor.plan is None:
            return []
        self.plans.append(self.floor.plan)
        return [_State(len(self.plans) - 1, frozenset(), {})]

    def make_leaf(self, node: PolicyNode, state: _State) -> _Pairs:
        """Make ``node`` a leaf following ``state``'s plan; the order pairs among the packed items it needs."""
        node.leaf_plan = state.plan
        node.leaf_assignment = dict(state.assignment)
        self.stats["leaves"] += 1
        return self.leaf_pairs(node)

    def leaf_pairs(self, node: PolicyNode) -> _Pairs:
        """The pairs (u, v) of packed items whose plan items are ancestor and descendant in the leaf's CDG."""
        assert node.leaf_plan is not None
        ancestors = self.plans[node.leaf_plan].cdg.ancestors
        tree_of = {r: v for v, r in node.leaf_assignment.items()}
        return frozenset((tree_of[a], v) for v, r in node.leaf_assignment.items() for a in ancestors[r]
                         if a in tree_of)

    def shared(self, node: PolicyNode, key, packed: list[tuple[ItemId, Pose]]) -> _Pairs | None:
        """Give ``node`` a completed subtree of the table that this packing order can use; its pairs, or None."""
        for solved in self.table.get(key, ()):
            if _honours(packed, solved.before):
                node.children = solved.children
                node.leaf_plan = solved.leaf_plan
                node.leaf_assignment = dict(solved.leaf_assignment)
                self.stats["shared"] += 1
                return solved.before
        return None

    def keep(self, node: PolicyNode, key, before: _Pairs) -> _Pairs:
        """Keep ``node``'s completed subtree in the table under ``key``; returns ``before``."""
        if self.sharing:
            entries = self.table.setdefault(key, [])
            if len(entries) < TABLE_ENTRIES_PER_KEY and all(e.before != before for e in entries):
                entries.append(_Solved(node.children, node.leaf_plan, dict(node.leaf_assignment), before))
        return before

    def recurse(self, node: PolicyNode, path: list[_Frame], packed: list[tuple[ItemId, Pose]],
                arrived: tuple[ItemId, ...], held: tuple[ItemId, ...]) -> _Pairs:
        """Build the subtree under ``node``; the order pairs among ``packed`` that its leaves need."""
        self.check_budget()
        states = path[-1].states
        key = (frozenset((v, pose_key(p)) for v, p in packed), held)
        for s in states:
            if self.is_leaf(s, held):
                return self.keep(node, key, self.make_leaf(node, s))
        if self.sharing:
            before = self.shared(node, key, packed)
            if before is not None:
                return before
        remaining = [v for v in self.ids if v not in set(arrived)]
        if not remaining:
            # Everything has arrived, only held items are left, and no plan places them yet.
            x, _pose, child_states = self.plan_new(states, path, packed, held, arrived)
            self.make_leaf(node, child_states[0])
            node.leaf_assignment = {v: v for v, _ in packed}
            return self.keep(node, key, self.leaf_pairs(node))
        here = {v for v, _ in packed}
        before: set[tuple[ItemId, ItemId]] = set()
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
                try:
                    below = self.recurse(child, path, packed, new_arrived, child.buffer)
                finally:
                    path.pop()
            else:
                candidates = (sigma,) + held  # the arrival first: prefer packing it
                choice = self.best_match(states, candidates)
                if choice is None:
                    choice = self.plan_new(states, path, packed, candidates, new_arrived)
                below = self.place(node, c, sigma, choice, path, packed, new_arrived, held, candidates)
            before.update((u, v) for u, v in below if u in here and v in here)
        return self.keep(node, key, frozenset(before))

    def place(self, node: PolicyNode, c: str, sigma: ItemId, choice: _Choice, path: list[_Frame],
              packed: list[tuple[ItemId, Pose]], arrived: tuple[ItemId, ...], held: tuple[ItemId, ...],
              candidates: tuple[ItemId, ...]) -> _Pairs:
        """Build the subtree of arrival ``c`` with the chosen placement, revising it while its subtree fails.

        Returns the order pairs the child's subtree needs (see :meth:`recurse`)."""
        states = path[-1].states
        tried: set[_Placement] = set()
        revised = 0
        while True:
            x, pose, child_states = choice
            tried.add((x, pose_key(pose)))
            child = PolicyNode(arrival=c, item=sigma, packed=[(x, pose)],
                               buffer=tuple(v for v in held + (sigma,) if v != x))
            node.children[c] = child
            nodes, leaves = self.stats["nodes"], self.stats["leaves"]
            path.append(_Frame(child_states, len(packed) + 1))
            try:
                return self.recurse(child, path, packed + [(x, pose)], arrived, child.buffer)
            except _Failed as exc:
                if not exc.revisable or revised >= self.revisions_per_node or self.revisions_left <= 0:
                    raise
                failed = exc
            finally:
                path.pop()
            # Discard the failed subtree: its nodes and leaves.  The plans it added to the ancestors'
            # states stay: each has the ancestors' packed items first, at their poses.
            self.stats["discarded_nodes"] += self.stats["nodes"] - nodes
            self.stats["nodes"], self.stats["leaves"] = nodes, leaves
            self.revisions_left -= 1  # spent even when no other placement is found
            revised += 1
            self.stats["revisions"] += 1
            choice = self.revise(states, path, packed, candidates, failed, tried)
            if choice is None:
                self.stats["revision_fruitless"] += 1
                raise failed

    def revise(self, states: list[_State], path: list[_Frame], packed: list[tuple[ItemId, Pose]],
               candidates: tuple[ItemId, ...], failed: _Failed, tried: set[_Placement]) -> _Choice | None:
        """Another placement for one of ``candidates``: one that packs the failed sequence, else another match.

        First a new plan with only ``packed`` fixed, the candidate next and the rest of the failing
        arrival sequence after it in arrival order (shared with the ancestors); then the other
        (item, pose) groups of :meth:`best_match`, best first.  Placements in ``tried`` are skipped.
        """
        placed = {v for v, _ in packed}
        prior = self.plans[states[0].plan] if states else None
        for x in candidates:
            then = [v for v in failed.prefix if v not in placed and v != x]
            try:
                plan = self.call_oracle(packed, prior, x, failed.prefix, then)
            except _Failed:
                self.stats["revision_failures"] += 1
                continue
            child_states = self.share(plan, path, packed, x)
            if (x, pose_key(plan.poses[x])) not in tried:
                self.stats["revision_plans"] += 1
                return x, plan.poses[x], child_states
        return next(self.matches(states, candidates, tried), None)

    def best_match(self, states: list[_State], candidates: tuple[ItemId, ...]) -> _Choice | None:
        """The (item, pose) packable by the most plan states, with those states advanced."""
        return next(self.matches(states, candidates), None)

    def matches(self, states: list[_State], candidates: tuple[ItemId, ...],
                skip: set[_Placement] | frozenset[_Placement] = frozenset()) -> Iterator[_Choice]:
        """Every (item, pose) some plan state can pack next, with those states advanced, most states first.

        Groups whose (item, pose key) is in ``skip`` are left out.
        """
        groups: dict[_Placement, list[tuple[_State, ItemId]]] = {}
        for s in states:
            plan = self.plans[s.plan]
            for r in self.free_roots(s):
                for x in candidates:
                    if self.cls[r] == self.cls[x]:
                        groups.setdefault((x, pose_key(plan.poses[r])), []).append((s, r))
        rank = {x: i for i, x in enumerate(candidates)}
        # max() of the greedy search: the first of the largest groups, the arrival preferred
        ranked = sorted(groups.items(), key=lambda kv: (-len(kv[1]), rank[kv[0][0]]))
        for (x, key), members in ranked:
            if (x, key) in skip:
                continue
            first_state, first_root = members[0]
            plan = self.plans[first_state.plan]
            pose = plan.poses[first_root]
            if first_root in plan.grasps:
                self.grasp_at[(x, pose_key(pose))] = plan.grasps[first_root]
            advanced = [_State(s.plan, s.packed | {r}, {**s.assignment, x: r}) for s, r in members]
            yield x, pose, advanced

    def share(self, plan: Plan, path: list[_Frame], packed: list[tuple[ItemId, Pose]], x: ItemId) -> list[_State]:
        """Keep a new plan (``packed`` first, then ``x``) as a state of every node on the path; its child's state."""
        self.plans.append(plan)
        idx = len(self.plans) - 1
        # Its first items are the path's packed items, so every ancestor can use it (line 13).
        for frame in path:
            done = [v for v, _ in packed[: frame.packed_count]]
            frame.states.append(_State(idx, frozenset(done), {v: v for v in done}))
        placed = [v for v, _ in packed] + [x]
        if x in plan.grasps:
            self.grasp_at[(x, pose_key(plan.poses[x]))] = plan.grasps[x]
        return [_State(idx, frozenset(placed), {v: v for v in placed})]

    def plan_new(self, states, path, packed, candidates, arrived):
        """Ask the oracle for a plan packing one of ``candidates`` next; share it with the ancestors.

        When arrivals still to come have found no placement before (``self.trouble``), the plan is first
        asked to pack up to ``ahead`` of them right after the candidate, most failures first, so that its
        poses leave them room; that request goes to the reduced-effort planner, and when it is refused
        the plain request follows at full effort, so a refusal of it never refutes anything.
        """
        prior = self.plans[states[0].plan] if states else None
        last: _Failed | None = None
        for x in candidates:
            ahead = sorted((v for v in self.trouble if v not in arrived and v != x),
                           key=lambda v: -self.trouble[v])[: self.ahead]
            if ahead:
                try:
                    plan = self.call_oracle(packed, prior, x, arrived, ahead, oracle=self.quick)
                except _Failed:
                    self.stats["ahead_refusals"] += 1
                else:
                    self.stats["ahead_plans"] += 1
                    return x, plan.poses[x], self.share(plan, path, packed, x)
            try:
                plan = self.call_oracle(packed, prior, x, arrived)
            except _Failed as exc:
                self.trouble[x] = self.trouble.get(x, 0) + 1
                last = exc
                continue
            return x, plan.poses[x], self.share(plan, path, packed, x)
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
    revisions: int = MAX_REVISIONS,
    revisions_per_node: int = REVISIONS_PER_NODE,
    share: bool = True,
    ahead: int = AHEAD,
    floor_first: bool = True,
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
    revisions : int
        When the subtree under a placement fails, revise placements before refuting: at most this
        many in all (0: the greedy tree of Alg. 3, which commits to every first placement).
    revisions_per_node : int
        ... and at most this many at one node.
    share : bool
        Solve each state (packed items at their poses, held items) once and share its subtree
        between the arrival prefixes that reach it in an order its leaves allow (the default);
        False builds a subtree for every prefix, as Alg. 3 does.
    ahead : int
        A new plan is first asked to pack up to this many of the arrivals still to come that found no
        placement before right after the arrival (at reduced effort when the oracle offers
        ``reduced_effort()``; the plain request follows a refusal).  0: never (the search before).
    floor_first : bool
        First ask the oracle's ``floor_only_planner()`` (when it has one) for a plan with every item on
        the floor; if its CDG has no edges it packs in every arrival order and the tree is that one leaf
        (the default).  False: never (the search before).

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
    for what, value in (("number of revisions", revisions), ("number of revisions per node", revisions_per_node),
                        ("number of items planned ahead", ahead)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise InputError(f"the {what} must be a non-negative integer, got {value!r}")
    time_limit = options.time_limit
    start = time.perf_counter()
    search = _QopSearch(items, container, oracle, options.buffer, classes, options.max_nodes, time_limit, progress,
                        revisions, revisions_per_node, share, ahead)
    root = PolicyNode()
    try:
        search.recurse(root, [_Frame(search.floor_states() if floor_first else [], 0)], [], (), ())
    except _Failed as exc:
        failure = search.floor.noted(_what_was_tried(exc.failure, search.stats))
        return _result(search, start, False, None, failure, exc.prefix)
    except TimeLimitReached:  # from the search or a planner call: carry the search's counts
        raise TimeLimitReached(time_limit or 0.0, dict(search.stats)) from None
    return _result(search, start, True, root, None, ())


def _what_was_tried(failure: PlanFailure, stats: Mapping[str, Any]) -> PlanFailure:
    """The failure, its reason saying which placements the search revised before giving up."""
    n = stats["revisions"]
    if not n:
        return failure
    fruitless = stats["revision_fruitless"]
    parts = [f"{stats['revision_plans']} placed as a new plan for the failing arrivals put it",
             f"{n - fruitless - stats['revision_plans']} as another plan state did",
             f"{fruitless} found no other placement"]
    refused = stats["revision_failures"]
    tried = (f"{n} revision{'s' if n > 1 else ''} of a placement tried before this refutation: "
             + ", ".join(parts)
             + (f" ({refused} planner call{'s' if refused > 1 else ''} for a failing sequence refused)" if refused else "")
             + "; each failed")
    return replace(failure, reason=f"{failure.reason} ({tried})")


def _result(search: _QopSearch, start: float, ok: bool, root, failure, prefix) -> QopResult:
    stats = dict(search.stats)
    if root is not None:
        stats["nodes"], stats["tree_nodes"] = root.count_nodes()
    stats["plans"] = len(search.plans)
    stats["oracle_seconds"] = round(stats["oracle_seconds"], 6)
    stats["seconds"] = round(time.perf_counter() - start, 6)
    return QopResult(ok, root, tuple(search.plans), search.container, search.k,
                     None if search.cls == {v: v for v in search.ids} else dict(search.cls),
                     failure, tuple(prefix), stats)
