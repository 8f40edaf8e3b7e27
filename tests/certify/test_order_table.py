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


@settings(max_examples=100, deadline=None)
@given(case=dag_lists())
def test_first_clear_order_is_the_unranked_first_clear_rank(case):
    n, steps, _ = case
    table = OrderTable(n)
    for (pred, _), is_temporary in steps:
        table.add(pred, temporary=is_temporary)
        rank = table.first_clear()
        assert table.first_clear_order() == (None if rank is None else table.unrank(rank))


@settings(max_examples=60, deadline=None)
@given(pred_edges=dags(7), filled=st.integers(0, 5040), lo_words=st.integers(0, 80))
def test_marking_skips_only_prefixes_whose_orders_are_set_already(pred_edges, filled, lo_words):
    """``lo``: orders below it set already; the marks and the count of new orders are those of a full walk."""
    from math import factorial

    from anyorder.certify import order_table_kernel as kernel

    pred, _ = pred_edges
    fact = np.array([factorial(k) for k in range(8)], dtype=np.int64)
    walked = np.zeros((5040 + 63) // 64, dtype=np.uint64)
    skipped = walked.copy()
    lo = min(lo_words * 64, filled - filled % 64)  # a word boundary at or below the set prefix
    if filled:
        for bits in (walked, skipped):
            kernel.set_range(bits, 0, filled)
    new_walked = kernel.mark_extensions(pred, 7, fact, walked, 0)
    new_skipped = kernel.mark_extensions(pred, 7, fact, skipped, lo)
    assert new_walked == new_skipped and (walked == skipped).all()
    orders = list(permutations(range(7)))
    marked = {r for r, q in enumerate(orders) if all(q.index(u) < q.index(v) for u in range(7) for v in range(7)
                                                      if (pred[v] >> u) & 1)}
    assert new_walked == len({r for r in marked if r >= filled})


@settings(max_examples=100, deadline=None)
@given(data=st.data(), n=st.integers(1, 6))
def test_next_order_is_the_first_clear_order_checked_against_a_dag(data, n):
    """next_order: first_clear_order written to a row, and whether the DAG given allows it (brute force)."""
    from anyorder.certify import order_table_kernel as kernel

    table = OrderTable(n)
    for pred, _ in data.draw(st.lists(dags(n), max_size=4)):
        table.add(pred)
    pred, edges = data.draw(dags(n))
    rows = np.zeros((3, n), dtype=np.uint8)
    expected = OrderTable(n)
    expected.bits[:] = table.bits
    want = expected.first_clear_order()
    start, state = kernel.next_order(table.bits, table.extra, table._start, table.total, n, table.fact, rows, 1,
                                     pred)
    assert int(start) == expected._start
    if want is None:
        assert state == 0
        return
    assert rows[1].tolist() == want and not rows[0].any() and not rows[2].any()
    position = {v: k for k, v in enumerate(want)}
    allowed = all(position[u] < position[v] for u, v in edges)
    assert state == (2 if allowed else 1)
