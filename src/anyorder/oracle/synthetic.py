"""An artificial offline planner for the scaling experiments (the paper's Fig. 14).

It always succeeds: the order is a linear extension of the requested
precedences with the fixed items first, and the CDG keeps each edge of that
order's maximally dependent CDG (every item after every earlier one) with
probability ``keep_probability``
(:func:`anyorder.encodings.instances.artificial_cdg`), transitively reduced.  There is no geometry, but poses are not
placeholders: the k-th item packed goes to the k-th free slot of a grid over
the container floor, so two plans agree on an item's pose exactly when they
put it in the same slot, as QOP matching needs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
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
