"""Search-tree proofs of coverage (format ``anyorder-search-tree/1``) and their checker.

A search-tree proof walks arrival prefixes.  It covers plain coverage, a
k-item buffer, classes of identical items, and classes with a buffer::

    {"format": "anyorder-search-tree/1",
     "arrivals": "items" | "classes",   what arrives: item ids, or class names
     "buffer": k,
     "nodes": [node, ...]}               node 0 is the root (the empty prefix)

    node = {"leaf": i}                                          arrivals "items"
         | {"leaf": i, "packed": [ids], "buffered": [ids]}      arrivals "classes"
         | {"skip": [symbols], "branch": {symbol: child, ...}}  ("skip" optional)

A node stands for the arrival prefix on the path from the root to it.  Nodes
may be shared (``child`` is an index into ``nodes``): the prover merges
prefixes that reach the same *search state*, and the checker walks every path,
remembering which (node, state) pairs it has already checked.

**Plan states.**  The checker follows the greedy pack-as-soon-as-possible
policy for every plan: an arriving item is packed if all its CDG ancestors are
packed, else it goes to the buffer if fewer than k items wait there, else the
plan is dead; after every packing, buffered items whose ancestors are all
packed are packed, repeatedly.  The buffer after each arrival is then exactly
the set of arrived items with an ancestor not yet arrived, so a plan survives
a prefix iff the prefix is buffer-compatible with it (with ``k = 0``: every
arrived item came after all its predecessors).  With classes the t-th arrival
may be any unarrived item of its class, so a prefix leads to a *set* of plan
states ``(plan, packed, buffered)``, one per reachable assignment.

**Leaf** ``i``: some live state of plan ``i`` covers every completion because
at most k of its items can ever wait again: the buffered items plus the
unarrived items with an unpacked ancestor (for ``k = 0``: the plan's CDG
restricted to the remaining items has no edges).  With classes the leaf names
the state by its packed and buffered items, and the checker verifies that
this state is one it reached itself along the path.

**Branch**: first the ``skip`` symbols, each checked in turn: in every live
state, every unarrived item of that symbol has no unpacked ancestor and no
unpacked descendant (a singleton of the remaining graph), so it is packed on
arrival whenever it comes and changes nothing for any plan; the checker marks
those items packed and forgets the symbol.  Then ``branch`` must hold exactly
one child for every symbol that can still arrive.

The checker recomputes every state from the CDGs and trusts nothing in the
tree but its shape.  It rejects, with a reason naming the prefix: a missing
branch, a branch on a symbol that cannot arrive (the prefix would not be a
permutation prefix), a wrong skip, a leaf whose plan is dead or still has
edges (too many items that may wait), a child index that does not exist (a
truncated tree), a branch node with nothing left to branch on.

Examples
--------
>>> tree = {"format": "anyorder-search-tree/1", "arrivals": "items", "buffer": 0,
...         "nodes": [{"branch": {"a": 1, "b": 2}}, {"leaf": 0}, {"leaf": 1}]}
>>> check_search_tree(["a", "b"], [[("a", "b")], [("b", "a")]], tree)
[]
>>> tree["nodes"][2] = {"leaf": 0}
>>> check_search_tree(["a", "b"], [[("a", "b")], [("b", "a")]], tree)
['prefix [b] (node 2): leaf plan 0 is not alive after this prefix']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from anyorder.errors import InputError
from anyorder.model import CDG, ItemId, validate_classes
from anyorder.proofs.canonical import normalise_cdgs

TREE_FORMAT = "anyorder-search-tree/1"

State = tuple[int, int, int]  # (plan index, packed mask, buffered mask)


def ancestor_masks(items: Sequence[ItemId], cdg: CDG) -> list[int]:
    """For each item position, the bitmask of its ancestors in ``cdg`` (fixpoint over the edges).

    Examples
    --------
    >>> ancestor_masks(["a", "b", "c"], CDG(("a", "b", "c"), [("a", "b"), ("b", "c")]))
    [0, 1, 3]
    """
    index = {v: i for i, v in enumerate(items)}
    pairs = [(index[u], index[v]) for u, v in cdg.edges]
    anc = [0] * len(items)
    changed = True
    while changed:
        changed = False
        for u, v in pairs:
            grown = anc[v] | anc[u] | (1 << u)
            if grown != anc[v]:
                anc[v] = grown
                changed = True
    return anc


def _bits(mask: int) -> Iterable[int]:
    while mask:
        low = mask & -mask
        yield low.bit_length() - 1
        mask ^= low


class _Machine:
    """The plan-state transitions the checker recomputes (see the module docstring)."""

    def __init__(self, items: tuple[ItemId, ...], cdgs: list[CDG], k: int, classes: dict[ItemId, str] | None):
        self.items = items
        self.index = {v: i for i, v in enumerate(items)}
        self.k = k
        self.full = (1 << len(items)) - 1
        self.anc = [ancestor_masks(items, g) for g in cdgs]
        self.desc: list[list[int]] = []
        for anc in self.anc:
            desc = [0] * len(items)
            for v, mask in enumerate(anc):
                for u in _bits(mask):
                    desc[u] |= 1 << v
            self.desc.append(desc)
        if classes is None:
            self.symbols = list(items)
            self.masks = [1 << i for i in range(len(items))]
        else:
            order: dict[str, int] = {}
            for v in items:
                order.setdefault(classes[v], len(order))
            self.symbols = list(order)
            self.masks = [0] * len(order)
            for i, v in enumerate(items):
                self.masks[order[classes[v]]] |= 1 << i
        self.symbol_index = {s: i for i, s in enumerate(self.symbols)}

    def arrive(self, state: State, symbol: int) -> list[State]:
        plan, packed, buffered = state
        anc = self.anc[plan]
        out = []
        for v in _bits(self.masks[symbol] & ~(packed | buffered)):
            bit = 1 << v
            if not anc[v] & ~packed:
                packed_now, buffered_now = packed | bit, buffered
                freed = True
                while freed:
                    freed = False
                    for w in _bits(buffered_now):
                        if not anc[w] & ~packed_now:
                            packed_now |= 1 << w
                            buffered_now &= ~(1 << w)
                            freed = True
                out.append((plan, packed_now, buffered_now))
            elif buffered.bit_count() < self.k:
                out.append((plan, packed, buffered | bit))
        return out

    def may_wait(self, state: State) -> int:
        plan, packed, buffered = state
        anc = self.anc[plan]
        unarrived = self.full & ~(packed | buffered)
        return buffered.bit_count() + sum(1 for v in _bits(unarrived) if anc[v] & ~packed)

    def skip_blocker(self, states: Iterable[State], symbol: int) -> tuple[int, ItemId] | None:
        """A (plan, item) showing the symbol is not skippable, or None."""
        for plan, packed, buffered in sorted(states):
            for v in _bits(self.masks[symbol] & ~(packed | buffered)):
                if (self.anc[plan][v] | self.desc[plan][v]) & ~packed:
                    return plan, self.items[v]
        return None

    def mask_of(self, names: Any) -> int | None:
        if not isinstance(names, list):
            return None
        mask = 0
        for v in names:
            if not isinstance(v, str) or v not in self.index:
                return None
            mask |= 1 << self.index[v]
        return mask


class _Walk:
    def __init__(self, machine: _Machine, nodes: list[Any], with_classes: bool, max_reasons: int):
        self.m = machine
        self.nodes = nodes
        self.with_classes = with_classes
        self.max_reasons = max_reasons
        self.reasons: list[str] = []
        self.done: set[tuple[int, tuple[int, ...], frozenset[State]]] = set()

    def fail(self, where: str, why: str) -> None:
        if len(self.reasons) < self.max_reasons:
            self.reasons.append(f"{where}: {why}")

    def full(self) -> bool:
        return len(self.reasons) >= self.max_reasons

    def visit(self, ref: Any, counts: tuple[int, ...], states: frozenset[State], prefix: list[str]) -> None:
        where = f"prefix [{' '.join(prefix)}]"
        if isinstance(ref, bool) or not isinstance(ref, int) or not 0 <= ref < len(self.nodes):
            self.fail(where, f"truncated tree: node {ref!r} does not exist")
            return
        where += f" (node {ref})"
        key = (ref, counts, states)
        if key in self.done or self.full():
            return
        self.done.add(key)
        node = self.nodes[ref]
        if not isinstance(node, dict) or ("leaf" in node) == ("branch" in node):
            self.fail(where, "a node must be either a leaf or a branch")
            return
        if "leaf" in node:
            self.leaf(node, states, where)
        else:
            self.branch(node, counts, states, prefix, where)

    def leaf(self, node: dict[str, Any], states: frozenset[State], where: str) -> None:
        m = self.m
        plan = node["leaf"]
        if isinstance(plan, bool) or not isinstance(plan, int) or not 0 <= plan < len(m.anc):
            self.fail(where, f"leaf names no plan: {plan!r}")
            return
        if self.with_classes:
            packed, buffered = m.mask_of(node.get("packed")), m.mask_of(node.get("buffered"))
            if packed is None or buffered is None:
                self.fail(where, f"leaf plan {plan} must list its packed and buffered item ids")
                return
            state = (plan, packed, buffered)
            if state not in states:
                self.fail(where, f"leaf plan {plan} cannot be in the named state after this prefix")
                return
        else:
            found = [s for s in states if s[0] == plan]
            if not found:
                self.fail(where, f"leaf plan {plan} is not alive after this prefix")
                return
            state = found[0]
        waiting = m.may_wait(state)
        if waiting > m.k:
            if m.k == 0:
                self.fail(where, f"leaf plan {plan} restricted to the remaining items still has edges")
            else:
                self.fail(where, f"leaf plan {plan} has {waiting} items that may still wait, more than {m.k}")

    def branch(
        self, node: dict[str, Any], counts: tuple[int, ...], states: frozenset[State], prefix: list[str], where: str
    ) -> None:
        m = self.m
        if not states:
            self.fail(where, "no plan is alive after this prefix")
            return
        skip = node.get("skip", [])
        branch = node["branch"]
        if not isinstance(skip, list) or not isinstance(branch, dict):
            self.fail(where, "'skip' must be a list and 'branch' an object")
            return
        left = list(counts)
        for name in skip:
            s = m.symbol_index.get(name) if isinstance(name, str) else None
            if s is None or not left[s]:
                self.fail(where, f"skips {name!r}, which cannot arrive after this prefix")
                return
            blocker = m.skip_blocker(states, s)
            if blocker is not None:
                plan, item = blocker
                self.fail(where, f"wrong skip of {name!r}: item {item!r} is not a singleton of plan {plan}")
                return
            left[s] = 0
            mask = m.masks[s]
            states = frozenset((p, packed | (mask & ~(packed | buf)), buf) for p, packed, buf in states)
        counts = tuple(left)
        for name in branch:
            s = m.symbol_index.get(name)
            if s is None or not counts[s]:
                why = f"branch on {name!r}, which cannot arrive after this prefix (not a permutation prefix)"
                self.fail(where, why)
                return
        missing = [m.symbols[s] for s, c in enumerate(counts) if c and m.symbols[s] not in branch]
        if missing:
            self.fail(where, f"missing branch for {', '.join(map(repr, missing))}")
            return
        if not branch:
            self.fail(where, "nothing is left to arrive: this node must be a leaf")
            return
        for name, child in branch.items():
            s = m.symbol_index[name]
            after = frozenset(t for state in states for t in m.arrive(state, s))
            child_counts = counts[:s] + (counts[s] - 1,) + counts[s + 1 :]
            self.visit(child, child_counts, after, [*prefix, name])
            if self.full():
                return


def check_search_tree(
    items: Sequence[ItemId],
    cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
    tree: Any,
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
    max_reasons: int = 20,
) -> list[str]:
    """Check a search-tree proof of the claim "these CDGs cover every arrival".

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : iterable of CDG or edge lists
        One per plan.
    tree : dict
        The proof (``anyorder-search-tree/1``, module docstring).
    buffer : int
        The claim's k (0: no buffer).
    classes : dict, optional
        The claim's item id -> class name map (arrivals are classes).
    max_reasons : int
        Stop after this many reasons.

    Returns
    -------
    list of str
        Empty iff the proof is valid; otherwise the reasons found.

    Examples
    --------
    >>> items, cdgs = ["a", "b", "c"], [[("a", "b")], [("b", "a")]]
    >>> tree = {"format": "anyorder-search-tree/1", "arrivals": "items", "buffer": 0,
    ...         "nodes": [{"skip": ["c"], "branch": {"a": 1, "b": 2}}, {"leaf": 0}, {"leaf": 1}]}
    >>> check_search_tree(items, cdgs, tree)
    []
    >>> check_search_tree(items, cdgs, tree, buffer=1)
    ['the tree is for a buffer of 0, the claim for a buffer of 1']
    """
    items = tuple(items)
    graphs = normalise_cdgs(items, cdgs)
    if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
    if classes is not None:
        classes = validate_classes(items, classes)
    if not isinstance(tree, dict):
        return ["the search tree must be a JSON object"]
    reasons = []
    if tree.get("format") != TREE_FORMAT:
        reasons.append(f"unknown search-tree format {tree.get('format')!r} (expected {TREE_FORMAT!r})")
    arrivals = "items" if classes is None else "classes"
    if tree.get("arrivals") != arrivals:
        reasons.append(f"the tree's arrivals are {tree.get('arrivals')!r}, the claim's are {arrivals!r}")
    if tree.get("buffer") != buffer:
        reasons.append(f"the tree is for a buffer of {tree.get('buffer')!r}, the claim for a buffer of {buffer}")
    nodes = tree.get("nodes")
    if not isinstance(nodes, list) or not nodes:
        reasons.append("the search tree has no nodes")
    if reasons:
        return reasons
    machine = _Machine(items, graphs, buffer, classes)
    walk = _Walk(machine, nodes, classes is not None, max_reasons)
    counts = tuple(mask.bit_count() for mask in machine.masks)
    walk.visit(0, counts, frozenset((i, 0, 0) for i in range(len(graphs))), [])
    return walk.reasons
