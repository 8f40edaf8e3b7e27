"""Run a guarantee as items arrive: where does the next item go?

:class:`PolicyNode` is a QOP policy tree (built by :mod:`anyorder.certify.qop`, written
into and read back from certificates here); :class:`Packer` drives it arrival by arrival.  Inside the tree
it does what the node says (place one item at a fixed pose, or hold the
arrival in the buffer); once it reaches a leaf it follows the leaf's plan with
the greedy rule of Sec. VIII: an arrival goes to the plan's pose of a free root
of its class if there is one, else into the buffer, and after every placement
the buffer is cleaned.  :func:`ndop_schedule` answers the NDOP question for an
order revealed at once: which plan, and the sequence of placements.

A rejected arrival (unknown item, repeated, after the last) raises
:class:`~anyorder.errors.InputError` and leaves the packer unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from anyorder.errors import AnyorderError, InputError
from anyorder.model import ItemId, Plan, Pose


class PolicyBroken(AnyorderError):
    """The policy cannot handle an arrival it claims to handle (a wrong tree or plan)."""


@dataclass
class PolicyNode:
    """One arrival in a QOP policy tree.

    Attributes
    ----------
    arrival : str or None
        The class (or item, without classes) that arrived; None at the root.
    item : str or None
        The id the tree gives that arrival (an item of its class).
    packed : list of (str, Pose)
        What is packed on this arrival: nothing (held in the buffer) or one item.
    buffer : tuple of str
        Items held after this arrival.
    children : dict
        Next arrival (class or item) -> node.
    leaf_plan : int or None
        At a leaf: the index of the plan to follow greedily from here.
    leaf_assignment : dict
        At a leaf: tree item id -> that plan's item id, for the items packed so far.
    """

    arrival: str | None = None
    item: ItemId | None = None
    packed: list[tuple[ItemId, Pose]] = field(default_factory=list)
    buffer: tuple[ItemId, ...] = ()
    children: dict[str, PolicyNode] = field(default_factory=dict)
    leaf_plan: int | None = None
    leaf_assignment: dict[ItemId, ItemId] = field(default_factory=dict)

    def walk(self) -> Iterator[PolicyNode]:
        """Every node of the subtree, depth first, this one first.

        A subtree shared by several parents (the search solves a state once) is walked under each."""
        stack = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(list(node.children.values())))

    def count_nodes(self) -> tuple[int, int]:
        """The distinct node objects under this one (a shared subtree once), and the nodes of the tree.

        The tree is what :meth:`walk` and :meth:`to_json` expand: a subtree shared by several
        parents is counted under each.

        Examples
        --------
        >>> leaf = PolicyNode(arrival="b", item="b", leaf_plan=0)
        >>> shared = {"b": leaf}
        >>> root = PolicyNode(children={"a": PolicyNode("a", "a", children=shared),
        ...                             "c": PolicyNode("c", "c", children=shared)})
        >>> root.count_nodes()
        (4, 5)
        """
        expanded: dict[int, int] = {}

        def size(node: PolicyNode) -> int:
            known = expanded.get(id(node))
            if known is None:
                known = expanded[id(node)] = 1 + sum(size(c) for c in node.children.values())
            return known

        total = size(self)
        return len(expanded), total

    def to_json(self, _done: dict[int, dict[str, Any]] | None = None) -> dict[str, Any]:
        """The node as a certificate's ``policy`` entry (``docs/formats.md``), recursively.

        A subtree shared by several parents is written out under each (the format is a tree).

        Examples
        --------
        >>> leaf = PolicyNode(arrival="a", item="a", packed=[("a", Pose.identity())], leaf_plan=0)
        >>> doc = PolicyNode(children={"a": leaf}).to_json()
        >>> doc["children"][0]["leaf"], PolicyNode.from_json(doc).children["a"] == leaf
        ({'plan': 0, 'assignment': {}}, True)
        """
        done: dict[int, dict[str, Any]] = {} if _done is None else _done
        known = done.get(id(self))
        if known is not None:  # a shared node: the same entry again (json writes it out each time)
            return known
        out: dict[str, Any] = {
            "arrival": self.arrival,
            "item": self.item,
            "packed": [[v, p.matrix()] for v, p in self.packed],
            "buffer": list(self.buffer),
            "children": [c.to_json(done) for c in self.children.values()],
        }
        if self.leaf_plan is not None:
            out["leaf"] = {"plan": self.leaf_plan, "assignment": dict(self.leaf_assignment)}
        done[id(self)] = out
        return out

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> PolicyNode:
        """The inverse of :meth:`to_json`.

        Raises
        ------
        InputError
            When the entry is not a policy tree node (a pose not a finite 4 x 4 matrix, a bad leaf).
        """
        try:
            leaf = raw.get("leaf")
            return cls(
                arrival=raw.get("arrival"), item=raw.get("item"),
                packed=[(str(v), _pose_from_json(m)) for v, m in raw.get("packed") or []],
                buffer=tuple(raw.get("buffer") or ()),
                children={str(c["arrival"]): cls.from_json(c) for c in raw.get("children") or []},
                leaf_plan=None if leaf is None else int(leaf["plan"]),
                leaf_assignment={} if leaf is None else dict(leaf.get("assignment") or {}),
            )
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the policy tree cannot be read ({exc.__class__.__name__})") from None


def policy_to_json(root: PolicyNode) -> dict[str, Any]:
    """A certificate's ``policy`` entry: the tree, each subtree shared by several nodes written once.

    A node whose children several nodes share (the search solved that state once, see
    :mod:`anyorder.certify.qop`) is written with ``"subtree": i`` in place of its ``children``, and
    ``subtrees[i]`` is ``{"children": [...]}``; a subtree only refers to subtrees written before it
    (a lower index), so the references cannot form a cycle.  Without sharing the entry is
    ``{"root": NODE}``, as :meth:`PolicyNode.to_json` writes it (``docs/formats.md``).

    Examples
    --------
    >>> leaf = PolicyNode(arrival="b", item="b", leaf_plan=0)
    >>> shared = {"b": leaf}
    >>> root = PolicyNode(children={"a": PolicyNode("a", "a", children=shared),
    ...                             "c": PolicyNode("c", "c", children=shared)})
    >>> doc = policy_to_json(root)
    >>> [c["subtree"] for c in doc["root"]["children"]], len(doc["subtrees"])
    ([0, 0], 1)
    >>> back = policy_from_json(doc)
    >>> back.children["a"].children is back.children["c"].children, back.count_nodes()
    (True, (4, 5))
    """
    holders: dict[int, int] = {}
    seen: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if node.children:
            holders[id(node.children)] = holders.get(id(node.children), 0) + 1
        stack.extend(node.children.values())
    subtrees: list[dict[str, Any]] = []
    index: dict[int, int] = {}

    def write(node: PolicyNode) -> dict[str, Any]:
        out: dict[str, Any] = {"arrival": node.arrival, "item": node.item,
                               "packed": [[v, p.matrix()] for v, p in node.packed], "buffer": list(node.buffer)}
        if node.children and holders[id(node.children)] > 1:
            at = index.get(id(node.children))
            if at is None:
                body = {"children": [write(c) for c in node.children.values()]}  # its references come first
                at = index[id(node.children)] = len(subtrees)
                subtrees.append(body)
            out["subtree"] = at
        else:
            out["children"] = [write(c) for c in node.children.values()]
        if node.leaf_plan is not None:
            out["leaf"] = {"plan": node.leaf_plan, "assignment": dict(node.leaf_assignment)}
        return out

    doc: dict[str, Any] = {"root": write(root)}
    if subtrees:
        doc["subtrees"] = subtrees
    return doc


def policy_from_json(raw: Mapping[str, Any]) -> PolicyNode:
    """The inverse of :func:`policy_to_json`: the root of the policy, shared subtrees shared again.

    Raises
    ------
    InputError
        When the entry is not a policy (see :meth:`PolicyNode.from_json`), or a node refers to a
        subtree that is not written before the one it is in.
    """
    try:
        bodies: list[dict[str, PolicyNode]] = []

        def read(entry: Mapping[str, Any], limit: int) -> PolicyNode:
            if "subtree" not in entry:
                node = PolicyNode.from_json({k: v for k, v in entry.items() if k != "children"})
                node.children = {str(c["arrival"]): read(c, limit) for c in entry.get("children") or []}
                return node
            at = entry["subtree"]
            if isinstance(at, bool) or not isinstance(at, int) or not 0 <= at < limit:
                raise ValueError(f"subtree {at!r} is not one written before it")
            node = PolicyNode.from_json({k: v for k, v in entry.items() if k != "subtree"})
            node.children = bodies[at]
            return node

        for j, body in enumerate(raw.get("subtrees") or []):
            bodies.append({str(c["arrival"]): read(c, j) for c in body["children"]})
        return read(raw["root"], len(bodies))
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"the policy tree cannot be read ({exc.__class__.__name__}: {exc})") from None


def _pose_from_json(data: Any) -> Pose:
    rows = [[float(x) for x in row] for row in data]
    if len(rows) != 4 or any(len(r) != 4 for r in rows) or not all(math.isfinite(x) for r in rows for x in r):
        raise ValueError("a pose must be a finite 4 x 4 matrix")
    return Pose.from_matrix(rows)



@dataclass(frozen=True)
class Action:
    """One thing to do on an arrival.

    Attributes
    ----------
    kind : {"place", "hold"}
        Place ``item`` at ``pose``, or hold it in the buffer.
    item : str
        The real item id.
    pose : Pose or None
        Where, for "place".
    """

    kind: str
    item: ItemId
    pose: Pose | None = None

    def describe(self) -> str:
        """One line for a person: ``place mug at (0.100, 0.050, 0.000) ...``."""
        if self.kind == "hold":
            return f"hold {self.item} in the buffer"
        assert self.pose is not None
        x, y, z = self.pose.translation
        return f"place {self.item} at ({x:.4f}, {y:.4f}, {z:.4f})"


def greedy_placements(
    plan: Plan,
    arrivals: Sequence[ItemId],
    classes: Mapping[ItemId, str] | None = None,
    buffer: int = 0,
) -> list[Action]:
    """Follow one plan greedily on a whole arrival sequence (Sec. VIII).

    Raises
    ------
    PolicyBroken
        If the buffer would hold more than ``buffer`` items.

    Examples
    --------
    >>> from anyorder.model import CDG, Plan, Pose
    >>> p = Plan(("a", "b"), {"a": Pose.identity(), "b": Pose.identity()}, CDG(("a", "b"), [("a", "b")]))
    >>> [a.kind for a in greedy_placements(p, ["b", "a"], buffer=1)]
    ['hold', 'place', 'place']
    """
    runner = GreedyRunner(plan, classes, buffer, (), [])
    out: list[Action] = []
    for v in arrivals:
        out.extend(runner.arrive(v))
    return out


class GreedyRunner:
    """The greedy rule of Sec. VIII on one plan, from a given state.

    Parameters
    ----------
    plan : Plan
    classes : dict or None
        Item id -> class; an arrival may take the place of any free root of its class.
    k : int
        Buffer size.
    packed : iterable of str
        The plan's items already in the box (a down-set of its CDG).
    held : sequence of str
        Arrived items waiting in the buffer.

    Examples
    --------
    >>> from anyorder.model import CDG, Plan, Pose
    >>> p = Plan(("a", "b"), {"a": Pose.identity(), "b": Pose.identity()}, CDG(("a", "b"), [("a", "b")]))
    >>> runner = GreedyRunner(p, None, 1, ["a"], ["b"])
    >>> [a.item for a in runner.clean()], sorted(runner.used)
    (['b'], ['a', 'b'])
    """

    def __init__(self, plan: Plan, classes: Mapping[ItemId, str] | None, k: int,
                 packed: Iterable[ItemId], held: Sequence[ItemId]) -> None:
        self.plan = plan
        self.cls = classes
        self.k = k
        self.used = set(packed)  # plan ids packed
        self.held = list(held)  # real ids

    def _class(self, v: ItemId) -> str:
        return self.cls[v] if self.cls is not None else v

    def _free_root(self, real: ItemId) -> ItemId | None:
        cdg = self.plan.cdg
        c = self._class(real)
        for v in cdg.items:
            if v not in self.used and self._class(v) == c and cdg.ancestors[v] <= self.used:
                return v
        return None

    def clean(self) -> list[Action]:
        out = []
        moved = True
        while moved:
            moved = False
            for real in list(self.held):
                r = self._free_root(real)
                if r is not None:
                    self.used.add(r)
                    self.held.remove(real)
                    out.append(Action("place", real, self.plan.poses[r]))
                    moved = True
        return out

    def arrive(self, real: ItemId) -> list[Action]:
        r = self._free_root(real)
        if r is None:
            if len(self.held) >= self.k:
                raise PolicyBroken(f"the buffer of {self.k} is full when {real!r} arrives")
            self.held.append(real)
            return [Action("hold", real)]
        self.used.add(r)
        return [Action("place", real, self.plan.poses[r])] + self.clean()


class Packer:
    """Drive a QOP policy tree as items arrive.

    Parameters
    ----------
    root : PolicyNode
        The tree.
    plans : sequence of Plan
        The plans its leaves name.
    items : sequence of str
        Every item id of the order.
    buffer : int
        The k of the tree.
    classes : dict, optional
        Item id -> class; the tree branches on classes.

    Examples
    --------
    >>> from anyorder.model import Item, Container
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> from anyorder.certify.qop import certify_qop
    >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "ab"]
    >>> r = certify_qop(items, Container("c", 1, 1, 1), SyntheticOracle(1.0, seed=0))
    >>> p = Packer(r.root, r.plans, ["a", "b"])
    >>> [a.kind for a in p.arrive("b") + p.arrive("a")]
    ['place', 'place']
    """

    def __init__(self, root: PolicyNode, plans: Sequence[Plan], items: Sequence[ItemId], *, buffer: int = 0,
                 classes: Mapping[ItemId, str] | None = None) -> None:
        self.root = root
        self.plans = tuple(plans)
        self.items = tuple(items)
        self.k = buffer
        self.classes = dict(classes) if classes is not None else None
        self.node = root
        self.arrived: list[ItemId] = []
        self.tree_to_real: dict[ItemId, ItemId] = {}
        self.greedy: GreedyRunner | None = None
        self.placements: list[Action] = []
        if root.leaf_plan is not None:
            self._enter_leaf()

    def _class(self, v: ItemId) -> str:
        return self.classes[v] if self.classes is not None else v

    @property
    def done(self) -> bool:
        """True once every item has arrived."""
        return len(self.arrived) == len(self.items)

    def _enter_leaf(self) -> list[Action]:
        node = self.node
        if not 0 <= node.leaf_plan < len(self.plans):
            raise PolicyBroken(f"a leaf names plan {node.leaf_plan}, but the certificate has {len(self.plans)} plans")
        plan = self.plans[node.leaf_plan]
        try:
            held_real = [self.tree_to_real[t] for t in node.buffer]
        except KeyError as exc:
            raise PolicyBroken(f"a leaf holds {exc.args[0]!r}, which has not arrived") from None
        self.greedy = GreedyRunner(plan, self.classes, self.k, node.leaf_assignment.values(), held_real)
        return self.greedy.clean()

    def arrive(self, item: ItemId) -> list[Action]:
        """Tell the packer an item has arrived; get what to do.

        Raises
        ------
        InputError
            For an item not in the order, a repeated arrival, or one after the last;
            the packer's state is unchanged.
        """
        if item not in self.items:
            raise InputError(f"item {item!r} is not in this order")
        if item in self.arrived:
            raise InputError(f"item {item!r} has already arrived")
        if self.done:
            raise InputError("every item has already arrived")
        if self.greedy is not None:
            actions = self.greedy.arrive(item)
        else:
            child = self.node.children.get(self._class(item))
            if child is None:
                raise PolicyBroken(f"the policy tree has no branch for {item!r} here")
            self.tree_to_real[child.item] = item
            self.node = child
            try:
                actions = [Action("place", self.tree_to_real[t], pose) for t, pose in child.packed]
            except KeyError as exc:
                raise PolicyBroken(f"the policy places {exc.args[0]!r} before it arrives") from None
            if child.item not in {t for t, _ in child.packed}:
                # The arrival waits: nothing is packed, or a held item is packed first, making room.
                actions.append(Action("hold", item))
            if child.leaf_plan is not None:
                actions += self._enter_leaf()
        self._within_claim(item, actions)
        self.arrived.append(item)
        self.placements.extend(a for a in actions if a.kind == "place")
        return _straight_through(actions)

    def _within_claim(self, item: ItemId, actions: Sequence[Action]) -> None:
        """Refuse actions a broken tree asks for: placing an item twice or before it arrives, or a buffer past k."""
        placed = {a.item for a in self.placements}
        arrived = set(self.arrived) | {item}
        held = set(self.arrived) - placed
        for a in actions:
            if a.item not in arrived:
                raise PolicyBroken(f"the policy {a.kind}s {a.item!r} before it arrives")
            if a.kind == "place":
                if a.item in placed:
                    raise PolicyBroken(f"the policy places {a.item!r} twice")
                placed.add(a.item)
                held.discard(a.item)
            else:
                held.add(a.item)
            if len(held) > self.k:
                raise PolicyBroken(f"the policy holds {len(held)} items, more than the buffer of {self.k} "
                                   "the claim allows")


def _straight_through(actions: list[Action]) -> list[Action]:
    """Drop a "hold X" that the very next action undoes by placing X: X goes straight to its place."""
    out: list[Action] = []
    for k, action in enumerate(actions):
        following = actions[k + 1] if k + 1 < len(actions) else None
        if action.kind == "hold" and following is not None and following.kind == "place" and following.item == action.item:
            continue
        out.append(action)
    return out


def ndop_schedule(
    plans: Sequence[Plan], order: Sequence[ItemId], *, buffer: int = 0, classes: Mapping[ItemId, str] | None = None
) -> tuple[int, list[Action]]:
    """For an arrival order revealed at once: the first plan that handles it, and the placements.

    Raises
    ------
    PolicyBroken
        If no plan handles the order (the guarantee does not hold for it).

    Examples
    --------
    >>> from anyorder.model import CDG, Plan, Pose
    >>> p = Plan(("a", "b"), {"a": Pose.identity(), "b": Pose.identity()}, CDG(("a", "b"), [("a", "b")]))
    >>> ndop_schedule([p], ["a", "b"])[0]
    0
    """
    from anyorder.compat import class_compatible, class_string_of

    for index, plan in enumerate(plans):
        if classes is None:
            try:
                return index, greedy_placements(plan, order, None, buffer)
            except PolicyBroken:
                continue
        check = class_compatible(class_string_of(order, classes), plan.cdg, classes, buffer=buffer)
        if check.compatible and check.order is not None:
            # The i-th arrival plays the plan's item check.order[i]: rename, then follow greedily.
            return index, greedy_placements(renamed_plan(plan, dict(zip(check.order, order))), order, None, buffer)
    raise PolicyBroken("no plan of this guarantee handles that arrival order")


def renamed_plan(plan: Plan, rename: Mapping[ItemId, ItemId]) -> Plan:
    """The same plan with its item ids renamed (identical items swapped).

    Examples
    --------
    >>> from anyorder.model import CDG, Plan, Pose
    >>> p = Plan(("a", "b"), {"a": Pose.identity(), "b": Pose.identity()}, CDG(("a", "b"), [("a", "b")]))
    >>> renamed_plan(p, {"a": "b", "b": "a"}).cdg.edges
    (('b', 'a'),)
    """
    from anyorder.model import CDG

    return Plan(
        tuple(rename[v] for v in plan.order),
        {rename[v]: pose for v, pose in plan.poses.items()},
        CDG(tuple(rename[v] for v in plan.cdg.items), [(rename[u], rename[v]) for u, v in plan.cdg.edges]),
    )
