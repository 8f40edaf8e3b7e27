"""The data model: CDG validation and graph operations, instances, poses, containers."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.graphs import CycleError, topological_order
from anyorder.model import CDG, Container, CoverageInstance, Pose, full_cdg, validate_classes


@st.composite
def dags(draw, max_items: int = 7):
    n = draw(st.integers(1, max_items))
    items = tuple(f"i{k}" for k in range(n))
    perm = draw(st.permutations(items))
    pairs = [(perm[a], perm[b]) for a in range(n) for b in range(a + 1, n)]
    edges = draw(st.lists(st.sampled_from(pairs), unique=True)) if pairs else []
    return CDG(items, edges)


def test_cycle_is_refused_with_the_cycle_named():
    with pytest.raises(InputError, match=r"cycle (a -> b -> c -> a|b -> c -> a -> b|c -> a -> b -> c)"):
        CDG(("a", "b", "c"), [("a", "b"), ("b", "c"), ("c", "a")])


@pytest.mark.parametrize(
    "items, edges, message",
    [
        (("a", "b"), [("a", "z")], "unknown item 'z'"),
        (("a", "b"), [("a", "a")], "self-loop"),
        (("a", "a"), [], "duplicate item 'a'"),
        (("a", "b"), [("a", "b", "c")], "pair"),
    ],
)
def test_bad_cdgs(items, edges, message):
    with pytest.raises(InputError, match=message):
        CDG(items, edges)


@given(dags())
@settings(max_examples=150, deadline=None)
def test_cdg_operations_agree_with_networkx(g: CDG):
    ref = nx.DiGraph()
    ref.add_nodes_from(g.items)
    ref.add_edges_from(g.edges)
    assert set(g.transitive_reduction().edges) == set(nx.transitive_reduction(ref).edges)
    assert g.transitive_closure_edges() == set(nx.transitive_closure_dag(ref).edges)
    assert set(g.roots) == {v for v in g.items if ref.in_degree(v) == 0}
    for v in g.items:
        assert g.ancestors[v] == nx.ancestors(ref, v)


@given(dags(max_items=6))
@settings(max_examples=80, deadline=None)
def test_reduction_keeps_compatible_orders_and_down_sets(g: CDG):
    red = g.transitive_reduction()
    for order in itertools.permutations(g.items):
        assert g.is_compatible(order) == red.is_compatible(order)
        assert g.is_compatible(order) == (not g.violated_edges(order))
    for r in range(len(g.items) + 1):
        for subset in itertools.combinations(g.items, r):
            assert g.is_down_set(subset) == red.is_down_set(subset)


def test_topological_order_is_stable_and_detects_cycles():
    assert topological_order(["c", "b", "a"], [("a", "b")]) == ["c", "a", "b"]
    with pytest.raises(CycleError, match="cycle") as info:
        topological_order(["a", "b"], [("a", "b"), ("b", "a")])
    assert not isinstance(info.value, InputError) and info.value.cycle == ["a", "b", "a"]


def test_full_cdg_admits_only_its_order():
    g = full_cdg(["b", "a", "c"])
    compatible = [o for o in itertools.permutations("abc") if g.is_compatible(o)]
    assert compatible == [("b", "a", "c")]


def test_restricted_keeps_internal_edges():
    g = CDG(("a", "b", "c"), [("a", "b"), ("b", "c")])
    assert g.restricted(["b", "c"]).edges == (("b", "c"),)


def test_instance_build_names_the_cdg():
    with pytest.raises(InputError, match="in CDG 1"):
        CoverageInstance.build(["a", "b"], [[("a", "b")], [("a", "q")]])
    with pytest.raises(InputError, match="empty"):
        CoverageInstance.build([], [])
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(InputError, match="buffer"):
            CoverageInstance.build(["a"], [], buffer=bad)


def test_class_maps_must_name_exactly_the_items():
    with pytest.raises(InputError, match="unknown item 'z'"):
        validate_classes(["a"], {"a": "x", "z": "y"})
    with pytest.raises(InputError, match="misses item 'b'"):
        validate_classes(["a", "b"], {"a": "x"})


def test_pose_round_trip_and_container_cost():
    m = [[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.2], [0.0, 0.0, 1.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
    assert Pose.from_matrix(m).matrix() == m
    assert Container("x", 0.4, 0.3, 0.2).cost == pytest.approx(1.4)
