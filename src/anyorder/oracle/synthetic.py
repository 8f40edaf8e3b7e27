"""An artificial offline planner for the scaling experiments (the paper's Fig. 14).

It always succeeds: the order is a linear extension of the requested
precedences with the fixed items first, and the CDG keeps each edge of that
order's maximally dependent CDG (every item after every earlier one) with
probability ``keep_probability``
(:func:`anyorder.encodings.instances.artificial_cdg`), transitively reduced.  There is no geometry, but poses are not
placeholders: the k-th item packed goes to the k-th free slot of a grid over
the container floor, so two plans agree on an item's pose exactly when they
put it in the same slot, as QOP matching needs.

A request without fixed items or a prior plan (every round of NDOP-Solve) is
answered on item indices and bitmasks (:func:`plain_plan`): the same draws from
the generator in the same order, the same order, CDG and poses as the general
path, which builds and validates a CDG of the request, a heap-ordered linear
extension and a CDG of the drawn pairs before reducing it.  Its CDG is built
reduced and sorted, so it is not validated again, its edges are shared tuples
(one per ordered pair of items) and its poses a view of the shared grid
(:class:`SlotPoses`): a run of millions of plans holds a few hundred bytes per plan.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from anyorder.encodings.instances import artificial_cdg
from anyorder.errors import InputError
from anyorder.model import CDG, Container, Edge, Item, ItemId, Plan, Pose
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.request import check_request, linear_extension


@lru_cache(maxsize=64)
def grid_slots(container: Container, count: int) -> tuple[Pose, ...]:
    """``count`` distinct poses on a regular grid over the container floor.

    Cached: every plan of a run shares the same pose objects (a run of
    hundreds of thousands of plans holds one grid).

    Examples
    --------
    >>> [p.translation for p in grid_slots(Container("c", 0.2, 0.1, 0.1), 2)]
    [(0.05, 0.05, 0.0), (0.15, 0.05, 0.0)]
    """
    columns = max(math.ceil(math.sqrt(count * container.length / container.width)), 1)
    rows = max(math.ceil(count / columns), 1)
    step_x, step_y = container.length / columns, container.width / rows
    out = []
    for k in range(count):
        r, c = divmod(k, columns)
        out.append(Pose(Pose.identity().rotation, (round((c + 0.5) * step_x, 12), round((r + 0.5) * step_y, 12), 0.0)))
    return tuple(out)


class SlotPoses(Mapping[ItemId, Pose]):
    """The poses of a plan that put its k-th item in the k-th grid slot: a read-only mapping in packing order.

    Holds the order and the shared slot tuple only (a dict would hold a
    table per plan); equal to the dict with the same entries.

    Examples
    --------
    >>> slots = grid_slots(Container("c", 0.2, 0.1, 0.1), 4)  # more slots than items: the first ones are used
    >>> poses = SlotPoses(("b", "a"), slots)
    >>> poses["a"] == slots[1], list(poses), poses == {"b": slots[0], "a": slots[1]}
    (True, ['b', 'a'], True)
    """

    __slots__ = ("order", "slots")

    def __init__(self, order: tuple[ItemId, ...], slots: tuple[Pose, ...]) -> None:
        self.order = order
        self.slots = slots

    def __getitem__(self, item: ItemId) -> Pose:
        try:
            return self.slots[self.order.index(item)]
        except ValueError:
            raise KeyError(item) from None

    def __iter__(self) -> Iterator[ItemId]:
        return iter(self.order)

    def __len__(self) -> int:
        return len(self.order)

    def __contains__(self, item: object) -> bool:
        return item in self.order

    def __repr__(self) -> str:
        return repr(dict(self))

    def __reduce__(self) -> tuple[Any, ...]:
        return SlotPoses, (self.order, self.slots)


class _Shape:
    """What :func:`plain_plan` reuses between calls on the same item ids: their index and one tuple per pair."""

    __slots__ = ("ids", "index", "edge")

    def __init__(self, ids: tuple[ItemId, ...]) -> None:
        self.ids = ids
        self.index = {v: i for i, v in enumerate(ids)}
        self.edge = tuple((u, v) for u in ids for v in ids)  # pair (i, j) at i * n + j


def plain_plan(
    oracle: SyntheticOracle, items: Sequence[Item], container: Container, precedences: Sequence[Edge], buffer: int
) -> Plan | None:
    """The synthetic plan for a request without fixed items or prior plan; None where the general path must answer.

    None (before any draw) for anything the general path would reject or treat
    specially: no items or more than 62 (the masks are 64-bit integers), a
    duplicate id, a malformed, unknown or self-loop edge, a cycle, a bad buffer,
    precedences that are no list or tuple, a generator that is no numpy
    ``Generator``.  Otherwise the same plan as the general path, from the same
    draws (the tie-breaking permutation, then one uniform per pair of
    positions), computed on item indices and bitmasks
    (:mod:`anyorder.oracle.synthetic_kernel`).

    Parameters
    ----------
    oracle : SyntheticOracle
        Supplies the keep probability and the generator (advanced only when a plan is returned).
    items, container, precedences, buffer
        As for :meth:`SyntheticOracle.plan`.

    Returns
    -------
    Plan or None
        Its poses a :class:`SlotPoses`, its CDG's edges the oracle's shared pair tuples.

    Examples
    --------
    >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "abc"]
    >>> plan = plain_plan(SyntheticOracle(1.0, seed=0), items, Container("c", 1, 1, 1), [("c", "a")], 0)
    >>> plan.order.index("c") < plan.order.index("a"), len(plan.cdg.edges)  # p = 1: the chain of the order
    (True, 2)
    >>> plain_plan(SyntheticOracle(), items, Container("c", 1, 1, 1), [("a", "a")], 0) is None
    True
    """
    from anyorder.oracle import synthetic_kernel as kernel  # numba is loaded by the first such plan

    rng = oracle.rng
    if (type(buffer) is not int or buffer < 0 or not isinstance(precedences, (list, tuple))
            or not isinstance(rng, np.random.Generator)):
        return None
    ids = tuple(it.id for it in items)
    n = len(ids)
    shape = oracle._shape
    if shape is None or shape.ids != ids:
        shape = _Shape(ids)
        if len(shape.index) != n or not 0 < n <= 62:
            return None
        oracle._shape = shape
    index = shape.index
    pred = [0] * n
    try:
        for u, v in precedences:
            i, j = index[u], index[v]
            if i == j:
                return None
            pred[j] |= 1 << i
    except (KeyError, TypeError, ValueError):  # unknown, unhashable, not a pair: the general path says which
        return None
    pred_array = np.array(pred, dtype=np.int64)
    if not kernel.acyclic(pred_array, n):
        return None
    tie = np.arange(n)
    rng.shuffle(tie)  # what the general path's ``rng.permutation(n)`` does: the same draws
    coins = rng.random(n * (n - 1) // 2)  # then one per pair of positions, as artificial_cdg
    pos = np.empty(n, dtype=np.int64)
    codes = np.empty(max(coins.shape[0], 1), dtype=np.int64)
    count = kernel.extension_and_cdg(pred_array, n, tie, coins, oracle.keep_probability, pos, codes)
    order = tuple([ids[i] for i in pos.tolist()])
    edge = shape.edge
    edges = tuple([edge[k] for k in codes[:count].tolist()])
    # forward along ``order``, reduced and sorted by position: what the constructor would make
    return Plan(order, SlotPoses(order, grid_slots(container, 2 * n)), CDG.unchecked(order, edges))


class ChainPlans:
    """The synthetic oracle's plans for chain requests, kept as index arrays (the compact NDOP rounds).

    A chain request (the consecutive pairs of an order of every item, which
    the plain ``sat`` session asks once its witness is the order itself) has
    one linear extension, the order; :func:`plain_plan` draws the tie-breaking
    permutation and the pair coins all the same.  :meth:`draw` makes the same
    draws from the same generator and the same reduced CDG, on item indices:
    the order is a row of an array, the edges are codes ``u * n + v`` in
    another, and :meth:`plans` turns rows into the :class:`Plan` objects
    :func:`plain_plan` would have returned.  Built by :meth:`open` only where
    :func:`plain_plan` would answer such requests.

    Examples
    --------
    >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "abc"]
    >>> box = Container("c", 1, 1, 1)
    >>> route = ChainPlans.open(SyntheticOracle(1.0, seed=0), items, box)
    >>> orders, edges = np.array([[2, 0, 1]], dtype=np.uint8), np.zeros(3, dtype=np.uint8)
    >>> count = route.draw(orders, 0, edges, 0)
    >>> plan = route.plans(orders, np.array([count], dtype=np.uint8), edges)[0]
    >>> plan == plain_plan(SyntheticOracle(1.0, seed=0), items, box, [("c", "a"), ("a", "b")], 0)
    True
    >>> route.pred.tolist()  # c before a before b, as masks of direct predecessors
    [4, 1, 0]
    """

    def __init__(self, oracle: SyntheticOracle, shape: _Shape, container: Container) -> None:
        n = len(shape.ids)
        self.oracle = oracle
        self.shape = shape
        self.n = n
        self.slots = grid_slots(container, 2 * n)
        self.pred = np.zeros(n, dtype=np.int64)  # the last drawn CDG: bitmask of each item's direct predecessors
        self._rng = oracle.rng
        self._tie = np.arange(n)  # shuffled as plain_plan shuffles its own: the draws depend on the length only
        self._coins = np.empty(n * (n - 1) // 2)

    @classmethod
    def open(cls, oracle: SyntheticOracle, items: Sequence[Item], container: Container) -> ChainPlans | None:
        """The route for these items, or None where :func:`plain_plan` would not answer their chain requests.

        Only a :class:`SyntheticOracle` whose :meth:`~SyntheticOracle.plan` is
        not overridden, with a numpy ``Generator``, 2 to 62 distinct item ids.
        """
        if not isinstance(oracle, SyntheticOracle) or type(oracle).plan is not SyntheticOracle.plan:
            return None
        if not isinstance(oracle.rng, np.random.Generator):
            return None
        ids = tuple(it.id for it in items)
        shape = oracle._shape
        if shape is None or shape.ids != ids:
            shape = _Shape(ids)
        if len(shape.index) != len(ids) or not 2 <= len(ids) <= 62:
            return None
        oracle._shape = shape  # what plain_plan keeps: the plans of both routes share the pair tuples
        return cls(oracle, shape, container)

    def draw(self, orders: np.ndarray, k: int, edges: np.ndarray, offset: int) -> int:
        """Plan the chain of the order ``orders[k]`` (item indices): its CDG's codes to ``edges[offset:]``, its masks to :attr:`pred`.

        Counts in the oracle's :attr:`~SyntheticOracle.calls` and advances its
        generator exactly as :meth:`SyntheticOracle.plan` does for that
        request; returns the edge count.
        """
        from anyorder.oracle import synthetic_kernel as kernel

        oracle = self.oracle
        oracle.calls += 1
        rng = self._rng
        rng.shuffle(self._tie)
        rng.random(out=self._coins)
        return int(kernel.chain_cdg(orders, k, self.n, self._coins, oracle.keep_probability, self.pred, edges,
                                    offset))

    def plans(self, orders: np.ndarray, counts: np.ndarray, edges: np.ndarray) -> list[Plan]:
        """The plans of rows ``orders[k]`` with ``counts[k]`` edge codes each, stored one after another in ``edges``.

        Each is the :class:`Plan` :func:`plain_plan` builds (its order shared by
        its poses and its CDG, its edges the shared pair tuples).
        """
        ids, edge, slots = self.shape.ids, self.shape.edge, self.slots
        out: list[Plan] = []
        unchecked = CDG.unchecked
        ends = np.cumsum(counts, dtype=np.int64)
        step = 1 << 15  # rows turned into Python lists at a time
        for lo in range(0, orders.shape[0], step):
            hi = min(lo + step, orders.shape[0])
            first = int(ends[lo - 1]) if lo else 0
            codes = edges[first:int(ends[hi - 1]) if hi else 0].tolist()
            at = 0
            for row, count in zip(orders[lo:hi].tolist(), counts[lo:hi].tolist()):
                order = tuple([ids[i] for i in row])
                cdg = unchecked(order, tuple([edge[c] for c in codes[at:at + count]]))
                at += count
                out.append(Plan(order, SlotPoses(order, slots), cdg))
        return out


class SyntheticOracle:
    """Offline-Pack without geometry: valid plans whose CDGs are random subsets of a chain.

    Parameters
    ----------
    keep_probability : float
        Each edge of the maximally dependent CDG survives with this probability
        (1: one compatible order per plan, the worst case; 0: no dependencies).
    seed : int or None
        Seeds the edge draws and the order of unconstrained free items.

    Attributes
    ----------
    calls : int
        How many plans were requested.

    Examples
    --------
    >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "abc"]
    >>> oracle = SyntheticOracle(keep_probability=1.0, seed=0)
    >>> plan = oracle.plan(items, Container("c", 0.3, 0.3, 0.3), precedences=[("c", "b"), ("b", "a")])
    >>> plan.order, plan.cdg.edges
    (('c', 'b', 'a'), (('c', 'b'), ('b', 'a')))
    """

    name = "synthetic"  # recorded in a certificate's informational solver block

    def __init__(self, keep_probability: float = 0.5, seed: int | None = None) -> None:
        if not 0.0 <= keep_probability <= 1.0:
            raise InputError(f"keep_probability must lie in [0, 1], got {keep_probability!r}")
        self.keep_probability = float(keep_probability)
        self.rng = np.random.default_rng(seed)
        self.calls = 0
        self._shape: _Shape | None = None

    def plan(
        self,
        items: Sequence[Item],
        container: Container,
        *,
        fixed: Mapping[ItemId, Pose] | None = None,
        prior: Plan | None = None,
        precedences: Sequence[Edge] = (),
        buffer: int = 0,
    ) -> Plan | PlanFailure:
        """A plan whose order extends ``precedences`` (fixed items first).

        Free items keep their pose in ``prior`` when it has one not taken by
        another item, and follow ``prior``'s order where the precedences leave a
        choice; the others take the free grid slots in packing order.  The plan
        is buffer-free, so it serves any ``buffer``.
        """
        self.calls += 1
        if not fixed and prior is None:
            plan = plain_plan(self, items, container, precedences, buffer)
            if plan is not None:
                return plan
        return self.general_plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)

    def general_plan(
        self,
        items: Sequence[Item],
        container: Container,
        *,
        fixed: Mapping[ItemId, Pose] | None = None,
        prior: Plan | None = None,
        precedences: Sequence[Edge] = (),
        buffer: int = 0,
    ) -> Plan:
        """:meth:`plan` by the general path alone: a CDG of the request, its linear extension, a CDG of the draws.

        :meth:`plan` answers a request without fixed items or prior plan by
        :func:`plain_plan` instead, with the same draws and the same plan; this
        is the path it falls back to, and the reference the tests compare it with.
        It does not count in :attr:`calls`.

        Examples
        --------
        >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "abc"]
        >>> a = SyntheticOracle(0.5, seed=4).plan(items, Container("c", 1, 1, 1), precedences=[("b", "a")])
        >>> b = SyntheticOracle(0.5, seed=4).general_plan(items, Container("c", 1, 1, 1), precedences=[("b", "a")])
        >>> a == b
        True
        """
        fixed = dict(fixed or {})
        ids, required = check_request(items, fixed, precedences, buffer)
        prior_rank: dict[ItemId, float] = {}
        if prior is not None:
            prior_rank = {v: float(i) for i, v in enumerate(prior.order)}
        tie_break = dict(zip(ids, self.rng.permutation(len(ids)).tolist()))

        def rank(v: ItemId) -> float:
            return prior_rank.get(v, len(ids)) * (len(ids) + 1) + tie_break[v]

        order = linear_extension(required, [v for v in ids if v in fixed], rank)
        poses: dict[ItemId, Pose] = dict(fixed)
        taken = set(poses.values())
        if prior is not None:
            for v in order:
                pose = prior.poses.get(v)
                if v not in poses and pose is not None and pose not in taken:
                    poses[v] = pose
                    taken.add(pose)
        slots = iter(p for p in grid_slots(container, 2 * len(ids)) if p not in taken)
        for v in order:
            if v not in poses:
                poses[v] = next(slots)
        cdg = artificial_cdg(order, self.keep_probability, self.rng, reduced=True)
        return Plan(tuple(order), {v: poses[v] for v in order}, cdg)
