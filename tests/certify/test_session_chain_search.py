"""The chain search of the buffered session: every round answered as an exhaustive check of all orders would."""

from __future__ import annotations

from itertools import permutations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anyorder.certify.chain_search import ChainSearch, SearchInterrupted
from anyorder.compat import buffer_compatible
from anyorder.encodings.buffered_sets import ancestor_masks, blocked_counts
from anyorder.model import CDG

NAMES = tuple("abcdef")


@st.composite
def plan_steps(draw):
    """Items, a buffer, and a sequence of ('add', CDG, temporary?) and ('clear',) steps."""
    n = draw(st.integers(1, 5))
    items = NAMES[:n]
    steps = []
    for _ in range(draw(st.integers(1, 9))):
        if draw(st.integers(0, 4)) == 0:
            steps.append(("clear",))
            continue
        perm = draw(st.permutations(items))
        pairs = [(perm[i], perm[j]) for i in range(n) for j in range(i + 1, n)]
        mask = draw(st.integers(0, 2 ** len(pairs) - 1))
        steps.append(("add", CDG(items, [p for b, p in enumerate(pairs) if mask >> b & 1]), draw(st.booleans())))
    return items, draw(st.integers(1, 2)), steps


def uncovered(items, cdgs, k):
    """Every arrival order that overflows the k-buffer of every CDG (by brute force)."""
    return {order for order in permutations(items)
            if all(not buffer_compatible(order, g, k).compatible for g in cdgs)}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=plan_steps())
def test_every_round_agrees_with_all_orders_and_the_memo_survives_adds_and_drops(case):
    """With the memo kept across rounds (plans added, temporary ones dropped), each answer is a real
    counterexample exactly when one exists."""
    items, k, steps = case
    search = ChainSearch(len(items), k)
    permanent, temporary, bits = [], [], []
    for step in [("none",), *steps]:
        if step[0] == "add":
            bit = search.add(blocked_counts(ancestor_masks(items, step[1]), len(items)))
            if step[2]:
                temporary.append(step[1])
                bits.append(bit)
            else:
                permanent.append(step[1])
        elif step[0] == "clear":
            search.drop(bits)
            temporary, bits = [], []
        expected = uncovered(items, permanent + temporary, k)
        found = search.find()
        if found is None:
            assert not expected
        else:
            assert sorted(found) == list(range(len(items)))
            assert tuple(items[i] for i in found) in expected


def test_a_plan_that_never_overflows_covers_everything():
    items = ("a", "b", "c")
    search = ChainSearch(3, 2)
    search.add(blocked_counts(ancestor_masks(items, CDG(items, [("a", "b"), ("b", "c")])), 3))
    assert search.find() is None


def test_a_passed_deadline_interrupts_and_the_next_call_still_answers():
    items = tuple("abcdefg")
    search = ChainSearch(len(items), 1)
    search.CHECK_EVERY = 1
    chain = CDG(items, list(zip(items, items[1:])))
    search.add(blocked_counts(ancestor_masks(items, chain), len(items)))
    with pytest.raises(SearchInterrupted):
        search.find(deadline=-1.0)
    found = search.find()
    assert found is not None
    assert not buffer_compatible(tuple(items[i] for i in found), chain, 1).compatible
