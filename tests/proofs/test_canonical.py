"""The canonical CNF against brute-force enumeration of arrival orders."""

from __future__ import annotations

from itertools import combinations, permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pysat.solvers import Solver

from anyorder.errors import InputError
from anyorder.model import CDG
from anyorder.proofs.canonical import (
    BUFFER_CNF,
    PLAIN_CNF,
    canonical_cnf,
    canonical_cnf_name,
    canonical_cnf_named,
    pair_variable,
)
from strategies import accepts, sparse_plan_sets


def uncovered_orders(items, cdgs, k):
    return {o for o in permutations(items) if not any(accepts(o, g, k) for g in cdgs)}


def satisfiable(clauses, assumptions=()):
    if any(not c for c in clauses):
        return False
    with Solver(name="cadical195", bootstrap_with=clauses) as s:
        return s.solve(assumptions=list(assumptions))


def order_assumptions(cnf, order):
    pos = {v: i for i, v in enumerate(order)}
    return [cnf.before(u, v) for u, v in combinations(cnf.items, 2) if pos[u] < pos[v]] + [
        cnf.before(v, u) for u, v in combinations(cnf.items, 2) if pos[v] < pos[u]
    ]


@settings(max_examples=150, deadline=None)
@given(sparse_plan_sets())
def test_plain_cnf_models_are_exactly_the_uncovered_orders(case):
    items, cdgs = case
    cnf = canonical_cnf(items, cdgs)
    assert cnf.name == PLAIN_CNF
    expect = uncovered_orders(items, cdgs, 0)
    assert satisfiable(cnf.clauses) == bool(expect)
    if any(not c for c in cnf.clauses):
        assert not expect
        return
    found = set()
    every_pair = [[v, -v] for v in range(1, cnf.num_vars + 1)]  # so that models name every variable
    with Solver(name="glucose4", bootstrap_with=list(cnf.clauses) + every_pair) as s:
        for model in s.enum_models():
            found.add(cnf.decode_order(model))
            assert len(found) <= len(expect)
    assert found == expect


@settings(max_examples=80, deadline=None)
@given(sparse_plan_sets(max_n=5), st.integers(1, 2))
def test_buffer_cnf_is_satisfiable_exactly_under_each_uncovered_order(case, k):
    items, cdgs = case
    cnf = canonical_cnf(items, cdgs, buffer=k)
    assert cnf.name == BUFFER_CNF and cnf.buffer == k
    expect = uncovered_orders(items, cdgs, k)
    assert satisfiable(cnf.clauses) == bool(expect)
    if any(not c for c in cnf.clauses):
        assert not expect
        return
    with Solver(name="cadical195", bootstrap_with=cnf.clauses) as s:
        for order in permutations(items):
            assert s.solve(assumptions=order_assumptions(cnf, order)) == (order in expect), order


def test_books_six_covered_and_buffer_two_covers_what_plain_does_not():
    items = tuple("abcdef")
    books = [CDG(items, [(j, i) for j in items if j != i]) for i in items]
    assert not satisfiable(canonical_cnf(items, books).clauses)
    chain = [CDG(items, list(zip(items, items[1:])))]
    assert satisfiable(canonical_cnf(items, chain).clauses)
    # A chain of six: the worst order (reversed) keeps five items waiting.
    assert satisfiable(canonical_cnf(items, chain, buffer=4).clauses)
    assert not satisfiable(canonical_cnf(items, chain, buffer=5).clauses)


def test_numbering_is_lexicographic_pairs_from_one():
    n = 5
    numbers = [pair_variable(n, i, j) for i, j in combinations(range(n), 2)]
    assert numbers == list(range(1, n * (n - 1) // 2 + 1))
    cnf = canonical_cnf(["x", "y", "z"], [[("z", "x")]])
    assert cnf.before("x", "y") == 1 and cnf.before("z", "x") == -2 and cnf.before("y", "z") == 3
    assert cnf.clauses == ((-1, -3, 2), (1, 3, -2), (2,))
    with pytest.raises(InputError):
        pair_variable(3, 2, 1)


def test_the_cnf_is_a_function_of_items_and_edges_only():
    items = ("a", "b", "c", "d")
    edges = [("a", "c"), ("b", "c"), ("c", "d"), ("a", "d")]
    one = canonical_cnf(items, [edges, [("d", "a")]], buffer=1)
    two = canonical_cnf(list(items), [CDG(items, reversed(edges)), CDG(items, [("d", "a")])], buffer=1)
    assert one == two
    assert one.to_dimacs().splitlines()[1] == f"p cnf {one.num_vars} {len(one.clauses)}"
    other_order = canonical_cnf(items[::-1], [edges, [("d", "a")]], buffer=1)
    assert other_order.clauses != one.clauses


def test_a_cdg_without_enough_waiting_items_contributes_the_empty_clause():
    items = ("a", "b", "c")
    assert () in canonical_cnf(items, [[]]).clauses
    assert () in canonical_cnf(items, [[("a", "b"), ("a", "c")]], buffer=2).clauses
    assert () not in canonical_cnf(items, [[("a", "b"), ("a", "c")]], buffer=1).clauses


def test_names_and_refusals():
    assert canonical_cnf_name(0) == PLAIN_CNF and canonical_cnf_name(3) == BUFFER_CNF
    items, cdgs = ("a", "b"), [[("a", "b")]]
    assert canonical_cnf_named(BUFFER_CNF, items, cdgs, buffer=1) == canonical_cnf(items, cdgs, 1)
    with pytest.raises(InputError, match="unknown canonical CNF"):
        canonical_cnf_named("pairwise/0", items, cdgs)
    with pytest.raises(InputError, match="does not fit"):
        canonical_cnf_named(BUFFER_CNF, items, cdgs, buffer=0)


def test_bad_input_is_an_input_error():
    with pytest.raises(InputError, match="unknown item 'z' in CDG 0"):
        canonical_cnf(["a", "b"], [[("a", "z")]])
    with pytest.raises(InputError, match="cycle"):
        canonical_cnf(["a", "b"], [[("a", "b"), ("b", "a")]])
    with pytest.raises(InputError, match="buffer"):
        canonical_cnf(["a", "b"], [], buffer=-1)
    with pytest.raises(InputError, match="empty"):
        canonical_cnf([], [])
    with pytest.raises(InputError, match="total order"):
        canonical_cnf(["a", "b", "c"], []).decode_order([1, 2, -3, 4][:0] + [1, -2, 3])
