"""The artificial oracle: valid orders, CDGs inside the full chain, seeded, prior-respecting."""

from __future__ import annotations

import pickle
from itertools import combinations, permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.model import CDG, Container, Item, Pose, full_cdg
from anyorder.oracle.base import Oracle
from anyorder.oracle.request import check_request, linear_extension
from anyorder.oracle.synthetic import SlotPoses, SyntheticOracle, grid_slots, plain_plan

BOX = Container("box", 0.4, 0.3, 0.2)


def _items(n: int) -> list[Item]:
    return [Item(f"i{k}", "box:0.05,0.05,0.05") for k in range(n)]


@st.composite
def _requests(draw):
    n = draw(st.integers(1, 6))
    ids = [f"i{k}" for k in range(n)]
    # precedences drawn along a hidden order, so they are acyclic
    hidden = draw(st.permutations(ids))
    pairs = [(hidden[a], hidden[b]) for a, b in combinations(range(n), 2)]
    chosen = draw(st.lists(st.sampled_from(pairs), max_size=6)) if pairs else []
    n_fixed = draw(st.integers(0, n))
    fixed_ids = hidden[:n_fixed]
    fixed = {v: Pose(Pose.identity().rotation, (0.01 * k, 0.0, 0.0)) for k, v in enumerate(fixed_ids)}
    p = draw(st.sampled_from([0.0, 0.3, 0.5, 1.0]))
    seed = draw(st.integers(0, 10_000))
    return n, chosen, fixed, p, seed


def test_it_is_an_oracle():
    assert isinstance(SyntheticOracle(), Oracle)


@settings(max_examples=150, deadline=None)
@given(_requests())
def test_plan_extends_precedences_fixed_first_cdg_subset_of_full(request):
    n, precedences, fixed, p, seed = request
    plan = SyntheticOracle(keep_probability=p, seed=seed).plan(_items(n), BOX, fixed=fixed, precedences=precedences)
    assert sorted(plan.order) == sorted(f"i{k}" for k in range(n))
    pos = {v: i for i, v in enumerate(plan.order)}
    assert all(pos[u] < pos[v] for u, v in precedences)
    assert set(plan.order[: len(fixed)]) == set(fixed)
    full = full_cdg(plan.order).transitive_closure_edges()
    assert plan.cdg.transitive_closure_edges() <= full
    assert plan.cdg.is_compatible(plan.order)
    for v, pose in fixed.items():
        assert plan.poses[v] == pose
    assert len(set(plan.poses.values())) == n


def test_keep_probability_one_gives_the_full_chain():
    plan = SyntheticOracle(keep_probability=1.0, seed=3).plan(_items(5), BOX)
    assert plan.cdg.transitive_closure_edges() == full_cdg(plan.order).transitive_closure_edges()
    compatible = [o for o in permutations(plan.order) if plan.cdg.is_compatible(o)]
    assert compatible == [plan.order]


def test_keep_probability_zero_gives_no_edges():
    plan = SyntheticOracle(keep_probability=0.0, seed=3).plan(_items(5), BOX)
    assert plan.cdg.edges == ()


def test_seeded_runs_repeat_and_different_seeds_differ():
    def run(seed):
        oracle = SyntheticOracle(keep_probability=0.5, seed=seed)
        return [oracle.plan(_items(6), BOX) for _ in range(5)]

    a, b = run(11), run(11)
    assert [(p.order, p.cdg.edges, dict(p.poses)) for p in a] == [(p.order, p.cdg.edges, dict(p.poses)) for p in b]
    outcomes = {tuple((p.order, p.cdg.edges) for p in run(s)) for s in range(6)}
    assert len(outcomes) > 1


def test_edge_share_follows_keep_probability():
    """Over many plans, the share of ordered pairs the CDG forces sits between p and its closure."""
    oracle = SyntheticOracle(keep_probability=0.3, seed=0)
    forced = 0
    for _ in range(200):
        plan = oracle.plan(_items(6), BOX)
        forced += len(plan.cdg.transitive_closure_edges())
    share = forced / (200 * 15)
    assert 0.3 < share < 0.6


def test_prior_poses_and_order_are_kept_for_free_items():
    oracle = SyntheticOracle(keep_probability=0.5, seed=1)
    first = oracle.plan(_items(5), BOX)
    fixed_item = first.order[2]
    again = oracle.plan(
        _items(5), BOX, fixed={fixed_item: first.poses[fixed_item]}, prior=first
    )
    assert again.order[0] == fixed_item
    assert [v for v in again.order if v != fixed_item] == [v for v in first.order if v != fixed_item]
    assert dict(again.poses) == dict(first.poses)


