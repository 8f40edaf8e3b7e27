"""The plain data of anyorder: items, CDGs, plans, containers, answers.

Everything here is a frozen dataclass or a free function over them; nothing here
calls a solver.  The semantics follow docs/design.md:

* a **CDG** is a DAG on item ids, edge ``(u, v)`` meaning *u is packed before v*;
* an order is **compatible** with a CDG iff every edge has its tail first;
* a **counterexample** to coverage is an acyclic set of must-precede pairs that
  closes a cycle with every CDG (often one violated edge per CDG); every linear
  extension of it is uncovered.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import combinations
from typing import Any

from anyorder.errors import InputError
from anyorder.graphs import find_cycle_in, topological_order, transitive_reduction

ItemId = str
Edge = tuple[ItemId, ItemId]


_INDEX_CACHE: dict[int, tuple[tuple[ItemId, ...], dict[ItemId, int]]] = {}
_INDEX_CACHE_SIZE = 16


def _neighbours(
    items: Sequence[ItemId], arcs: Iterable[tuple[ItemId, ItemId]]
) -> dict[ItemId, tuple[ItemId, ...]]:
    """Each item's heads over ``arcs`` (tail -> head), in arc order; every item has an entry."""
    out: dict[ItemId, list[ItemId]] = {v: [] for v in items}
    for u, v in arcs:
        out[u].append(v)
    return {v: tuple(h) for v, h in out.items()}


def item_index(items: Sequence[ItemId]) -> dict[ItemId, int]:
    """Item -> position in ``items``, shared by every caller that passes the same tuple.

    The CDGs of one instance share their item tuple; building, validating and
    checking each of them then costs its edges only, not the item count.  A
    list is indexed afresh at each call (it may change); duplicates raise.

    Raises
    ------
    InputError
        On a duplicate item.

    Examples
    --------
    >>> items = ("a", "b")
    >>> item_index(items) is item_index(items)
    True
    """
    if isinstance(items, tuple):
        hit = _INDEX_CACHE.get(id(items))
        if hit is not None and hit[0] is items:
            return hit[1]
    index = {v: i for i, v in enumerate(items)}
    if len(index) != len(items):
        dup = next(v for i, v in enumerate(items) if index[v] != i)
        raise InputError(f"duplicate item {dup!r}")
    if isinstance(items, tuple):
        if len(_INDEX_CACHE) >= _INDEX_CACHE_SIZE:
            _INDEX_CACHE.pop(next(iter(_INDEX_CACHE)))
        _INDEX_CACHE[id(items)] = (items, index)  # the tuple is held, so its id is not reused
    return index


