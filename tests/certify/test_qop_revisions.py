"""QOP with placement revisions: a placement whose subtree fails is revised before a refutation.

The planner here is a small one with a real geometric rule, rectangles on a skyline: items are
rectangles (``width`` x ``height`` grid units) in a vertical slice of ``columns`` x ``rows`` units.
Each one is lowered onto the skyline and must rest flat on it (the columns under it all at one
height: full support) and stay under the lid.  It goes to the prior plan's position when that is
free, else bottom-left (lowest, then leftmost).  Items are packed in an order that honours the
precedences, the fixed items first at their poses; among the items free to go, those named in the
precedences first, then the prior plan's order, then the widest; an item that fits nowhere is
deferred to the next free one, and when none fits the request is refused.  The CDG: an item depends
on every item it rests on.
"""

from __future__ import annotations


from collections.abc import Mapping, Sequence

from anyorder.model import CDG, Container, Edge, Item, ItemId, Plan, Pose
from anyorder.oracle.base import PlanFailure

UNIT = 0.1


def pose_at(x: int, z: int) -> Pose:
    """The pose of a rectangle whose lower left corner is at grid (x, z)."""
    return Pose(Pose.identity().rotation, (x * UNIT, 0.0, z * UNIT))


def grid_of(pose: Pose) -> tuple[int, int]:
    return round(pose.translation[0] / UNIT), round(pose.translation[2] / UNIT)


class SkylineOracle:
    """Offline-Pack over rectangles on a skyline (see the module docstring)."""

    def __init__(self, sizes: Mapping[ItemId, tuple[int, int]], columns: int, rows: int) -> None:
        self.sizes = dict(sizes)
        self.columns = columns
        self.rows = rows
        self.calls = 0

    def items(self) -> list[Item]:
        return [Item(v, f"box:{w * UNIT:g},{UNIT:g},{h * UNIT:g}") for v, (w, h) in self.sizes.items()]

    def container(self) -> Container:
        return Container("slice", self.columns * UNIT, UNIT, self.rows * UNIT)

    def _rest(self, sky: list[int], x: int, w: int, h: int) -> int | None:
        """The height at which a w x h rectangle at column x rests, or None if it cannot."""
        if x < 0 or x + w > self.columns:
            return None
        under = sky[x: x + w]
        if len(set(under)) != 1 or under[0] + h > self.rows:
            return None
        return under[0]

    def plan(self, items: Sequence[Item], container: Container, *, fixed: Mapping[ItemId, Pose] | None = None,
             prior: Plan | None = None, precedences: Sequence[Edge] = (), buffer: int = 0) -> Plan | PlanFailure:
        self.calls += 1
        if buffer:
            raise ValueError("the skyline planner packs without a buffer")
        ids = [i.id for i in items]
        fixed = dict(fixed or {})
        sky = [0] * self.columns
        at: dict[ItemId, tuple[int, int]] = {}
        order: list[ItemId] = []

        def put(v: ItemId, x: int, z: int) -> None:
            w, h = self.sizes[v]
            at[v] = (x, z)
            order.append(v)
            for c in range(x, x + w):
                sky[c] = z + h

        parents: dict[ItemId, set[ItemId]] = {v: set() for v in ids}
        for u, v in precedences:
            parents[v].add(u)
        # fixed items: in an order that honours the precedences among them
        pending = [v for v in ids if v in fixed]
        while pending:
            v = next(v for v in pending if parents[v] & set(pending) == set())
            x, z = grid_of(fixed[v])
            w, h = self.sizes[v]
            if self._rest(sky, x, w, h) != z:
                return PlanFailure(f"fixed item {v} does not rest at its pose", v)
            put(v, x, z)
            pending.remove(v)
        named = {v for e in precedences for v in e}
        prior_rank = {v: k for k, v in enumerate(prior.order)} if prior is not None else {}
        prior_at = {v: grid_of(p) for v, p in prior.poses.items()} if prior is not None else {}
        while len(order) < len(ids):
            ready = [v for v in ids if v not in at and parents[v] <= set(at)]
            ready.sort(key=lambda v: (v not in named, prior_rank.get(v, len(ids)), -self.sizes[v][0], v))
            for v in ready:
                w, h = self.sizes[v]
                spot = None
                if v in prior_at and self._rest(sky, prior_at[v][0], w, h) == prior_at[v][1]:
                    spot = prior_at[v]
                else:
                    fits = [(z, x) for x in range(self.columns) if (z := self._rest(sky, x, w, h)) is not None]
                    if fits:
                        z, x = min(fits)
                        spot = (x, z)
                if spot is not None:
                    put(v, *spot)
                    break
            else:
                return PlanFailure(f"item {ready[0]} does not fit" if ready else "the precedences form a cycle",
                                   ready[0] if ready else None)
        edges = []
        for v in ids:
            xv, zv = at[v]
            wv, _ = self.sizes[v]
            for u in ids:
                xu, zu = at[u]
                wu, hu = self.sizes[u]
                if zu + hu == zv and xu < xv + wv and xv < xu + wu:
                    edges.append((u, v))
        return Plan(tuple(order), {v: pose_at(*at[v]) for v in ids}, CDG(ids, edges))


