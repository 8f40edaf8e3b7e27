"""The chain-of-arrival-sets formula: its models are the arrival orders, a plan's clause holds iff the order overflows."""

from __future__ import annotations

from itertools import permutations
from math import factorial

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pysat.solvers import Solver
from strategies import plan_sets

from anyorder.compat import buffer_compatible
from anyorder.encodings.buffered_sets import SetChainCnf


def chain_sets(items, order) -> list[int]:
    """The variables (bit masks) of an order's proper non-empty prefix sets."""
    index = {v: i for i, v in enumerate(items)}
    sets, a = [], 0
    for v in order[:-1]:
        a |= 1 << index[v]
        sets.append(a)
    return sets


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_the_base_formula_has_one_model_per_arrival_order(n):
    """Every model decodes to an order, no order twice, and all n! of them appear (the in(v, t) are determined)."""
    items = tuple(f"x{i}" for i in range(n))
    cnf = SetChainCnf(items, 1)
    orders = set()
    with Solver(name="cadical195", bootstrap_with=cnf.base) as s:
        while s.solve():
            model = s.get_model()
            order = cnf.decode(model)
            assert order not in orders
            orders.add(order)
            if not model or len(orders) > factorial(n):  # one item: no variables, one order
                break
            s.add_clause([-lit for lit in model])
    assert orders == set(permutations(items))


@settings(max_examples=60, deadline=None)
@given(case=plan_sets(max_n=5, max_m=1), k=st.integers(1, 3))
def test_a_plan_clause_holds_exactly_on_the_orders_that_overflow_the_plan(case, k):
    """The selectors meet an order's chain iff the order is not buffer-compatible with the plan."""
    items, cdgs = case
    cnf = SetChainCnf(items, k)
    for g in cdgs:
        _, selectors = cnf.plan_block(0, g)
        for order in permutations(items):
            hits = bool(set(selectors) & set(chain_sets(items, order)))
            assert hits == (not buffer_compatible(order, g, k).compatible)
            with Solver(name="cadical195", bootstrap_with=cnf.base + [selectors]) as s:  # and the solver agrees
                assert s.solve(assumptions=chain_sets(items, order)) == hits
