"""Sparse CDG operations (cost in edges, shared item index) agree with dense reference rules."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import plan_sets

from anyorder.graphs import find_cycle
from anyorder.model import CDG, Counterexample, item_index
from anyorder.orders import InvalidCounterexample, dead_position, validate_counterexample


def dense_cyclic(items, edges) -> bool:
    """Kahn's algorithm over every item (the dense rule)."""
    indeg = dict.fromkeys(items, 0)
    for _, v in edges:
        indeg[v] += 1
    ready = [v for v in items if not indeg[v]]
    seen = 0
    while ready:
        u = ready.pop()
        seen += 1
        for a, b in edges:
            if a == u:
                indeg[b] -= 1
                if not indeg[b]:
                    ready.append(b)
    return seen != len(items)


def dense_dead(cdg, prefix):
    for t in range(1, len(prefix) + 1):
        placed = set(prefix[:t])
        if any(v in placed and (u not in placed or prefix.index(u) > prefix.index(v)) for u, v in cdg.edges):
            return t
    return None


@settings(max_examples=200, deadline=None)
@given(case=plan_sets(max_n=7, max_m=4), data=st.data())
def test_sparse_checks_agree_with_dense(case, data):
    items, cdgs = case
    order = tuple(data.draw(st.permutations(items)))
    cut = data.draw(st.integers(0, len(items)))
    for g in cdgs:
        assert g.is_compatible(order) == all(order.index(u) < order.index(v) for u, v in g.edges)
        assert dead_position(g, order[:cut]) == dense_dead(g, order[:cut])
        assert dead_position(g, order) == dense_dead(g, order)
    # A random precedence set: valid iff acyclic, extended by order, and cyclic with every CDG (dense rule).
    pairs = [(a, b) for i, a in enumerate(order) for b in order[i + 1:]]
    chosen = tuple(data.draw(st.lists(st.sampled_from(pairs), unique=True, max_size=4))) if pairs else ()
    dense_ok = all(not g.is_compatible(order) for g in cdgs) and all(
        dense_cyclic(items, list(chosen) + list(g.edges)) for g in cdgs) and (bool(chosen) or not cdgs)
    cx = Counterexample(order, order, chosen)
    try:
        validate_counterexample(items, cdgs, cx)
        sparse_ok = True
    except InvalidCounterexample:
        sparse_ok = False
    assert sparse_ok == dense_ok


@settings(max_examples=200, deadline=None)
@given(case=plan_sets(max_n=7, max_m=1), data=st.data())
def test_cdg_refuses_cycles_like_the_dense_rule(case, data):
    items, _ = case
    pairs = [(a, b) for a in items for b in items if a != b]
    edges = data.draw(st.lists(st.sampled_from(pairs), max_size=6)) if pairs else []
    try:
        CDG(items, edges)
        built = True
    except Exception:
        built = False
    assert built == (not dense_cyclic(items, edges))
    assert (find_cycle(items, edges) is None) == built


def test_item_index_is_shared_per_tuple_and_fresh_for_lists():
    items = ("a", "b", "c")
    assert item_index(items) is item_index(items)
    listed = ["a", "b"]
    first = item_index(listed)
    listed.append("c")
    assert item_index(listed) == {"a": 0, "b": 1, "c": 2} and first == {"a": 0, "b": 1}


@settings(max_examples=150, deadline=None)
@given(st.integers(2, 7).flatmap(
    lambda n: st.tuples(st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1))
                                             .filter(lambda e: e[0] < e[1]), max_size=12),
                        st.permutations(range(n)))))
def test_listed_edges_keep_the_input_order(case) -> None:
    """``listed`` is the input's edges at their first place; equality, ``edges`` and the instance file agree."""
    from anyorder.instance import instance_from_json, instance_to_json
    from anyorder.model import CoverageInstance

    n, pairs, perm = case
    items = tuple(f"i{k}" for k in range(n))
    edges = [(items[perm[a]], items[perm[b]]) for a, b in pairs]  # acyclic: forward in the permuted order
    g = CDG(items, edges)
    assert g.listed == tuple(dict.fromkeys(edges))
    assert sorted(g.listed) == sorted(g.edges)
    assert g == CDG(items, list(reversed(edges))) == CDG(items, set(edges))
    assert CDG(items, set(edges)).listed == g.edges  # a set has no order to keep
    inst = CoverageInstance.build(items, [g])
    assert inst.cdgs[0].listed == g.listed
    back = instance_from_json(instance_to_json(inst))
    assert back.cdgs[0].listed == g.listed and back.cdgs[0] == g
    assert g.restricted(items[: n - 1]).listed == tuple(e for e in g.listed if items[n - 1] not in e)
