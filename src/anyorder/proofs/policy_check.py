"""Walk a QOP policy tree from a certificate and check it covers every arrival sequence.

Trusts nothing in the tree but its shape.  At every node the remaining arrivals
are recomputed; the node must branch on each remaining item (each remaining
class), pack at most what keeps the buffer within k, and at a leaf the named
plan must explain every placement made on the path (same class, same pose, each
a root of what is left when placed) and, after packing every held item it can,
have at most k non-root items left — then the greedy rule finishes any order.

A node may name a shared subtree (``"subtree": i``) instead of its own children: the walk then
continues into ``subtrees[i]``'s children exactly as if they were written under that node, with
that node's path (its arrivals, placements in their order and held items), so every path is checked
as in the tree written out.  A node inside ``subtrees[j]`` may only name a subtree ``i < j`` (no
cycles), and the walk stops, rejecting the certificate, past :data:`MAX_WALKED_NODES` nodes.

A shared subtree is walked once per *unordered* context: the items arrived, the items held and the
placements made (as a set).  Everything inside it depends on that context alone, except a leaf's
check of the path's placements in their order, which runs through the placements one at a time and
carries nothing forward but the set of plan items used.  So when a node names a subtree already
walked without a fault under the same unordered context, the walk runs only that part: for every
plan named by a leaf of the subtree, it places this path's placements in this path's order and
requires the same set of plan items as the first walk.  Any difference, or any fault in the first
walk, and the subtree is walked again in full under this path (so every faulty path is still named).
The node and leaf counts are those of the tree written out.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from anyorder.model import CDG

_POSE_ATOL = 1e-6
MAX_WALKED_NODES = 5_000_000
"""The most nodes the walk visits (shared subtrees once under each node naming them)."""
DEADLINE_EVERY = 1024
"""The walk calls its deadline once per this many visited nodes."""


def _ancestors(cdg: CDG) -> dict[str, frozenset[str]]:
    # Written here again so the checker shares no search code with the solvers.
    out: dict[str, frozenset[str]] = {}
    parents: dict[str, list[str]] = {v: [] for v in cdg.items}
    for u, v in cdg.edges:
        parents[v].append(u)
    pending = list(cdg.items)
    while pending:
        progressed = []
        for v in pending:
            if all(p in out for p in parents[v]):
                acc: set[str] = set()
                for p in parents[v]:
                    acc.add(p)
                    acc |= out[p]
                out[v] = frozenset(acc)
                progressed.append(v)
        if not progressed:
            raise ValueError("cyclic CDG")
        pending = [v for v in pending if v not in out]
    return out


@dataclass(frozen=True)
class _Walked:
    """A shared subtree walked without a fault under one unordered context."""

    used: dict[int, frozenset[str] | str]  # per plan named by a leaf inside: the items the path's placements used
    nodes: int
    leaves: int


class _PolicyWalker:
    def __init__(self, items: Sequence[str], plans: Sequence[Mapping[str, Any]], cdgs: Sequence[CDG],
                 classes: Mapping[str, str] | None, k: int, subtrees: Sequence[Any] = (),
                 deadline: Callable[[], None] | None = None) -> None:
        self.items = list(items)
        self.deadline = deadline
        self.visited = 0  # nodes actually visited (a shared subtree answered by an earlier walk is not)
        self.plans = plans
        self.subtrees = subtrees
        self.pose_arrays: dict[int, dict[str, np.ndarray]] = {}
        self.cdgs = cdgs
        self.anc = [_ancestors(g) for g in cdgs]
        self.cls = dict(classes) if classes else {v: v for v in items}
        self.k = k
        self.reasons: list[str] = []
        self.nodes = 0
        self.leaves = 0
        self.faults = 0
        # (subtree, arrived, held, placements as a set) -> a fault-free walk's plans, their used sets, counts
        self.walked: dict[tuple, _Walked] = {}
        self.leaf_plans: list[set[int]] = []  # the plans named by leaves of each subtree being walked

    def fail(self, path: Sequence[str], text: str) -> None:
        self.faults += 1
        if len(self.reasons) < 50:
            where = "root" if not path else "after " + ",".join(path)
            self.reasons.append(f"policy tree {where}: {text}")

    def body(self, node: Mapping[str, Any], path: list[str], limit: int) -> tuple[Any, Any, int] | None:
        """The node's children and leaf, read from the subtree it names if it names one; None if malformed."""
        if "subtree" not in node:
            return node.get("children") or [], node.get("leaf"), limit
        at = node.get("subtree")
        if "children" in node or "leaf" in node:
            self.fail(path, "a node naming a shared subtree has children or a leaf of its own")
            return None
        if isinstance(at, bool) or not isinstance(at, int) or not 0 <= at < limit:
            self.fail(path, f"names subtree {at!r}, which is not a subtree written before this one")
            return None
        body = self.subtrees[at]
        if not isinstance(body, Mapping) or not body.get("children") or "leaf" in body or "subtree" in body:
            self.fail(path, f"subtree {at} is not a list of children")
            return None
        return body["children"], None, at

    def count(self, nodes: int, path: Sequence[str]) -> bool:
        """Count nodes walked; False (and the fault, once) past :data:`MAX_WALKED_NODES`."""
        before, self.nodes = self.nodes, self.nodes + nodes
        if self.nodes <= MAX_WALKED_NODES:
            return True
        if before <= MAX_WALKED_NODES:
            self.fail(path, f"the tree has more than {MAX_WALKED_NODES} nodes to walk")
        return False

    def walk(self, node: Mapping[str, Any], path: list[str], arrived: list[str], held: list[str],
             packed: list[tuple[str, np.ndarray]], limit: int) -> None:
        if not self.count(1, path):
            return
        self.visited += 1
        if self.deadline is not None and self.visited % DEADLINE_EVERY == 0:
            self.deadline()
        read = self.body(node, path, limit)
        if read is None:
            return
        children, leaf, at = read
        if "subtree" in node:
            self.walk_shared(at, children, path, arrived, held, packed)
            return
        self.walk_children(children, leaf, path, arrived, held, packed, limit)

    def walk_shared(self, at: int, children: Any, path: list[str], arrived: list[str], held: list[str],
                    packed: list[tuple[str, np.ndarray]]) -> None:
        """Subtree ``at``'s children under this node's context, walked only if no earlier walk answers."""
        key = (at, frozenset(arrived), tuple(sorted(held)),
               frozenset((v, pose.shape, pose.tobytes()) for v, pose in packed))
        done = self.walked.get(key)
        if done is not None and all(self.placed(j, packed) == used for j, used in done.used.items()):
            self.leaves += done.leaves
            if self.leaf_plans:
                self.leaf_plans[-1] |= done.used.keys()
            self.count(done.nodes, path)
            return
        faults, nodes, leaves = self.faults, self.nodes, self.leaves
        self.leaf_plans.append(set())
        self.walk_children(children, None, path, arrived, held, packed, at)
        plans = self.leaf_plans.pop()
        if self.leaf_plans:
            self.leaf_plans[-1] |= plans
        if self.faults == faults:
            self.walked[key] = _Walked({j: self.placed(j, packed) for j in plans}, self.nodes - nodes,
                                       self.leaves - leaves)

    def walk_children(self, children: Any, leaf: Any, path: list[str], arrived: list[str], held: list[str],
                      packed: list[tuple[str, np.ndarray]], limit: int) -> None:
        if leaf is not None:
            self.check_leaf(leaf, path, arrived, held, packed)
            return
        remaining = [v for v in self.items if v not in arrived]
        if not remaining:
            self.fail(path, "every item has arrived but the node is not a leaf")
            return
        want = sorted({self.cls[v] for v in remaining})
        got = sorted(str(c.get("arrival")) for c in children)
        if got != want:
            missing = sorted(set(want) - set(got))
            extra = sorted(set(got) - set(want))
            self.fail(path, f"branches {got} but must branch on {want}"
                      + (f" (missing {missing})" if missing else "") + (f" (unexpected {extra})" if extra else ""))
            return
        for child in children:
            c = str(child.get("arrival"))
            item = child.get("item")
            if item not in remaining or self.cls.get(item) != c:
                self.fail(path, f"arrival {c!r} is given item {item!r}, not a remaining item of that class")
                continue
            now_held = held + [item]
            now_packed = list(packed)
            for entry in child.get("packed") or []:
                try:
                    v, pose = entry[0], np.asarray(entry[1], dtype=float)
                except (TypeError, IndexError, ValueError):
                    self.fail(path + [c], "malformed packing entry")
                    return
                if v not in now_held:
                    self.fail(path + [c], f"packs {v!r}, which is not held or arriving")
                    return
                now_held.remove(v)
                now_packed.append((v, pose))
            if sorted(child.get("buffer") or []) != sorted(now_held):
                self.fail(path + [c], f"buffer {child.get('buffer')} should be {now_held}")
                return
            if len(now_held) > self.k:
                self.fail(path + [c], f"holds {len(now_held)} items, more than the buffer of {self.k}")
                return
            self.walk(child, path + [c], arrived + [item], now_held, now_packed, limit)

    def placed(self, index: int, packed: Sequence[tuple[str, np.ndarray]]) -> frozenset[str] | str:
        """The items of plan ``index`` that explain the placements, in their order; or why they cannot."""
        plan, cdg, anc = self.plans[index], self.cdgs[index], self.anc[index]
        poses = self.pose_arrays.get(index)
        if poses is None:  # each plan's poses read once, however many leaves name it
            poses = self.pose_arrays[index] = {r: np.asarray(m, dtype=float)
                                               for r, m in (plan.get("poses") or {}).items()}
        used: set[str] = set()
        for v, pose in packed:  # each placement on the path, in order, explained by the plan
            match = [r for r in cdg.items if r not in used and self.cls.get(r) == self.cls.get(v)
                     and r in poses and np.allclose(poses[r], pose, atol=_POSE_ATOL)]
            if not match:
                return f"plan {index} has no free item of {v!r}'s class at the pose where {v!r} was placed"
            r = match[0]
            if not anc[r] <= used:
                return f"{v!r} was placed (as plan {index}'s {r!r}) before items it depends on"
            used.add(r)
        return frozenset(used)

    def check_leaf(self, leaf: Mapping[str, Any], path, arrived, held, packed) -> None:
        self.leaves += 1
        index = leaf.get("plan")
        if not isinstance(index, int) or not 0 <= index < len(self.plans):
            self.fail(path, f"leaf names plan {index!r}, which does not exist")
            return
        if self.leaf_plans:
            self.leaf_plans[-1].add(index)
        cdg, anc = self.cdgs[index], self.anc[index]
        placed = self.placed(index, packed)
        if isinstance(placed, str):
            self.fail(path, placed)
            return
        used = set(placed)
        waiting = list(held)
        moved = True
        while moved and waiting:  # clean the buffer
            moved = False
            for v in list(waiting):
                for r in cdg.items:
                    if r not in used and self.cls.get(r) == self.cls.get(v) and anc[r] <= used:
                        used.add(r)
                        waiting.remove(v)
                        moved = True
                        break
        non_roots = sum(1 for r in cdg.items if r not in used and not anc[r] <= used)
        if non_roots > self.k:
            self.fail(path, f"leaf plan {index} still has {non_roots} blocked items (more than the buffer of {self.k})")


