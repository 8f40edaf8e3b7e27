"""The table of every arrival order against brute force: the orders each CDG allows, and the first one none allows."""

from __future__ import annotations

from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.order_table import TABLE_ITEMS, OrderTable


@st.composite
def dags(draw, n: int):
    """Predecessor bitmasks of a random DAG on ``0 .. n-1`` (edges forward in a random order) and its edges."""
    perm = draw(st.permutations(range(n)))
    edges = [(perm[a], perm[b]) for a in range(n) for b in range(a + 1, n) if draw(st.booleans())]
    pred = np.zeros(n, dtype=np.int64)
    for u, v in edges:
        pred[v] |= 1 << u
    return pred, edges


@st.composite
def dag_lists(draw):
    n = draw(st.integers(1, 6))
    steps = draw(st.lists(st.tuples(dags(n), st.booleans()), min_size=1, max_size=6))
    return n, steps, draw(st.lists(st.integers(0, len(steps)), max_size=2))


def allowed(edges, orders):
    return {q for q in orders if all(q.index(u) < q.index(v) for u, v in edges)}


@settings(max_examples=100, deadline=None)
@given(case=dag_lists())
def test_table_sets_exactly_the_extensions_and_finds_the_first_order_left(case):
    n, steps, clear_after = case
    table = OrderTable(n)
    orders = list(permutations(range(n)))  # lexicographic: index = rank
    kept: set = set()
    temporary: set = set()
    for k, ((pred, edges), is_temporary) in enumerate(steps):
        new_orders = allowed(edges, orders)
        new = table.add(pred, temporary=is_temporary)
        if is_temporary:
            temporary |= new_orders
        else:
            assert new == len(new_orders - kept)
            kept |= new_orders
            assert table.covered == len(kept)
        if k in clear_after:
            table.clear_temporary()
            temporary = set()
        left = [r for r, q in enumerate(orders) if q not in kept | temporary]
        first = table.first_clear()
        assert first == (left[0] if left else None)
        if first is not None:
            assert tuple(table.unrank(first)) == orders[first]


def test_an_edgeless_graph_fills_the_twelve_item_table_as_blocks():
    table = OrderTable(TABLE_ITEMS)
    assert table.first_clear() == 0
    assert table.add(np.zeros(TABLE_ITEMS, dtype=np.int64)) == table.total == 479_001_600
    assert table.first_clear() is None


def test_one_edge_leaves_the_orders_that_reverse_it():
    table = OrderTable(4)
    pred = np.array([0, 0, 0, 0b0001], dtype=np.int64)  # item 0 before item 3
    assert table.add(pred) == 12
    assert table.unrank(table.first_clear()) == [1, 2, 3, 0]


@pytest.mark.parametrize("n", [0, TABLE_ITEMS + 1])
def test_table_refuses_sizes_it_does_not_hold(n):
    with pytest.raises(ValueError, match="order table holds"):
        OrderTable(n)
