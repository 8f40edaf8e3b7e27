"""Alg. 1 (verify_recursive) against brute force, and its behaviour on the Fig. 6 instances."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anyorder.certify.brute import brute_force_coverage
from anyorder.certify.coverage import verify_coverage
from anyorder.certify.recursive import VERTEX_ORDERS, verify_recursive
from anyorder.encodings.instances import books_instance, books_reversed_instance, random_dag_set
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG, full_cdg
from anyorder.orders import prefix_kills_all, validate_counterexample


@st.composite
def dag_sets(draw: st.DrawFn) -> tuple[tuple[str, ...], tuple[CDG, ...]]:
    """Up to 7 items; CDGs that may be empty, repeated, sparse or dense."""
    n = draw(st.integers(1, 7))
    items = tuple(f"v{k}" for k in range(n))
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)]
    graphs: list[CDG] = []
    for _ in range(draw(st.integers(0, 7))):
        if graphs and draw(st.integers(0, 5)) == 0:
            graphs.append(graphs[draw(st.integers(0, len(graphs) - 1))])  # a repeated CDG
            continue
        perm = draw(st.permutations(range(n)))
        chosen = draw(st.lists(st.sampled_from(pairs), max_size=len(pairs))) if pairs else []
        graphs.append(CDG(items, [(items[perm[a]], items[perm[b]]) for a, b in chosen]))
    return items, tuple(graphs)


def _check_against_brute(items: tuple[str, ...], cdgs: tuple[CDG, ...], vertex_order: str) -> None:
    result = verify_recursive(items, cdgs, vertex_order=vertex_order)
    reference = brute_force_coverage(items, cdgs)
    assert result.engine == "recursive"
    assert result.covered == (reference is None)
    if result.covered:
        assert result.counterexample is None
    else:
        validate_counterexample(items, cdgs, result.counterexample)
        assert prefix_kills_all(cdgs, result.counterexample.prefix)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dag_sets())
def test_matches_brute_force(case: tuple[tuple[str, ...], tuple[CDG, ...]]) -> None:
    _check_against_brute(*case, "fewest-roots")


@settings(max_examples=80, deadline=None)
@given(dag_sets(), st.sampled_from(VERTEX_ORDERS))
def test_every_vertex_order_is_exact(case: tuple[tuple[str, ...], tuple[CDG, ...]], order: str) -> None:
    _check_against_brute(*case, order)


@pytest.mark.parametrize("seed", range(60))
def test_random_dag_sets_with_singletons(seed: int) -> None:
    # Few edges over many items: most vertices are singletons somewhere, many everywhere.
    inst = random_dag_set(6, 1 + seed % 6, edges_per_cdg=1 + seed % 3, seed=seed)
    _check_against_brute(inst.items, inst.cdgs, "fewest-roots")


def test_no_cdgs_covers_nothing() -> None:
    result = verify_recursive(("a", "b"), ())
    assert not result.covered
    assert result.stats["calls"] == 1
    validate_counterexample(("a", "b"), (), result.counterexample)


def test_one_edgeless_cdg_covers_everything() -> None:
    items = ("a", "b", "c")
    result = verify_recursive(items, (CDG(items, [("a", "b")]), CDG(items)))
    assert result.covered and result.stats["calls"] == 1


def test_base_case_one_gives_one_vertex_prefix() -> None:
    # c is a root in neither CDG: the counterexample starts with c and stops there.
    items = ("a", "b", "c")
    cdgs = (CDG(items, [("a", "c")]), CDG(items, [("b", "c")]))
    result = verify_recursive(items, cdgs)
    assert result.counterexample.prefix == ("c",)
    assert result.stats["calls"] == 1


def test_singletons_everywhere_are_pruned_and_counted() -> None:
    items = ("a", "b", "s", "t")
    cdgs = (CDG(items, [("a", "b")]), CDG(items, [("b", "a")]))
    result = verify_recursive(items, cdgs)
    assert result.covered
    assert result.stats["pruned_singletons"] == 2  # s and t, at the first call
    assert result.stats["calls"] == 3


def test_single_full_chain_finds_an_order_not_equal_to_it() -> None:
    items = tuple("abcde")
    result = verify_recursive(items, (full_cdg(items),))
    assert not result.covered
    assert result.counterexample.order != items


def test_books_calls_grow_factorially() -> None:
    # Each call on k items and k CDGs (item i last in CDG i) tries all k vertices,
    # each keeping k - 1 CDGs of the same shape: C(k) = 1 + k C(k - 1), C(1) = 1.
    expected = {1: 1}
    for k in range(2, 8):
        expected[k] = 1 + k * expected[k - 1]
    calls = {}
    for n in range(1, 8):
        inst = books_instance(n)
        result = verify_recursive(inst.items, inst.cdgs)
        assert result.covered
        calls[n] = result.stats["calls"]
        assert result.stats["max_depth"] == n - 1
    assert calls == expected
    for n in range(2, 8):
        assert calls[n] >= math.factorial(n)
        assert n <= calls[n] / calls[n - 1] <= n + 1
    assert calls[6] >= 720


def test_books_reversed_calls_are_linear() -> None:
    # CDG i accepts any order that starts with i: each first vertex leaves one CDG
    # with no edges, a base case-2 leaf.  So C(n) = 1 + n for n >= 2, depth 1.
    for n in range(2, 40):
        inst = books_reversed_instance(n)
        result = verify_recursive(inst.items, inst.cdgs)
        assert result.covered
        assert result.stats["calls"] == n + 1
        assert result.stats["max_depth"] == 1


def test_deep_recursion_does_not_overflow() -> None:
    # Books without CDG 0 on 400 items: fewest-roots first assigns i1, i2, ... one by
    # one (each keeps all CDGs but its own) until i0 and i399 remain and i399 is a
    # root nowhere: depth n - 2, far beyond Python's default recursion limit.
    n = 400
    inst = books_instance(n)
    cdgs = inst.cdgs[1:]
    result = verify_recursive(inst.items, cdgs)
    assert not result.covered
    assert result.stats["max_depth"] == n - 2
    assert result.stats["calls"] == n - 1
    validate_counterexample(inst.items, cdgs, result.counterexample)
    assert result.counterexample.prefix[-1] == "i399"


def test_fewest_roots_first_finds_counterexamples_sooner_on_books_variant() -> None:
    # Drop one CDG from the books instance: orders ending in that item are uncovered.
    inst = books_instance(6)
    cdgs = inst.cdgs[1:]
    fewest = verify_recursive(inst.items, cdgs, vertex_order="fewest-roots")
    most = verify_recursive(inst.items, cdgs, vertex_order="most-roots")
    assert not fewest.covered and not most.covered
    assert fewest.stats["calls"] <= most.stats["calls"]


def test_time_limit_raises_with_stats() -> None:
    inst = books_instance(10)
    with pytest.raises(TimeLimitReached) as info:
        verify_recursive(inst.items, inst.cdgs, time_limit=0.05)
    assert info.value.stats["calls"] > 0


def test_bad_input() -> None:
    with pytest.raises(InputError, match="empty"):
        verify_recursive((), ())
    with pytest.raises(InputError, match="unknown item"):
        verify_recursive(("a",), (CDG(("a", "b"), [("a", "b")]),))
    with pytest.raises(InputError, match="vertex order"):
        verify_recursive(("a",), (), vertex_order="random")


def test_dispatcher_uses_it() -> None:
    result = verify_coverage(["a", "b", "c"], [[("a", "b")], [("b", "a")]], engine="recursive")
    assert result.covered and result.engine == "recursive"
    assert {"calls", "max_depth", "pruned_singletons", "seconds"} <= set(result.stats)