def check_policy_tree(items: Sequence[str], plans: Sequence[Mapping[str, Any]], cdgs: Sequence[CDG],
                      root: Mapping[str, Any], *, buffer: int = 0,
                      classes: Mapping[str, str] | None = None,
                      subtrees: Sequence[Any] | None = None,
                      deadline: Callable[[], None] | None = None) -> tuple[list[str], dict[str, int]]:
    """Every reason the tree fails to be a QOP policy (empty: valid), and node counts.

    ``subtrees`` are the certificate's shared subtrees (``policy.subtrees``), which nodes name
    with ``"subtree": i``; the counts ``nodes`` and ``leaves`` are of the tree written out (a shared
    subtree under each name), ``visited`` the nodes the walk actually visited.  ``deadline`` is
    called every :data:`DEADLINE_EVERY` visited nodes and may raise to stop the walk.

    Examples
    --------
    >>> g = CDG(("a", "b"), [])
    >>> plan = {"poses": {"a": np.eye(4).tolist(), "b": np.eye(4).tolist()}}
    >>> check_policy_tree(["a", "b"], [plan], [g], {"leaf": {"plan": 0}})[0]
    []
    >>> check_policy_tree(["a", "b"], [plan], [CDG(("a", "b"), [("a", "b")])], {"leaf": {"plan": 0}})[0]
    ['policy tree root: leaf plan 0 still has 1 blocked items (more than the buffer of 0)']
    """
    if subtrees is None:
        subtrees = []
    if not isinstance(subtrees, list):
        return ["policy tree: 'subtrees' is not a list"], {"nodes": 0, "leaves": 0, "visited": 0}
    walker = _PolicyWalker(items, plans, cdgs, classes, buffer, subtrees, deadline)
    walker.walk(root, [], [], [], [], len(subtrees))
    return walker.reasons, {"nodes": walker.nodes, "leaves": walker.leaves, "visited": walker.visited}
