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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from anyorder.model import CDG

_POSE_ATOL = 1e-6
MAX_WALKED_NODES = 5_000_000
"""The most nodes the walk visits (shared subtrees once under each node naming them)."""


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


class _PolicyWalker:
    def __init__(self, items: Sequence[str], plans: Sequence[Mapping[str, Any]], cdgs: Sequence[CDG],
                 classes: Mapping[str, str] | None, k: int, subtrees: Sequence[Any] = ()) -> None:
        self.items = list(items)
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

    def fail(self, path: Sequence[str], text: str) -> None:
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

    def walk(self, node: Mapping[str, Any], path: list[str], arrived: list[str], held: list[str],
             packed: list[tuple[str, np.ndarray]], limit: int) -> None:
        self.nodes += 1
        if self.nodes > MAX_WALKED_NODES:
            if self.nodes == MAX_WALKED_NODES + 1:
                self.fail(path, f"the tree has more than {MAX_WALKED_NODES} nodes to walk")
            return
        read = self.body(node, path, limit)
        if read is None:
            return
        children, leaf, limit = read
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

    def check_leaf(self, leaf: Mapping[str, Any], path, arrived, held, packed) -> None:
        self.leaves += 1
        index = leaf.get("plan")
        if not isinstance(index, int) or not 0 <= index < len(self.plans):
            self.fail(path, f"leaf names plan {index!r}, which does not exist")
            return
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
                self.fail(path, f"plan {index} has no free item of {v!r}'s class at the pose where {v!r} was placed")
                return
            r = match[0]
            if not anc[r] <= used:
                self.fail(path, f"{v!r} was placed (as plan {index}'s {r!r}) before items it depends on")
                return
            used.add(r)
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
                      subtrees: Sequence[Any] | None = None) -> tuple[list[str], dict[str, int]]:
    """Every reason the tree fails to be a QOP policy (empty: valid), and node counts.

    ``subtrees`` are the certificate's shared subtrees (``policy.subtrees``), which nodes name
    with ``"subtree": i``; the counts are of the nodes walked, a shared subtree under each name.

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
        return ["policy tree: 'subtrees' is not a list"], {"nodes": 0, "leaves": 0}
    walker = _PolicyWalker(items, plans, cdgs, classes, buffer, subtrees)
    walker.walk(root, [], [], [], [], len(subtrees))
    return walker.reasons, {"nodes": walker.nodes, "leaves": walker.leaves}
