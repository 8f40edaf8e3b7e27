"""Compatibility of one arrival with one plan: with a k-item buffer, with identical items.

Two exact tests, shared by every engine of the buffered and class variants:

* :func:`buffer_compatible` runs the greedy pack-as-soon-as-possible policy of
  Sec. VIII (pack an arriving item whose predecessors are all packed, otherwise
  buffer it; after each packing, *clean* the buffer by packing every buffered item
  that became free, repeatedly).  The buffer after arrival ``t`` is exactly the
  set of arrived items with an ancestor not yet arrived, so the order is
  buffer-compatible iff that set never exceeds k (docs/design.md).
* :func:`class_compatible` asks whether some assignment of the arriving class
  string to items of those classes is a linear extension of the CDG (or, with a
  buffer, a buffer-compatible order).  The search runs over down-sets: the state
  after ``t`` arrivals is the set of arrived items, and equal states reached by
  different assignments are merged, which is the memoisation.

Items are handled as bits of Python integers; :class:`BitGraph` holds a CDG's
ancestor and descendant masks for the engines built on top of these tests.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

from anyorder.errors import InputError
from anyorder.model import CDG, ItemId, validate_classes


@dataclass(frozen=True)
class BitGraph:
    """A CDG as bitmasks over a fixed item numbering.

    Attributes
    ----------
    items : tuple of str
        Bit ``i`` stands for ``items[i]``.
    ancestors : tuple of int
        ``ancestors[i]``: mask of every item that must precede item ``i``.
    descendants : tuple of int
        ``descendants[i]``: mask of every item that must follow item ``i``.

    Examples
    --------
    >>> g = BitGraph.of(CDG(("a", "b", "c"), [("a", "b"), ("b", "c")]), ("a", "b", "c"))
    >>> g.ancestors, g.descendants
    ((0, 1, 3), (6, 4, 0))
    """

    items: tuple[ItemId, ...]
    ancestors: tuple[int, ...]
    descendants: tuple[int, ...]

    @staticmethod
    def of(cdg: CDG, items: Sequence[ItemId]) -> BitGraph:
        """Number ``cdg``'s items as in ``items`` (which must list exactly its items)."""
        index = {v: i for i, v in enumerate(items)}
        if len(index) != len(items) or set(index) != set(cdg.items):
            raise InputError("the CDG's items differ from the instance's items")
        anc = [0] * len(items)
        desc = [0] * len(items)
        for v, before in cdg.ancestors.items():
            j = index[v]
            for u in before:
                anc[j] |= 1 << index[u]
                desc[index[u]] |= 1 << j
        return BitGraph(tuple(items), tuple(anc), tuple(desc))

    def blocked(self, arrived: int) -> int:
        """Mask of the arrived items that still wait for an ancestor (the greedy buffer)."""
        out = 0
        rest = arrived
        while rest:
            low = rest & -rest
            i = low.bit_length() - 1
            if self.ancestors[i] & ~arrived:
                out |= low
            rest ^= low
        return out


@lru_cache(maxsize=1 << 16)
def bits(mask: int) -> tuple[int, ...]:
    """The set bit positions of ``mask``, lowest first (cached: the engines ask often).

    Examples
    --------
    >>> bits(0b1011)
    (0, 1, 3)
    """
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return tuple(out)


def _check_buffer(k: object) -> int:
    if isinstance(k, bool) or not isinstance(k, int):
        raise InputError(f"the buffer must be a non-negative integer, got {k!r}")
    if k < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {k}")
    return k


# --- k-item buffer -----------------------------------------------------------------


@dataclass(frozen=True)
class BufferCheck:
    """What the greedy buffer policy does with one arrival order and one plan.

    Attributes
    ----------
    compatible : bool
        True iff the buffer never holds more than k items.
    overflow_index : int or None
        When not compatible: the length t of the shortest prefix after which the
        buffer holds k + 1 items (the item ``order[t - 1]`` overflows it).
    overflow_item : str or None
        ``order[overflow_index - 1]``.
    packing_sequence : tuple of str
        The order in which the greedy policy packs items (up to the overflow).
    max_buffer : int
        The largest buffer occupancy seen (up to the overflow).
    """

    compatible: bool
    overflow_index: int | None
    overflow_item: ItemId | None
    packing_sequence: tuple[ItemId, ...]
    max_buffer: int


