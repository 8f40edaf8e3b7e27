"""Walk a QOP policy tree from a certificate and check it covers every arrival sequence.

Trusts nothing in the tree but its shape.  At every node the remaining arrivals
are recomputed; the node must branch on each remaining item (each remaining
class), pack at most what keeps the buffer within k, and at a leaf the named
plan must explain every placement made on the path (same class, same pose, each
a root of what is left when placed) and, after packing every held item it can,
have at most k non-root items left — then the greedy rule finishes any order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from anyorder.model import CDG

_POSE_ATOL = 1e-6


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
                 classes: Mapping[str, str] | None, k: int) -> None:
        self.items = list(items)
        self.plans = plans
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

    def walk(self, node: Mapping[str, Any], path: list[str], arrived: list[str], held: list[str],
             packed: list[tuple[str, np.ndarray]]) -> None:
        self.nodes += 1
        leaf = node.get("leaf")
        if leaf is not None:
            self.check_leaf(leaf, path, arrived, held, packed)
            return
        remaining = [v for v in self.items if v not in arrived]
        if not remaining:
            self.fail(path, "every item has arrived but the node is not a leaf")
            return
        want = sorted({self.cls[v] for v in remaining})
        children = node.get("children") or []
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
            self.walk(child, path + [c], arrived + [item], now_held, now_packed)

    def check_leaf(self, leaf: Mapping[str, Any], path, arrived, held, packed) -> None:
        self.leaves += 1
        index = leaf.get("plan")
        if not isinstance(index, int) or not 0 <= index < len(self.plans):
            self.fail(path, f"leaf names plan {index!r}, which does not exist")
            return
        plan, cdg, anc = self.plans[index], self.cdgs[index], self.anc[index]
        poses = plan.get("poses", {})
        used: set[str] = set()
        for v, pose in packed:  # each placement on the path, in order, explained by the plan
            match = [r for r in cdg.items if r not in used and self.cls.get(r) == self.cls.get(v)
                     and r in poses and np.allclose(np.asarray(poses[r], dtype=float), pose, atol=_POSE_ATOL)]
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
                      classes: Mapping[str, str] | None = None) -> tuple[list[str], dict[str, int]]:
    """Every reason the tree fails to be a QOP policy (empty: valid), and node counts.

    Examples
    --------
    >>> g = CDG(("a", "b"), [])
    >>> plan = {"poses": {"a": np.eye(4).tolist(), "b": np.eye(4).tolist()}}
    >>> check_policy_tree(["a", "b"], [plan], [g], {"leaf": {"plan": 0}})[0]
    []
    >>> check_policy_tree(["a", "b"], [plan], [CDG(("a", "b"), [("a", "b")])], {"leaf": {"plan": 0}})[0]
    ['policy tree root: leaf plan 0 still has 1 blocked items (more than the buffer of 0)']
    """
    walker = _PolicyWalker(items, plans, cdgs, classes, buffer)
    walker.walk(root, [], [], [], [])
    return walker.reasons, {"nodes": walker.nodes, "leaves": walker.leaves}