# --- the tests ------------------------------------------------------------------------------------------------

import itertools  # noqa: E402

import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from anyorder.certify.export import plan_to_json  # noqa: E402
from anyorder.certify.qop import QopResult, certify_qop  # noqa: E402
from anyorder.deadline import check_planning_deadline  # noqa: E402
from anyorder.errors import TimeLimitReached  # noqa: E402
from anyorder.options import CertifyOptions  # noqa: E402
from anyorder.policy import Packer  # noqa: E402
from anyorder.proofs.policy_check import check_policy_tree  # noqa: E402

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)

# Fig. 5 on a skyline: a 3 x 3 slice, two 1 x 2 posts and a 2 x 1 slab.  The first plan found for
# "i0 first" stands i1 in the middle column; the greedy tree takes that pose for i1 when i1 arrives
# first, and then the slab fits nowhere (no two level columns).  Standing i1 in a corner works.
FIG5 = {"i0": (1, 2), "i1": (1, 2), "i2": (2, 1)}


def _tree_reasons(result: QopResult, ids: Sequence[ItemId], classes=None) -> list[str]:
    """The certificate checker's own walk of the policy tree (anyorder.proofs.policy_check)."""
    plans = [plan_to_json(p) for p in result.plans]
    return check_policy_tree(list(ids), plans, [p.cdg for p in result.plans], result.root.to_json(),
                             buffer=result.buffer, classes=classes)[0]


def _replays(result: QopResult, oracle: SkylineOracle, classes=None) -> None:
    """Every arrival order walked through the tree packs every item, each one resting flat on the skyline."""
    ids = list(oracle.sizes)
    for arrivals in set(itertools.permutations(ids)):
        packer = Packer(result.root, result.plans, ids, buffer=result.buffer, classes=classes)
        sky = [0] * oracle.columns
        held: set[ItemId] = set()
        placed: list[ItemId] = []
        for v in arrivals:
            for action in packer.arrive(v):
                if action.kind == "hold":
                    held.add(action.item)
                    continue
                held.discard(action.item)
                w, h = oracle.sizes[action.item]
                x, z = grid_of(action.pose)
                assert oracle._rest(sky, x, w, h) == z, (arrivals, action.item, (x, z), sky)
                sky[x: x + w] = [z + h] * w
                placed.append(action.item)
            assert len(held) <= result.buffer
        assert sorted(placed) == sorted(ids), arrivals


def test_the_greedy_tree_refutes_what_revising_a_placement_certifies():
    greedy_oracle = SkylineOracle(FIG5, 3, 3)
    greedy = certify_qop(greedy_oracle.items(), greedy_oracle.container(), greedy_oracle, UNCAPPED, revisions=0)
    assert not greedy.certified
    assert greedy.failed_prefix == ("i1", "i2") and greedy.failure.reason == "item i2 does not fit"

    oracle = SkylineOracle(FIG5, 3, 3)
    result = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED)
    assert result.certified
    assert result.stats["revisions"] == 1 and result.stats["revision_plans"] == 1
    assert result.stats["discarded_nodes"] > 0
    # i1 arriving first now stands in a corner, where the slab still finds two level columns
    assert grid_of(result.root.children["i1"].packed[0][1]) == (0, 0)
    assert _tree_reasons(result, list(FIG5)) == []
    _replays(result, oracle)
    # the node count is that of the tree as it stands (the discarded subtree is not counted)
    assert result.stats["nodes"] == sum(1 for _ in result.root.walk())


# Cases found by enumerating small slices, each refuted by the greedy tree: (columns, rows, sizes, buffer, classes).
_SLABS = {"i0": (1, 1), "i1": (1, 1), "i2": (2, 1), "i3": (2, 1), "i4": (2, 1)}
REFUTED_BY_THE_GREEDY_TREE = [
    (4, 2, _SLABS, 1, False),  # a 1-item buffer
    (4, 2, _SLABS, 1, True),  # ... with classes: two cubes, three slabs
    (5, 2, {"i0": (1, 1), "i1": (1, 1), "i2": (3, 1), "i3": (2, 1)}, 0, True),
    (4, 3, {"i0": (1, 2), "i1": (3, 1), "i2": (3, 2), "i3": (1, 1)}, 0, False),  # revised to another state's pose
]