def buffer_compatible(order: Sequence[ItemId], cdg: CDG, k: int) -> BufferCheck:
    """Run the greedy buffer policy of Sec. VIII on an arrival order.

    An arriving item whose predecessors are all packed is packed, otherwise it
    goes to the buffer; each packing unblocks buffered items whose last missing
    predecessor it was, and those are packed in turn (cleaning the buffer).  Each
    item is packed once and each edge is looked at once, so the run is linear in
    the size of the CDG (within the O(n k) bound of the paper).

    Parameters
    ----------
    order : sequence of str
        An arrival order: a permutation of the CDG's items.
    cdg : CDG
        The plan's dependency graph.
    k : int
        The buffer capacity (0: no buffer, plain compatibility).

    Returns
    -------
    BufferCheck
        Compatibility, where the buffer overflows, and the packing sequence.

    Raises
    ------
    InputError
        If ``order`` is not a permutation of the CDG's items or ``k`` is not a
        non-negative integer.

    Examples
    --------
    >>> g = CDG(("v1", "v2", "v3"), [("v3", "v2"), ("v2", "v1")])
    >>> r = buffer_compatible(["v1", "v2", "v3"], g, 2)
    >>> r.compatible, r.packing_sequence, r.max_buffer
    (True, ('v3', 'v2', 'v1'), 2)
    >>> r = buffer_compatible(["v1", "v2", "v3"], g, 1)
    >>> r.compatible, r.overflow_index, r.overflow_item
    (False, 2, 'v2')
    """
    k = _check_buffer(k)
    order = tuple(order)
    if len(order) != len(cdg.items) or set(order) != set(cdg.items):
        raise InputError("the arrival order must be a permutation of the CDG's items")
    waiting = {v: len(cdg.parents[v]) for v in cdg.items}  # unpacked direct predecessors
    arrived: set[ItemId] = set()
    buffered: set[ItemId] = set()
    packed: list[ItemId] = []
    peak = 0

    def pack(v: ItemId) -> None:
        stack = [v]
        while stack:
            w = stack.pop()
            packed.append(w)
            for child in cdg.children[w]:
                waiting[child] -= 1
                if waiting[child] == 0 and child in buffered:
                    buffered.discard(child)
                    stack.append(child)

    for t, v in enumerate(order, start=1):
        arrived.add(v)
        if waiting[v] == 0:
            pack(v)
        else:
            buffered.add(v)
            if len(buffered) > k:
                return BufferCheck(False, t, v, tuple(packed), len(buffered))
            peak = max(peak, len(buffered))
    return BufferCheck(True, None, None, tuple(packed), peak)


# --- equivalence classes -----------------------------------------------------------


@dataclass(frozen=True)
class ClassCheck:
    """Whether a class string can be realised by a plan.

    Attributes
    ----------
    compatible : bool
        True iff some class-respecting assignment of the string to items is a
        linear extension of the CDG (with a buffer: a buffer-compatible order).
    order : tuple of str or None
        One such item order when compatible.
    failed_at : int or None
        When not compatible: the length of the shortest prefix of the string no
        assignment survives (every completion is then incompatible too).
    states : int
        How many distinct arrived-sets the search visited.
    """

    compatible: bool
    order: tuple[ItemId, ...] | None
    failed_at: int | None
    states: int


