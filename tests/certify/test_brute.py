"""The brute-force references: checked on hand cases and against each other."""

from __future__ import annotations

from itertools import combinations, permutations, product

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.brute import (
    brute_buffer_feasible,
    brute_force_coverage,
    brute_min_pairs,
    brute_min_prefix,
    buffer_compatible,
    is_compatible,
    uncovered_orders,
)
from anyorder.errors import InputError
from anyorder.model import CDG, full_cdg
from anyorder.orders import counterexample_from_order


def _all_dags(items: tuple[str, ...]) -> list[CDG]:
    """Every DAG on the items (each pair: no edge, forward or backward; cyclic ones skipped)."""
    pairs = list(combinations(items, 2))
    out = []
    for choice in product((0, 1, 2), repeat=len(pairs)):
        edges = [(a, b) if c == 1 else (b, a) for (a, b), c in zip(pairs, choice) if c]
        try:
            out.append(CDG(items, edges))
        except InputError:
            continue
    return out


def test_dag_enumeration_counts() -> None:
    # Labelled DAGs: 1, 3, 25, 543 on 1..4 vertices (OEIS A003024).
    assert [len(_all_dags(tuple("abcd")[:n])) for n in range(1, 5)] == [1, 3, 25, 543]


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_greedy_buffer_rule_equals_exhaustive_search(n: int) -> None:
    items = tuple("abcd")[:n]
    for g in _all_dags(items):
        for order in permutations(items):
            for k in range(n + 1):
                assert buffer_compatible(order, g, k) == brute_buffer_feasible(order, g, k), (g.edges, order, k)


@st.composite
def dag_and_order(draw: st.DrawFn) -> tuple[CDG, tuple[str, ...], int]:
    n = draw(st.integers(1, 6))
    items = tuple(f"v{i}" for i in range(n))
    perm = draw(st.permutations(items))
    pairs = [(perm[a], perm[b]) for a in range(n) for b in range(a + 1, n)]
    edges = draw(st.lists(st.sampled_from(pairs), max_size=len(pairs))) if pairs else []
    return CDG(items, edges), tuple(draw(st.permutations(items))), draw(st.integers(0, n))


@settings(max_examples=300, deadline=None)
@given(dag_and_order())
def test_greedy_buffer_rule_equals_search_up_to_six_items(case: tuple[CDG, tuple[str, ...], int]) -> None:
    g, order, k = case
    assert buffer_compatible(order, g, k) == brute_buffer_feasible(order, g, k)


def test_buffer_zero_is_plain_compatibility() -> None:
    items = tuple("abc")
    for g in _all_dags(items):
        for order in permutations(items):
            assert buffer_compatible(order, g, 0) == is_compatible(order, g) == g.is_compatible(order)


def test_uncovered_orders_hand_case() -> None:
    items = ("a", "b", "c")
    cdgs = [CDG(items, [("a", "b")]), CDG(items, [("b", "c")])]
    assert list(uncovered_orders(items, cdgs)) == [("c", "b", "a")]
    assert list(uncovered_orders(items, [])) == list(permutations(items))


def test_coverage_plain_and_buffer() -> None:
    items = ("a", "b", "c")
    full = full_cdg(items)
    assert brute_force_coverage(items, [full]) == ("a", "c", "b")
    # A 2-item buffer absorbs anything on 3 items; with one slot, (b, c) must both wait for a.
    assert brute_force_coverage(items, [full], buffer=2) is None
    assert brute_force_coverage(items, [full], buffer=1) == ("b", "c", "a")


def test_coverage_with_classes() -> None:
    items = ("a", "b", "c")
    full = full_cdg(items)
    # All one class: the single class string is realised by (a, b, c).
    assert brute_force_coverage(items, [full], classes=dict.fromkeys(items, "x")) is None
    # a, b alike: "x x y" is realised by (a, b, c); "x y x" only by (a, c, b) and (b, c, a),
    # both incompatible, reported as the first, (a, c, b).
    classes = {"a": "x", "b": "x", "c": "y"}
    assert brute_force_coverage(items, [full], classes=classes) == ("a", "c", "b")
    # With one buffer slot every class string has a realisation that fits:
    # "x y x" as (a, c, b), "y x x" as (c, a, b).
    assert brute_force_coverage(items, [full], buffer=1, classes=classes) is None
    with pytest.raises(InputError, match="misses item"):
        brute_force_coverage(items, [full], classes={"a": "x"})
    with pytest.raises(InputError):
        brute_force_coverage(items, [full], buffer=-1)


def test_min_prefix_and_pairs() -> None:
    items = ("a", "b", "c")
    cdgs = [CDG(items, [("a", "b"), ("a", "c")]), CDG(items, [("b", "c")])]
    assert brute_min_prefix(items, cdgs) == 1  # "c" first kills both
    # No single reversed edge hits both CDGs: R = {(c, a), (c, b)} is smallest.
    assert brute_min_pairs(items, cdgs) == 2
    covered = [CDG(items, [("a", "b")]), CDG(items, [("b", "a")])]
    assert brute_min_prefix(items, covered) is None
    assert brute_min_pairs(items, covered) is None
    assert brute_min_prefix(items, []) == 0
    assert brute_min_pairs(items, []) == 0


@st.composite
def small_sets(draw: st.DrawFn) -> tuple[tuple[str, ...], list[CDG]]:
    n = draw(st.integers(1, 4))
    items = tuple(f"v{i}" for i in range(n))
    graphs = []
    for _ in range(draw(st.integers(0, 4))):
        perm = draw(st.permutations(items))
        pairs = [(perm[a], perm[b]) for a in range(n) for b in range(a + 1, n)]
        graphs.append(CDG(items, draw(st.lists(st.sampled_from(pairs), max_size=3)) if pairs else []))
    return items, graphs


@settings(max_examples=200, deadline=None)
@given(small_sets())
def test_references_agree(case: tuple[tuple[str, ...], list[CDG]]) -> None:
    items, cdgs = case
    order = brute_force_coverage(items, cdgs)
    prefix = brute_min_prefix(items, cdgs)
    pairs = brute_min_pairs(items, cdgs)
    assert (order is None) == (prefix is None) == (pairs is None)
    if order is None:
        return
    # Both minima are at most what any one uncovered order achieves.
    witness = counterexample_from_order(items, cdgs, order)
    assert prefix <= len(witness.prefix)
    assert pairs <= len(witness.precedences) <= len(cdgs)
    # Fewest pairs, recomputed by choosing one edge of every CDG in all ways.
    best = None
    for choice in product(*[g.edges for g in cdgs]):
        chosen = {(v, u) for u, v in choice}
        try:
            CDG(items, chosen)
        except InputError:
            continue  # cyclic
        best = len(chosen) if best is None else min(best, len(chosen))
    assert best == pairs
    # The minimum prefix is attained by some uncovered order.
    assert any(len(counterexample_from_order(items, cdgs, o).prefix) == prefix for o in uncovered_orders(items, cdgs))