@pytest.mark.parametrize("columns, rows, sizes, k, with_classes", REFUTED_BY_THE_GREEDY_TREE)
def test_buffered_and_class_trees_are_revised_too(columns, rows, sizes, k, with_classes):
    classes = {v: f"{w}x{h}" for v, (w, h) in sizes.items()} if with_classes else None
    oracle = SkylineOracle(sizes, columns, rows)
    options = UNCAPPED.replace(buffer=k)
    greedy = certify_qop(oracle.items(), oracle.container(), oracle, options, classes=classes, revisions=0)
    assert not greedy.certified and "does not fit" in greedy.failure.reason
    result = certify_qop(oracle.items(), oracle.container(), oracle, options, classes=classes)
    assert result.certified and result.stats["revisions"] >= 1
    assert _tree_reasons(result, list(sizes), classes) == []
    _replays(result, oracle, classes)


def test_a_revision_can_take_another_plan_states_pose():
    columns, rows, sizes, _, _ = REFUTED_BY_THE_GREEDY_TREE[3]
    oracle = SkylineOracle(sizes, columns, rows)
    result = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED)
    # the plan asked for the failing arrivals was refused; a pose of an earlier plan did it
    assert result.certified and result.stats["revision_plans"] == 0 and result.stats["revision_failures"] == 1
    assert result.stats["revisions"] == 1


def test_a_refutation_after_revisions_says_what_was_tried():
    # A 3 x 3 slice, a cube, a 2 x 1 slab and a 3 x 1 slab: once the cube stands anywhere on the floor,
    # the long slab finds no three level columns, so "cube, long slab" defeats every pose of the cube.
    sizes = {"cube": (1, 1), "slab": (2, 1), "long": (3, 1)}
    oracle = SkylineOracle(sizes, 3, 3)
    assert not isinstance(oracle.plan(oracle.items(), oracle.container()), PlanFailure)
    result = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED)
    assert not result.certified and result.failed_prefix == ("cube", "long")
    assert result.stats["revisions"] == 1 and result.stats["revision_failures"] == 1
    assert result.failure.reason.startswith("item long does not fit (1 revision of a placement tried")
    assert "1 found no other placement (1 planner call for a failing sequence refused); each failed" in \
        result.failure.reason
    greedy = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED, revisions=0)
    assert greedy.failure.reason == "item long does not fit" and greedy.failed_prefix == ("cube", "long")


class _SlowRevisions(SkylineOracle):
    """A planner that works until the caller's deadline whenever it is asked to pack a failing sequence."""

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        chain = {u for u, _ in precedences}  # the items of the required prefix (all but the last have a successor)
        if len(chain) > len(fixed or {}) + 1:  # more than "the fixed items, then the next one"
            while True:
                check_planning_deadline()
        return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)


def test_a_revision_stops_at_the_time_limit_and_is_no_refutation():
    oracle = _SlowRevisions(FIG5, 3, 3)
    with pytest.raises(TimeLimitReached) as caught:
        certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED.replace(time_limit=0.3))
    assert caught.value.stats["revisions"] == 1  # it was the revision's planner call that ran out


def skyline_cases(max_items: int = 4) -> dict:
    """Hypothesis strategies of a skyline case: item shapes (width, height), box columns and rows, buffer, classes."""
    shape = st.tuples(st.integers(1, 3), st.integers(1, 2))
    return dict(shapes=st.lists(shape, min_size=3, max_size=max_items), columns=st.integers(2, 5),
                rows=st.integers(2, 3), k=st.sampled_from([0, 1]), with_classes=st.booleans())


def skyline_items(shapes, columns: int, rows: int, with_classes: bool):
    """The sizes and classes (one per shape, or None) of a drawn case; None if an item is wider than the box or
    the items' area exceeds it."""
    sizes = {f"i{j}": s for j, s in enumerate(shapes)}
    if any(w > columns for w, _ in shapes) or sum(w * h for w, h in shapes) > columns * rows:
        return None
    return sizes, ({v: f"{w}x{h}" for v, (w, h) in sizes.items()} if with_classes else None)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**skyline_cases())
def test_revisions_keep_every_greedy_success_and_certify_only_valid_trees(shapes, columns, rows, k, with_classes):
    case = skyline_items(shapes, columns, rows, with_classes)
    if case is None:
        return
    sizes, classes = case
    options = UNCAPPED.replace(buffer=k)
    base = SkylineOracle(sizes, columns, rows)
    if isinstance(base.plan(base.items(), base.container()), PlanFailure):
        return
    greedy = certify_qop(base.items(), base.container(), base, options, classes=classes, revisions=0)
    oracle = SkylineOracle(sizes, columns, rows)
    result = certify_qop(oracle.items(), oracle.container(), oracle, options, classes=classes,
                         revisions=4, revisions_per_node=2)
    assert result.stats["revisions"] <= 4
    if greedy.certified:
        # the greedy path never failed: nothing was revised and the tree is the greedy one
        assert result.certified and result.stats["revisions"] == 0
        assert result.root.to_json() == greedy.root.to_json()
        assert [p.poses for p in result.plans] == [p.poses for p in greedy.plans]
    if result.certified:
        assert _tree_reasons(result, list(sizes), classes) == []
        _replays(result, oracle, classes)
    elif result.stats["revisions"]:
        assert "revision" in result.failure.reason
