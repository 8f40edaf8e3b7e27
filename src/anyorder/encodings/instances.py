"""Instance generators: random 3-SAT, random DAG sets, the "books" of Fig. 6, artificial CDGs (Fig. 14).

Every generator is seeded and deterministic for a given seed.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from itertools import combinations
from typing import Protocol

import numpy as np

from anyorder.encodings.threesat import ThreeSat
from anyorder.errors import InputError
from anyorder.graphs import transitive_reduction
from anyorder.model import CDG, CoverageInstance, ItemId


class UniformSource(Protocol):
    """Anything with ``random() -> float`` in [0, 1): :class:`random.Random` or a numpy ``Generator``."""

    def random(self) -> float: ...


def random_3sat(num_vars: int, ratio: float = 4.26, seed: int = 0) -> ThreeSat:
    """Uniform random 3-SAT: ``round(ratio * num_vars)`` clauses of 3 distinct variables, random signs.

    Near ratio 4.26 about half the formulas are satisfiable and they are hardest.

    Examples
    --------
    >>> f = random_3sat(10, seed=1)
    >>> f.num_vars, len(f.clauses), all(len({abs(l) for l in c}) == 3 for c in f.clauses)
    (10, 43, True)
    >>> random_3sat(10, seed=1) == f
    True
    """
    if isinstance(num_vars, bool) or not isinstance(num_vars, int) or num_vars < 3:
        raise InputError(f"random 3-SAT needs at least 3 variables, got {num_vars!r}")
    if not ratio >= 0:
        raise InputError(f"the clause-to-variable ratio must be non-negative, got {ratio!r}")
    rng = random.Random(seed)
    clauses = []
    for _ in range(round(ratio * num_vars)):
        variables = rng.sample(range(1, num_vars + 1), 3)
        clauses.append(tuple(v if rng.random() < 0.5 else -v for v in variables))
    return ThreeSat(num_vars, tuple(clauses))


def _item_names(n: int) -> tuple[ItemId, ...]:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"the number of items must be a positive integer, got {n!r}")
    return tuple(f"i{k}" for k in range(n))


def random_dag_set(n_items: int, n_cdgs: int, edges_per_cdg: int = 3, seed: int = 0) -> CoverageInstance:
    """Random CDGs: each has ``edges_per_cdg`` distinct edges oriented along a random permutation.

    Examples
    --------
    >>> inst = random_dag_set(5, 4, edges_per_cdg=2, seed=3)
    >>> inst.items, len(inst.cdgs), {len(g.edges) for g in inst.cdgs}
    (('i0', 'i1', 'i2', 'i3', 'i4'), 4, {2})
    """
    items = _item_names(n_items)
    if n_cdgs < 0:
        raise InputError(f"the number of CDGs must be non-negative, got {n_cdgs}")
    most = n_items * (n_items - 1) // 2
    if not 0 <= edges_per_cdg <= most:
        raise InputError(f"a DAG on {n_items} items has 0..{most} edges, asked for {edges_per_cdg}")
    rng = random.Random(seed)
    cdgs = []
    for _ in range(n_cdgs):
        perm = list(items)
        rng.shuffle(perm)
        pairs = rng.sample(list(combinations(range(n_items), 2)), edges_per_cdg)
        cdgs.append(CDG(items, [(perm[a], perm[b]) for a, b in pairs]))
    return CoverageInstance(items, tuple(cdgs))


def books_instance(n: int) -> CoverageInstance:
    """Fig. 6a, the worst case of Alg. 1: CDG i makes item i depend on every other item.

    Covered (the last item of any order is item i of CDG i), yet Alg. 1 makes
    C(n) = 1 + n C(n-1), C(1) = 1 calls, more than n!.

    Examples
    --------
    >>> books_instance(3).cdgs[0].edges
    (('i1', 'i0'), ('i2', 'i0'))
    """
    items = _item_names(n)
    return CoverageInstance(items, tuple(CDG(items, [(j, i) for j in items if j != i]) for i in items))


def books_reversed_instance(n: int) -> CoverageInstance:
    """Fig. 6b: CDG i makes every other item depend on item i (edges reversed).

    Covered (CDG i accepts every order that starts with item i); Alg. 1 makes
    n + 1 calls for n >= 2.

    Examples
    --------
    >>> books_reversed_instance(3).cdgs[0].edges
    (('i0', 'i1'), ('i0', 'i2'))
    """
    items = _item_names(n)
    return CoverageInstance(items, tuple(CDG(items, [(i, j) for j in items if j != i]) for i in items))


def artificial_cdg(
    order: Sequence[ItemId], keep_probability: float, rng: UniformSource, *, reduced: bool = False
) -> CDG:
    """A random subset of the maximally dependent CDG of ``order`` (the artificial oracle of Fig. 14).

    Each pair ``(order[a], order[b])`` with ``a < b`` is kept independently
    with probability ``keep_probability``; with 1.0 the result is the full chain.
    The draws come in the order of ``itertools.combinations`` (one array from a
    numpy ``Generator``, the same numbers one call at a time would give).
    ``reduced=True`` returns the same CDG transitively reduced, reduced on the
    positions of ``order`` before any CDG is built (the costly part of the synthetic oracle).

    Examples
    --------
    >>> g = artificial_cdg(["a", "b", "c"], 1.0, random.Random(0))
    >>> g.transitive_reduction().edges
    (('a', 'b'), ('b', 'c'))
    >>> artificial_cdg(["a", "b", "c"], 1.0, random.Random(0), reduced=True).edges
    (('a', 'b'), ('b', 'c'))
    >>> artificial_cdg(["a", "b", "c"], 0.0, random.Random(0)).edges
    ()
    """
    if not 0.0 <= keep_probability <= 1.0:
        raise InputError(f"the keep probability must lie in [0, 1], got {keep_probability!r}")
    order = tuple(order)
    n = len(order)
    pairs = n * (n - 1) // 2
    if isinstance(rng, np.random.Generator):
        kept = rng.random(pairs) < keep_probability
    else:
        kept = np.array([rng.random() < keep_probability for _ in range(pairs)], dtype=bool)
    if not reduced:
        return CDG(order, [pair for pair, keep in zip(combinations(order, 2), kept.tolist()) if keep])
    chosen = [pair for pair, keep in zip(combinations(range(n), 2), kept.tolist()) if keep]
    edges = sorted(transitive_reduction(n, chosen))  # on positions: no CDG to build and validate first
    return CDG(order, [(order[a], order[b]) for a, b in edges])