def class_compatible(
    class_string: Sequence[str],
    cdg: CDG,
    classes: Mapping[ItemId, str],
    *,
    buffer: int = 0,
) -> ClassCheck:
    """Decide whether a class string is compatible with a plan.

    The state after ``t`` arrivals is the set of arrived items; the ``t + 1``-th
    arrival, of class ``class_string[t]``, may be any unarrived item of that class
    that keeps the greedy buffer (the arrived items with an unarrived ancestor)
    within ``buffer`` items.  With ``buffer=0`` that means the arrived set stays a
    down-set, i.e. the item is a root of what is left.  Equal states are merged,
    so the work is bounded by the number of reachable down-sets, not by the
    number of assignments (the problem is NP-complete in general).

    Parameters
    ----------
    class_string : sequence of str
        One class name per arrival; its multiset must equal the items' classes.
    cdg : CDG
        The plan's dependency graph.
    classes : dict of str to str
        Item id -> class name, for every item of the CDG.
    buffer : int
        The buffer capacity k.

    Returns
    -------
    ClassCheck

    Raises
    ------
    InputError
        On a class map that does not name exactly the CDG's items, a string whose
        class counts differ from the items', or a bad buffer.

    Examples
    --------
    >>> g = CDG(("m1", "m2", "box"), [("m1", "box")])
    >>> cls = {"m1": "mug", "m2": "mug", "box": "box"}
    >>> class_compatible(["mug", "box", "mug"], g, cls).order
    ('m1', 'box', 'm2')
    >>> class_compatible(["box", "mug", "mug"], g, cls).failed_at
    1
    >>> class_compatible(["box", "mug", "mug"], g, cls, buffer=1).compatible
    True
    """
    k = _check_buffer(buffer)
    items = cdg.items
    cls = validate_classes(items, classes)
    string = tuple(class_string)
    if sorted(string) != sorted(cls[v] for v in items):
        raise InputError("the class string's class counts differ from the items' classes")
    graph = BitGraph.of(cdg, items)
    of_class: dict[str, int] = {}
    for i, v in enumerate(items):
        of_class[cls[v]] = of_class.get(cls[v], 0) | (1 << i)
    # parent[t][state] = (previous state, item bit) for the order reconstruction
    layers: list[dict[int, tuple[int, int]]] = [{0: (0, -1)}]
    seen = 1
    for t, c in enumerate(string):
        nxt: dict[int, tuple[int, int]] = {}
        for arrived in layers[-1]:
            for i in bits(of_class[c] & ~arrived):
                after = arrived | (1 << i)
                if after in nxt:
                    continue
                if k == 0:
                    ok = not graph.ancestors[i] & ~arrived
                else:
                    ok = bin(graph.blocked(after)).count("1") <= k
                if ok:
                    nxt[after] = (arrived, i)
        if not nxt:
            return ClassCheck(False, None, t + 1, seen)
        seen += len(nxt)
        layers.append(nxt)
    state = next(iter(layers[-1]))
    picked: list[int] = []
    for layer in reversed(layers[1:]):
        state, i = layer[state]
        picked.append(i)
    return ClassCheck(True, tuple(items[i] for i in reversed(picked)), None, seen)


def class_string_of(order: Sequence[ItemId], classes: Mapping[ItemId, str]) -> tuple[str, ...]:
    """The class sequence of an item order.

    Examples
    --------
    >>> class_string_of(["b", "a"], {"a": "mug", "b": "box"})
    ('box', 'mug')
    """
    return tuple(classes[v] for v in order)


def realise_class_string(
    class_string: Sequence[str], items: Sequence[ItemId], classes: Mapping[ItemId, str]
) -> tuple[ItemId, ...]:
    """One item order with the given class sequence: each class's items in listed order.

    Examples
    --------
    >>> realise_class_string(["mug", "box", "mug"], ["m1", "m2", "b"], {"m1": "mug", "m2": "mug", "b": "box"})
    ('m1', 'b', 'm2')
    """
    queues: dict[str, list[ItemId]] = {}
    for v in reversed(items):
        queues.setdefault(classes[v], []).append(v)
    try:
        return tuple(queues[c].pop() for c in class_string)
    except (KeyError, IndexError):
        raise InputError("the class string's class counts differ from the items' classes") from None
