"""An Offline-Pack request, as every oracle receives it: checked once, and an order that honours it.

:func:`check_request` validates the items, the fixed poses, the precedences and
the buffer of a call to :meth:`~anyorder.oracle.base.Oracle.plan`;
:func:`linear_extension` is the order honouring the precedences with the fixed
items first, which the planners refine.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from anyorder.errors import InputError
from anyorder.model import CDG, Edge, Item, ItemId, Pose


def check_request(
    items: Sequence[Item], fixed: Mapping[ItemId, Pose] | None, precedences: Sequence[Edge], buffer: int = 0
) -> tuple[tuple[ItemId, ...], CDG]:
    """Validate an Offline-Pack request; return the item ids and the precedences as a DAG.

    Raises
    ------
    InputError
        On duplicate or unknown items, a cyclic precedence set, a negative buffer, or
        a precedence that puts a free item before an item already fixed in the box.

    Examples
    --------
    >>> ids, req = check_request([Item("a", "box:1,1,1"), Item("b", "box:1,1,1")], None, [("b", "a")])
    >>> ids, req.edges
    (('a', 'b'), (('b', 'a'),))
    """
    ids = tuple(it.id for it in items)
    if not ids:
        raise InputError("the item list is empty")
    try:
        required = CDG(ids, precedences)
    except InputError as exc:
        raise InputError(f"{exc} in the requested precedences") from None
    fixed = fixed or {}
    known = set(ids)
    for v in fixed:
        if v not in known:
            raise InputError(f"fixed item {v!r} is not among the items")
    for u, v in required.edges:
        if v in fixed and u not in fixed:
            raise InputError(f"precedence ({u!r}, {v!r}) puts free item {u!r} before fixed item {v!r}")
    if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
    return ids, required


def linear_extension(required: CDG, first: Sequence[ItemId], rank: Callable[[ItemId], Any]) -> list[ItemId]:
    """An order honouring ``required`` with the items of ``first`` at the front.

    The items of ``first`` come in their given order as far as ``required``
    allows; the rest are taken, among those whose predecessors are all placed,
    smallest ``rank`` first (any sort key: a number or a tuple).

    Examples
    --------
    >>> g = CDG(("a", "b", "c", "d"), [("c", "b")])
    >>> linear_extension(g, ["d"], {"a": 2, "b": 0, "c": 1, "d": 3}.__getitem__)
    ['d', 'c', 'b', 'a']
    """
    head = set(first)
    first_index = {v: i for i, v in enumerate(first)}
    waiting = {v: len(required.parents[v]) for v in required.items}
    ready: list[tuple[int, Any, int, ItemId]] = []
    position = {v: i for i, v in enumerate(required.items)}

    def push(v: ItemId) -> None:
        if v in head:
            heapq.heappush(ready, (0, first_index[v], position[v], v))
        else:
            heapq.heappush(ready, (1, rank(v), position[v], v))

    for v in required.items:
        if waiting[v] == 0:
            push(v)
    out: list[ItemId] = []
    while ready:
        v = heapq.heappop(ready)[3]
        out.append(v)
        for w in required.children[v]:
            waiting[w] -= 1
            if waiting[w] == 0:
                push(w)
    return out
