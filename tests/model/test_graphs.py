"""The graph module against networkx on random graphs."""

from __future__ import annotations

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.graphs import (
    CycleError,
    connected_components,
    find_cycle,
    shortest_cycle,
    successors,
    topological_order,
    transitive_reduction,
)

graphs = st.integers(1, 7).flatmap(
    lambda n: st.tuples(st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=12))
)


@given(graphs)
@settings(max_examples=150, deadline=None)
def test_cycles_agree_with_networkx(graph):
    n, edges = graph
    edges = [(u, v) for u, v in edges if u != v]
    ref = nx.DiGraph(edges)
    ref.add_nodes_from(range(n))
    cycle = find_cycle(range(n), edges)
    assert (cycle is None) == nx.is_directed_acyclic_graph(ref)
    if cycle is not None:
        assert cycle[0] == cycle[-1] and all(ref.has_edge(a, b) for a, b in zip(cycle, cycle[1:]))
    short = shortest_cycle(range(n), {v: list(ref.successors(v)) for v in range(n)})
    assert (short is None) == (cycle is None)
    if short is not None:
        assert all(ref.has_edge(a, b) for a, b in zip(short, short[1:] + short[:1]))
    else:
        order = topological_order(list(range(n)), edges)
        assert sorted(order) == list(range(n)) and all(order.index(u) < order.index(v) for u, v in edges)
        assert set(transitive_reduction(n, edges)) == set(nx.transitive_reduction(ref).edges)


@given(graphs)
@settings(max_examples=100, deadline=None)
def test_components_agree_with_networkx(graph):
    n, edges = graph
    ref = nx.Graph(edges)
    ref.add_nodes_from(range(n))
    links = {v: list(ref.neighbors(v)) for v in range(n)}
    assert set(connected_components(range(n), links)) == {frozenset(c) for c in nx.connected_components(ref)}
    keep = set(range(0, n, 2))
    expected = {frozenset(c) for c in nx.connected_components(ref.subgraph(keep))}
    assert set(connected_components(keep, links)) == expected
    assert successors(edges) == {u: [b for a, b in edges if a == u] for u, _ in edges}


@given(graphs, st.randoms(use_true_random=False))
@settings(max_examples=150, deadline=None)
def test_topological_order_is_networkx_lexicographic_order(graph, rng):
    """The earliest listed free vertex comes first: networkx's lexicographic sort keyed by list position."""
    n, edges = graph
    edges = [(u, v) for u, v in edges if u != v]
    vertices = list(range(n))
    rng.shuffle(vertices)
    ref = nx.DiGraph()
    ref.add_nodes_from(vertices)
    ref.add_edges_from(edges)
    if not nx.is_directed_acyclic_graph(ref):
        with pytest.raises(CycleError):
            topological_order(vertices, edges)
        return
    position = {v: i for i, v in enumerate(vertices)}
    assert topological_order(vertices, edges + edges[:2]) == list(
        nx.lexicographical_topological_sort(ref, key=position.__getitem__))