@dataclass(frozen=True)
class CDG:
    """A constraint dependency graph: a DAG on item ids.

    Parameters
    ----------
    items : sequence of str
        The vertices (every item of the instance, including isolated ones).
    edges : iterable of (str, str)
        ``(u, v)`` means u must be packed before v.  Duplicates are merged.
        ``edges`` holds them sorted by item position; :attr:`listed` in the
        order given.

    Raises
    ------
    InputError
        On an unknown item, a self-loop or a cycle.

    Examples
    --------
    >>> g = CDG(("a", "b", "c"), [("a", "b"), ("b", "c"), ("a", "c")])
    >>> g.roots
    ('a',)
    >>> g.transitive_reduction().edges
    (('a', 'b'), ('b', 'c'))
    >>> g.is_compatible(["a", "b", "c"]), g.is_compatible(["b", "a", "c"])
    (True, False)
    """

    items: tuple[ItemId, ...]
    edges: tuple[Edge, ...] = ()

    def __init__(self, items: Iterable[ItemId], edges: Iterable[Sequence[ItemId]] = ()) -> None:
        items = tuple(items)
        order = item_index(items)
        clean: dict[Edge, None] = {}
        for e in edges:
            if len(e) != 2:
                raise InputError(f"an edge must be a pair [before, after], got {list(e)!r}")
            u, v = e
            if u not in order or v not in order:
                raise InputError(f"unknown item {u if u not in order else v!r}")
            if u == v:
                raise InputError(f"self-loop on item {u!r}")
            clean[u, v] = None
        sorted_edges = tuple(sorted(clean, key=lambda e: (order[e[0]], order[e[1]])))
        object.__setattr__(self, "items", items)
        object.__setattr__(self, "edges", sorted_edges)
        listed = tuple(clean)
        if listed != sorted_edges and not isinstance(edges, (set, frozenset)):  # a set's order is no input order
            object.__setattr__(self, "_listed", listed)  # not a field: equality and hashing see the sorted edges
        if any(order[u] > order[v] for u, v in sorted_edges):  # all edges forward in the item order: acyclic
            succ: dict[ItemId, list[ItemId]] = {}
            for u, v in sorted_edges:
                succ.setdefault(u, []).append(v)
            touched = sorted({w for e in sorted_edges for w in e}, key=order.__getitem__)
            cycle = find_cycle_in(touched, succ)  # only items with an edge can lie on a cycle
            if cycle:
                raise InputError("cycle " + " -> ".join(cycle))

    @property
    def listed(self) -> tuple[Edge, ...]:
        """The edges in the order they were given (duplicates merged at their first place).

        ``edges`` is sorted by item position and defines equality; ``listed``
        keeps the input's order, so an instance file, and the clause a formula
        makes of a CDG, list the edges as their source did.

        Examples
        --------
        >>> g = CDG(("a", "b", "c"), [("b", "c"), ("a", "c"), ("b", "c")])
        >>> g.edges, g.listed
        ((('a', 'c'), ('b', 'c')), (('b', 'c'), ('a', 'c')))
        >>> g == CDG(("a", "b", "c"), [("a", "c"), ("b", "c")])
        True
        """
        return self.__dict__.get("_listed", self.edges)

    @cached_property
    def parents(self) -> dict[ItemId, tuple[ItemId, ...]]:
        """Direct predecessors of each item."""
        return _neighbours(self.items, ((v, u) for u, v in self.edges))

    @cached_property
    def children(self) -> dict[ItemId, tuple[ItemId, ...]]:
        """Direct successors of each item."""
        return _neighbours(self.items, self.edges)

    @cached_property
    def roots(self) -> tuple[ItemId, ...]:
        """Items with no predecessor."""
        return tuple(v for v in self.items if not self.parents[v])

    @property
    def _index(self) -> dict[ItemId, int]:
        return item_index(self.items)

    @cached_property
    def ancestor_masks(self) -> dict[ItemId, int]:
        """The ancestors of each item as a bitmask over ``items`` (bit i = ``items[i]``)."""
        index = self._index
        out: dict[ItemId, int] = {}
        for v in topological_order(self.items, self.edges):
            acc = 0
            for p in self.parents[v]:
                acc |= out[p] | (1 << index[p])
            out[v] = acc
        return out

    @cached_property
    def ancestors(self) -> dict[ItemId, frozenset[ItemId]]:
        """All items that must come before each item (transitive)."""
        items = self.items
        out: dict[ItemId, frozenset[ItemId]] = {}
        for v, mask in self.ancestor_masks.items():
            members = []
            while mask:
                low = mask & -mask
                members.append(items[low.bit_length() - 1])
                mask ^= low
            out[v] = frozenset(members)
        return out

    def is_compatible(self, order: Sequence[ItemId]) -> bool:
        """True iff every edge of this CDG has its tail before its head in ``order``.

        The position map of a tuple ``order`` is shared (:func:`item_index`), so
        checking one order against many CDGs costs their edges, not the items.
        """
        pos = item_index(order)
        return all(pos[u] < pos[v] for u, v in self.edges)

    def violated_edges(self, order: Sequence[ItemId]) -> list[Edge]:
        """The edges ``(u, v)`` with ``v`` before ``u`` in ``order``."""
        pos = item_index(order)
        return [(u, v) for u, v in self.edges if pos[v] < pos[u]]

    def transitive_reduction(self) -> CDG:
        """The CDG with every edge implied by others removed (same compatible orders)."""
        index = self._index
        kept = transitive_reduction(len(self.items), [(index[u], index[v]) for u, v in self.edges])
        return CDG.unchecked(self.items, tuple((self.items[u], self.items[v]) for u, v in sorted(kept)))

    @classmethod
    def unchecked(cls, items: tuple[ItemId, ...], edges: tuple[Edge, ...]) -> CDG:
        """A CDG built without validation, for edges already known to be what the constructor would make.

        The caller guarantees that ``items`` are distinct and that ``edges`` are
        distinct pairs of them, sorted by item position, with no self-loop and
        no cycle (for example a subset of a valid CDG's edges, or pairs drawn
        forward along ``items``).  Nothing is checked or copied.

        Examples
        --------
        >>> g = CDG.unchecked(("a", "b", "c"), (("a", "b"), ("a", "c")))
        >>> g == CDG(("a", "b", "c"), [("a", "c"), ("a", "b")]), g.listed == g.edges
        (True, True)
        """
        out = object.__new__(cls)
        object.__setattr__(out, "items", items)
        object.__setattr__(out, "edges", edges)
        return out

    def transitive_closure_edges(self) -> frozenset[Edge]:
        """Every pair ``(u, v)`` with u an ancestor of v."""
        return frozenset((u, v) for v in self.items for u in self.ancestors[v])

    def restricted(self, keep: Iterable[ItemId]) -> CDG:
        """The CDG induced on ``keep`` (edges between kept items only)."""
        keep_set = set(keep)
        items = tuple(v for v in self.items if v in keep_set)
        return CDG(items, [(u, v) for u, v in self.listed if u in keep_set and v in keep_set])

    def is_down_set(self, placed: Iterable[ItemId]) -> bool:
        """True iff ``placed`` contains every ancestor of each of its items."""
        placed_set = set(placed)
        return all(self.ancestors[v] <= placed_set for v in placed_set)

    def to_json(self) -> list[list[ItemId]]:
        """The edge list, as in an instance file, in the order the edges were given (:attr:`listed`)."""
        return [list(e) for e in self.listed]


