"""Instance generators: shapes, determinism, and the coverage facts they are built for."""

from __future__ import annotations

import random
from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.brute import brute_force_coverage
from anyorder.encodings.instances import (
    artificial_cdg,
    books_instance,
    books_reversed_instance,
    random_3sat,
    random_dag_set,
)
from anyorder.errors import InputError
from anyorder.model import full_cdg


def test_random_3sat_shape_and_seed() -> None:
    f = random_3sat(20, 4.26, seed=3)
    assert f.num_vars == 20 and len(f.clauses) == round(4.26 * 20)
    for clause in f.clauses:
        assert len(clause) == 3 and len({abs(lit) for lit in clause}) == 3
        assert all(1 <= abs(lit) <= 20 for lit in clause)
    assert random_3sat(20, 4.26, seed=3) == f
    assert random_3sat(20, 4.26, seed=4) != f
    assert len(random_3sat(10, 0.0).clauses) == 0
    signs = [lit > 0 for c in random_3sat(200, 5.0, seed=1).clauses for lit in c]
    assert 0.45 < sum(signs) / len(signs) < 0.55


def test_random_3sat_errors() -> None:
    with pytest.raises(InputError, match="at least 3 variables"):
        random_3sat(2)
    with pytest.raises(InputError, match="ratio"):
        random_3sat(5, -1.0)


def test_random_dag_set() -> None:
    inst = random_dag_set(7, 5, edges_per_cdg=4, seed=2)
    assert inst.items == tuple(f"i{k}" for k in range(7))
    assert len(inst.cdgs) == 5
    assert all(len(g.edges) == 4 for g in inst.cdgs)
    assert random_dag_set(7, 5, edges_per_cdg=4, seed=2) == inst
    assert random_dag_set(3, 2, edges_per_cdg=3, seed=0).cdgs[0].transitive_reduction().edges  # full tournament is a DAG
    assert random_dag_set(4, 0).cdgs == ()
    with pytest.raises(InputError, match="0..3 edges"):
        random_dag_set(3, 1, edges_per_cdg=4)
    with pytest.raises(InputError, match="positive"):
        random_dag_set(0, 1)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_books_instances_are_covered(n: int) -> None:
    for inst in (books_instance(n), books_reversed_instance(n)):
        assert len(inst.items) == n and len(inst.cdgs) == n
        assert all(len(g.edges) == n - 1 for g in inst.cdgs)
        assert brute_force_coverage(inst.items, inst.cdgs) is None


def test_books_cdgs_accept_exactly_their_orders() -> None:
    inst, rev = books_instance(4), books_reversed_instance(4)
    for order in permutations(inst.items):
        # Fig. 6a: CDG i accepts the orders ending in item i; Fig. 6b: those starting with it.
        assert [g.is_compatible(order) for g in inst.cdgs] == [order[-1] == v for v in inst.items]
        assert [g.is_compatible(order) for g in rev.cdgs] == [order[0] == v for v in rev.items]


def test_artificial_cdg() -> None:
    order = ["c", "a", "d", "b"]
    assert artificial_cdg(order, 1.0, random.Random(0)).edges == full_cdg(order).edges
    assert artificial_cdg(order, 0.0, random.Random(0)).edges == ()
    g = artificial_cdg(order, 0.5, np.random.default_rng(1))
    assert g.is_compatible(order)
    assert set(g.edges) <= set(full_cdg(order).edges)
    ten = [f"v{k}" for k in range(10)]
    kept = [len(artificial_cdg(ten, 0.5, random.Random(s)).edges)
            for s in range(200)]
    assert 20 < sum(kept) / len(kept) < 25  # 45 pairs, half kept on average
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        artificial_cdg(order, 1.5, random.Random(0))


@settings(max_examples=150, deadline=None)
@given(n=st.integers(0, 14), keep=st.sampled_from([0.0, 0.3, 0.5, 0.9, 1.0]), seed=st.integers(0, 2**32 - 1),
       numpy_source=st.booleans())
def test_reduced_artificial_cdg_is_the_transitive_reduction_of_the_same_draws(n, keep, seed, numpy_source) -> None:
    order = [f"v{k}" for k in random.Random(seed).sample(range(n), n)]
    source = (lambda: np.random.default_rng(seed)) if numpy_source else (lambda: random.Random(seed))
    reduced = artificial_cdg(order, keep, source(), reduced=True)
    assert reduced == artificial_cdg(order, keep, source()).transitive_reduction()
    assert reduced.items == tuple(order)
