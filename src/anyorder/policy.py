"""Run a guarantee as items arrive: where does the next item go?

:class:`Packer` drives a QOP policy tree arrival by arrival.  Inside the tree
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

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from anyorder.errors import AnyorderError, InputError
from anyorder.model import ItemId, Plan, Pose


class PolicyBroken(AnyorderError):
    """The policy cannot handle an arrival it claims to handle (a wrong tree or plan)."""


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
        The tree (``anyorder.certify.qop.PolicyNode``).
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

    def __init__(self, root, plans: Sequence[Plan], items: Sequence[ItemId], *, buffer: int = 0,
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
        plan = self.plans[node.leaf_plan]
        held_real = [self.tree_to_real[t] for t in node.buffer]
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
            actions = [Action("place", self.tree_to_real[t], pose) for t, pose in child.packed]
            if child.item not in {t for t, _ in child.packed}:
                # The arrival waits: nothing is packed, or a held item is packed first, making room.
                actions.append(Action("hold", item))
            if child.leaf_plan is not None:
                actions += self._enter_leaf()
        self.arrived.append(item)
        self.placements.extend(a for a in actions if a.kind == "place")
        return actions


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