def full_cdg(order: Sequence[ItemId]) -> CDG:
    """The maximally dependent CDG of an order: every item after every earlier one.

    Examples
    --------
    >>> full_cdg(["a", "b", "c"]).transitive_reduction().edges
    (('a', 'b'), ('b', 'c'))
    """
    return CDG(order, list(combinations(order, 2)))


@dataclass(frozen=True)
class Counterexample:
    """A witness that a set of CDGs does not cover every arrival order.

    Attributes
    ----------
    order : tuple of str
        One full arrival order compatible with no CDG.
    prefix : tuple of str
        A prefix of ``order`` all of whose completions are uncovered.
    precedences : tuple of (str, str)
        The must-precede set R: ``(before, after)`` pairs, acyclic; every linear
        extension of R is uncovered.  Empty for a class or buffer counterexample
        where R does not apply.
    class_string : tuple of str, optional
        With equivalence classes: the class sequence of ``order``.
    """

    order: tuple[ItemId, ...]
    prefix: tuple[ItemId, ...]
    precedences: tuple[Edge, ...] = ()
    class_string: tuple[str, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        """The object of the ``verify`` command's ``counterexample`` field."""
        out: dict[str, Any] = {
            "order": list(self.order),
            "prefix": list(self.prefix),
            "precedences": [list(p) for p in self.precedences],
        }
        if self.class_string is not None:
            out["class_string"] = list(self.class_string)
        return out


@dataclass(frozen=True)
class CoverageResult:
    """The answer of a coverage engine.

    Attributes
    ----------
    covered : bool
        True iff every arrival order is compatible with at least one CDG.
    counterexample : Counterexample or None
        A witness when not covered.
    engine : str
        Which engine answered.
    stats : dict
        Counts and times (``seconds``, ``calls``, ``conflicts``, ...).
    """

    covered: bool
    counterexample: Counterexample | None
    engine: str
    stats: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The JSON object ``anyorder verify`` prints."""
        return {
            "covered": self.covered,
            "counterexample": None if self.counterexample is None else self.counterexample.to_json(),
            "engine": self.engine,
            "stats": dict(self.stats),
        }


@dataclass(frozen=True)
class CoverageInstance:
    """A DEPSET-COMPAT question: do these CDGs cover every arrival order?

    Attributes
    ----------
    items : tuple of str
        The item ids, distinct, at least one.
    cdgs : tuple of CDG
        One per plan, each over all of ``items``.
    classes : dict or None
        Item id -> class name, for equivalence classes of identical items.
    buffer : int
        The k of a k-item buffer (0: none).
    """

    items: tuple[ItemId, ...]
    cdgs: tuple[CDG, ...]
    classes: Mapping[ItemId, str] | None = None
    buffer: int = 0

    @staticmethod
    def build(
        items: Iterable[ItemId],
        cdgs: Iterable[Iterable[Sequence[ItemId]] | CDG],
        classes: Mapping[ItemId, str] | None = None,
        buffer: int = 0,
    ) -> CoverageInstance:
        """Validate raw data into an instance; errors name the offending CDG.

        Examples
        --------
        >>> inst = CoverageInstance.build(["a", "b"], [[("a", "b")], [("b", "a")]])
        >>> len(inst.cdgs), inst.buffer
        (2, 0)
        """
        items = tuple(items)
        if not items:
            raise InputError("the item list is empty")
        for v in items:
            if not isinstance(v, str) or not v:
                raise InputError(f"item ids must be non-empty strings, got {v!r}")
        seen: set[str] = set()
        for v in items:
            if v in seen:
                raise InputError(f"duplicate item {v!r}")
            seen.add(v)
        graphs = []
        for i, g in enumerate(cdgs):
            edges = g.listed if isinstance(g, CDG) else g
            try:
                graphs.append(CDG(items, edges))
            except InputError as exc:
                raise InputError(f"{exc} in CDG {i}") from None
        if isinstance(buffer, bool) or not isinstance(buffer, int):
            raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
        if buffer < 0:
            raise InputError(f"the buffer must be a non-negative integer, got {buffer}")
        if classes is not None:
            classes = validate_classes(items, classes)
        return CoverageInstance(items, tuple(graphs), classes, buffer)


def validate_classes(items: Sequence[ItemId], classes: Mapping[ItemId, str]) -> dict[ItemId, str]:
    """Check that a class map names exactly the given items.

    Examples
    --------
    >>> validate_classes(["a", "b"], {"a": "mug", "b": "mug"})
    {'a': 'mug', 'b': 'mug'}
    """
    if not isinstance(classes, Mapping):
        raise InputError("classes must map item ids to class names")
    known = set(items)
    for v, c in classes.items():
        if v not in known:
            raise InputError(f"the class map names unknown item {v!r}")
        if not isinstance(c, str) or not c:
            raise InputError(f"the class of item {v!r} must be a non-empty string")
    missing = [v for v in items if v not in classes]
    if missing:
        raise InputError(f"the class map misses item {missing[0]!r}")
    return {v: classes[v] for v in items}


# --- geometric model -------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """A rigid transform: rotation (3, 3) row-major and translation (3,), metres.

    Examples
    --------
    >>> p = Pose.identity()
    >>> p.matrix()[3]
    [0.0, 0.0, 0.0, 1.0]
    """

    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    translation: tuple[float, float, float]

    @staticmethod
    def identity() -> Pose:
        """The identity transform."""
        return Pose(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 0.0))

    @staticmethod
    def from_matrix(m: Sequence[Sequence[float]]) -> Pose:
        """From a (4, 4) homogeneous matrix (nested sequences or an array)."""
        rot = tuple(tuple(float(m[i][j]) for j in range(3)) for i in range(3))
        return Pose(rot, (float(m[0][3]), float(m[1][3]), float(m[2][3])))  # type: ignore[arg-type]

    def matrix(self) -> list[list[float]]:
        """The (4, 4) homogeneous matrix as nested lists."""
        rows = [list(self.rotation[i]) + [self.translation[i]] for i in range(3)]
        return rows + [[0.0, 0.0, 0.0, 1.0]]


@dataclass(frozen=True)
class Item:
    """One physical item to pack.

    Attributes
    ----------
    id : str
        Unique within an item set (``"mug#2"``).
    source : str
        Where its shape comes from: ``"ycb:025_mug"``, ``"box:0.1,0.05,0.02"``,
        ``"cylinder:0.03,0.1"`` (radius, height) or a mesh file path.
    class_name : str
        Items of one class are interchangeable (defaults to ``source``).
    mass : float or None
        Kilograms; ``None`` means volume times ``density``.
    density : float
        kg / m^3, used when ``mass`` is ``None``.
    unit : str
        The length unit of the source's numbers or mesh file: ``"m"``, ``"cm"``
        or ``"mm"``; the shape is scaled to metres when loaded.
    """

    id: ItemId
    source: str
    class_name: str = ""
    mass: float | None = None
    density: float = 500.0
    unit: str = "m"


@dataclass(frozen=True)
class Container:
    """An open-top box, inner dimensions in metres.

    Examples
    --------
    >>> Container("A1", 0.3, 0.2, 0.1).cost
    0.9
    """

    name: str
    length: float
    width: float
    height: float

    @property
    def cost(self) -> float:
        """Length plus girth: ``length + 2 * width + 2 * height`` (rounded to 1e-9)."""
        return round(self.length + 2 * self.width + 2 * self.height, 9)


@dataclass(frozen=True)
class Plan:
    """An offline packing plan: an order, a pose per item, and its CDG.

    Attributes
    ----------
    order : tuple of str
        The packing order the planner used.
    poses : dict of str to Pose
        Where each item goes.
    cdg : CDG
        Its dependency graph (transitively reduced).
    grasps : dict of str to (3,) float
        Where the gripper holds each item, in the container frame at its pose
        (empty for oracles without a gripper).
    """

    order: tuple[ItemId, ...]
    poses: Mapping[ItemId, Pose]
    cdg: CDG
    grasps: Mapping[ItemId, tuple[float, float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class ItemSet:
    """The items of one order, with their equivalence classes.

    Examples
    --------
    >>> s = ItemSet((Item("a", "box:0.1,0.1,0.1"), Item("b", "box:0.1,0.1,0.1")))
    >>> [i.id for i in s], len(s)
    (['a', 'b'], 2)
    """

    items: tuple[Item, ...]

    def __iter__(self) -> Iterator[Item]:
        """The items in file order (``for item in item_set``)."""
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

    @property
    def ids(self) -> tuple[ItemId, ...]:
        """The item ids in file order."""
        return tuple(i.id for i in self.items)

    @property
    def classes(self) -> dict[ItemId, str]:
        """Item id -> class name."""
        return {i.id: (i.class_name or i.source) for i in self.items}