def test_prior_pose_taken_by_a_fixed_item_is_not_reused():
    oracle = SyntheticOracle(seed=0)
    first = oracle.plan(_items(3), BOX)
    a, b = first.order[0], first.order[1]
    again = oracle.plan(_items(3), BOX, fixed={b: first.poses[a]}, prior=first)
    assert len(set(again.poses.values())) == 3
    assert again.poses[b] == first.poses[a]


def test_poses_depend_on_the_packing_slot():
    oracle = SyntheticOracle(keep_probability=0.5, seed=0)
    a = oracle.plan(_items(3), BOX, precedences=[("i0", "i1"), ("i1", "i2")])
    b = oracle.plan(_items(3), BOX, precedences=[("i2", "i1"), ("i1", "i0")])
    assert a.poses["i0"] == b.poses["i2"] and a.poses["i0"] != b.poses["i0"]


def test_grid_slots_are_distinct_and_inside():
    for count in range(1, 30):
        slots = grid_slots(BOX, count)
        assert len(set(slots)) == count
        for s in slots:
            x, y, z = s.translation
            assert 0 < x < BOX.length and 0 < y < BOX.width and z == 0


@pytest.mark.parametrize(
    ("fixed", "precedences", "message"),
    [
        ({}, [("i0", "i9")], "unknown item 'i9'"),
        ({}, [("i0", "i1"), ("i1", "i0")], "cycle"),
        ({"zz": Pose.identity()}, [], "fixed item 'zz'"),
        ({"i1": Pose.identity()}, [("i0", "i1")], "free item 'i0' before fixed item 'i1'"),
    ],
)
def test_bad_requests_raise_input_error(fixed, precedences, message):
    with pytest.raises(InputError, match=message):
        SyntheticOracle().plan(_items(3), BOX, fixed=fixed, precedences=precedences)


def test_bad_keep_probability():
    with pytest.raises(InputError, match="keep_probability"):
        SyntheticOracle(keep_probability=1.5)


def test_check_request_rejects_a_negative_buffer():
    with pytest.raises(InputError, match="buffer"):
        check_request(_items(2), None, [], buffer=-1)


def test_linear_extension_brute_force():
    ids = ("a", "b", "c", "d")
    g = CDG(ids, [("a", "c"), ("b", "c"), ("d", "a")])
    order = linear_extension(g, [], {"a": 0, "b": 1, "c": 2, "d": 3}.__getitem__)
    assert g.is_compatible(order)
    # the rank picks the smallest-ranked ready item each time
    assert order == ["b", "d", "a", "c"]


@st.composite
def _plain_requests(draw):
    """Requests without fixed items or prior: acyclic ones, and some the general path rejects."""
    n = draw(st.integers(1, 12))
    ids = [f"i{k}" for k in range(n)]
    hidden = draw(st.permutations(ids))
    pairs = [(hidden[a], hidden[b]) for a, b in combinations(range(n), 2)]
    chosen = draw(st.lists(st.sampled_from(pairs), max_size=2 * n)) if pairs else []
    flaw = draw(st.sampled_from(["none", "none", "none", "cycle", "self-loop", "unknown", "triple", "buffer"]))
    buffer = 0
    if flaw == "cycle" and chosen:
        chosen.append(chosen[0][::-1])
    elif flaw == "self-loop":
        chosen.append((ids[0], ids[0]))
    elif flaw == "unknown":
        chosen.append((ids[0], "zz"))
    elif flaw == "triple":
        chosen.append((ids[0], ids[0], ids[0]))
    elif flaw == "buffer":
        buffer = -1
    p = draw(st.sampled_from([0.0, 0.3, 0.5, 1.0]))
    return n, chosen, buffer, p, draw(st.integers(0, 10_000))


def _answer(call):
    try:
        plan = call()
    except InputError as exc:
        return None, str(exc)
    return plan, None


@settings(max_examples=300, deadline=None)
@given(_plain_requests())
def test_plain_requests_give_the_general_paths_plan_from_the_same_draws(request):
    """plan() answers a request without fixed items on bitmasks: the same plans, errors and generator states."""
    n, precedences, buffer, p, seed = request
    fast, general = SyntheticOracle(p, seed=seed), SyntheticOracle(p, seed=seed)
    for _ in range(3):  # a second and third call see the generator where the first left it
        a, a_error = _answer(lambda: fast.plan(_items(n), BOX, precedences=precedences, buffer=buffer))
        b, b_error = _answer(lambda: general.general_plan(_items(n), BOX, precedences=precedences, buffer=buffer))
        assert a_error == b_error
        if a is not None:
            assert (a.order, a.cdg.items, a.cdg.edges, a.cdg.listed) == (b.order, b.cdg.items, b.cdg.edges,
                                                                          b.cdg.listed)
            assert a == b and dict(a.poses) == dict(b.poses) and list(a.poses) == list(b.poses)
            assert a.cdg == CDG(a.order, a.cdg.edges)  # valid: the checked constructor accepts it unchanged
            assert a.cdg.transitive_reduction() == a.cdg
        assert fast.rng.bit_generator.state == general.rng.bit_generator.state


