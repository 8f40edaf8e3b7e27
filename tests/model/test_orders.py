"""Dead prefixes, counterexample construction and their exact validation."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from strategies import sparse_plan_sets

from anyorder.model import CDG, Counterexample
from anyorder.orders import (
    InvalidCounterexample,
    counterexample_from_order,
    dead_position,
    prefix_kills_all,
    validate_counterexample,
)


def _kills_by_enumeration(cdgs, prefix, items) -> bool:
    rest = [v for v in items if v not in prefix]
    return all(
        not any(g.is_compatible(list(prefix) + list(tail)) for g in cdgs) for tail in itertools.permutations(rest)
    )


@given(sparse_plan_sets(max_m=5))
@settings(max_examples=120, deadline=None)
def test_dead_prefix_matches_enumeration_of_completions(data):
    items, cdgs = data
    for order in itertools.permutations(items):
        for t in range(len(items) + 1):
            assert prefix_kills_all(cdgs, order[:t]) == _kills_by_enumeration(cdgs, order[:t], items)


@given(sparse_plan_sets(max_m=5))
@settings(max_examples=120, deadline=None)
def test_counterexample_from_any_uncovered_order_validates(data):
    items, cdgs = data
    for order in itertools.permutations(items):
        if any(g.is_compatible(order) for g in cdgs):
            continue
        cx = counterexample_from_order(items, cdgs, order)
        validate_counterexample(items, cdgs, cx)
        # the prefix is the shortest of this order
        assert not prefix_kills_all(cdgs, order[: len(cx.prefix) - 1]) or not cx.prefix
        break


def test_dead_position_counts_missing_items_as_later():
    g = CDG(("a", "b", "c"), [("a", "c")])
    assert dead_position(g, ["c"]) == 1
    assert dead_position(g, ["a", "c"]) is None


def test_validation_rejects_bad_witnesses():
    items = ("a", "b", "c")
    cdgs = [CDG(items, [("a", "b")]), CDG(items, [("b", "c")])]
    good = Counterexample(("b", "a", "c"), ("b",), (("b", "a"),))
    with pytest.raises(InvalidCounterexample, match="compatible with CDG 1"):
        validate_counterexample(items, cdgs, good)
    ok = Counterexample(("c", "b", "a"), ("c", "b"), (("b", "a"), ("c", "b")))
    validate_counterexample(items, cdgs, ok)
    with pytest.raises(InvalidCounterexample, match="prefix"):
        validate_counterexample(items, cdgs, Counterexample(("c", "b", "a"), ("c",), ok.precedences))
    with pytest.raises(InvalidCounterexample, match="linear extension"):
        validate_counterexample(items, cdgs, Counterexample(("c", "b", "a"), ("c", "b"), (("c", "b"),)))
    with pytest.raises(InvalidCounterexample, match="permutation"):
        validate_counterexample(items, cdgs, Counterexample(("c", "b"), ("c", "b"), ok.precedences))


def test_mixed_cycle_counts_as_violation():
    # No single edge of G is reversed by R, yet R + G is cyclic: every extension of R violates G.
    items = ("a", "b", "c", "d")
    g = CDG(items, [("b", "c"), ("d", "a")])
    r = (("a", "b"), ("c", "d"))
    validate_counterexample(items, [g], Counterexample(("a", "b", "c", "d"), ("a",), r))