def test_plain_plan_falls_back_for_fixed_items_and_priors():
    oracle = SyntheticOracle(keep_probability=0.5, seed=2)
    first = oracle.plan(_items(4), BOX)
    assert isinstance(first.poses, SlotPoses)
    again = oracle.plan(_items(4), BOX, prior=first)
    assert isinstance(again.poses, dict)  # the general path kept the prior's poses
    assert plain_plan(oracle, _items(4), BOX, iter([("i0", "i1")]), 0) is None  # an iterator is read once


def test_slot_poses_behave_as_the_dict_of_their_entries():
    slots = grid_slots(BOX, 6)
    poses = SlotPoses(("c", "a", "b"), slots)
    as_dict = {"c": slots[0], "a": slots[1], "b": slots[2]}
    assert poses == as_dict and as_dict == poses and dict(poses) == as_dict
    assert list(poses.items()) == list(as_dict.items()) and len(poses) == 3
    assert poses.get("zz") is None and "a" in poses and "zz" not in poses
    with pytest.raises(KeyError):
        poses["zz"]
    assert pickle.loads(pickle.dumps(poses)) == as_dict
    assert poses != {"c": slots[1], "a": slots[0], "b": slots[2]}


@settings(max_examples=200, deadline=None)
@given(n=st.integers(2, 12), p=st.sampled_from([0.0, 0.3, 0.5, 1.0]), seed=st.integers(0, 10_000),
       data=st.data())
def test_chain_plans_are_the_plain_paths_plans_of_chain_requests(n, p, seed, data):
    """ChainPlans.draw on index rows: the plans, masks and generator states of plain plan() calls on their chains."""
    import numpy as np

    from anyorder.oracle.synthetic import ChainPlans

    rows = [data.draw(st.permutations(range(n))) for _ in range(3)]
    compact, plain = SyntheticOracle(p, seed=seed), SyntheticOracle(p, seed=seed)
    route = ChainPlans.open(compact, _items(n), BOX)
    orders = np.array(rows, dtype=np.uint8)
    edges = np.zeros(3 * n * n, dtype=np.uint8)
    counts, at, expected = [], 0, []
    for k, row in enumerate(rows):
        ids = [f"i{i}" for i in row]
        want = plain.plan(_items(n), BOX, precedences=tuple(zip(ids, ids[1:])))
        expected.append(want)
        count = route.draw(orders, k, edges, at)
        counts.append(count)
        at += count
        pred = [0] * n
        for u, v in want.cdg.edges:
            pred[int(v[1:])] |= 1 << int(u[1:])
        assert route.pred.tolist() == pred
        assert compact.rng.bit_generator.state == plain.rng.bit_generator.state
    assert compact.calls == plain.calls == 3
    got = route.plans(orders, np.array(counts, dtype=np.uint8), edges[:at])
    for a, b in zip(got, expected):
        assert (a.order, a.cdg.items, a.cdg.edges) == (b.order, b.cdg.items, b.cdg.edges)
        assert a == b and isinstance(a.poses, SlotPoses) and list(a.poses) == list(b.poses)
        assert a.cdg.items is a.order and a.poses.order is a.order
        shared = {id(e) for e in compact._shape.edge}  # the oracle's pair tuples, as plain_plan shares them
        assert all(id(e) in shared for e in a.cdg.edges)


def test_chain_plans_open_only_where_plain_plan_answers():
    from anyorder.oracle.synthetic import ChainPlans

    class Overriding(SyntheticOracle):
        def plan(self, items, container, **kwargs):
            return self.general_plan(items, container, **kwargs)

    assert ChainPlans.open(SyntheticOracle(), _items(3), BOX) is not None
    assert ChainPlans.open(Overriding(), _items(3), BOX) is None
    assert ChainPlans.open(SyntheticOracle(), _items(1), BOX) is None
    assert ChainPlans.open(SyntheticOracle(), _items(3) + _items(1), BOX) is None  # a duplicate id
    legacy = SyntheticOracle()
    legacy.rng = __import__("numpy").random.RandomState(0)
    assert ChainPlans.open(legacy, _items(3), BOX) is None
