"""k-buffered coverage as a chain of arrival sets: one clause per plan (small item counts).

The greedy buffer of a plan after some arrivals depends only on the *set* A of
items arrived so far, not on their order: it holds the arrived items with an
unarrived ancestor, ``B(A) = {v in A : anc(v) not a subset of A}``.  An
arrival order is the chain of its prefix sets ``A_1 < A_2 < ... < A_{n-1}``
(one set of each size), and it overflows a plan's k-buffer iff some ``A_t``
has ``|B(A_t)| > k``.  One arrival changes ``|B|`` by at most +1 (the arriving
item may join the buffer; any number may leave it), so a chain that overflows
passes through a set with ``|B(A)| = k + 1`` exactly.  Hence:

``set(A)`` for every proper non-empty subset A of the items (variable: the bit mask A)
    A is a prefix set of the arrival order: at least one set of each size.
``in(v, t)`` for every item v and ``t = 1 .. n - 1`` (variables ``2^n .. 2^n - 1 + n (n - 1)``)
    v is among the first t arrivals: ``in(v, t) -> in(v, t + 1)``, and
    ``set(A) -> in(v, |A|)`` for v in A, ``set(A) -> -in(v, |A|)`` for v not
    in A.  These binary clauses make the chosen sets a chain of one set per
    size (two sets of one size disagree on some ``in(v, t)``, and the
    monotone ``in`` orders the sizes), and they propagate in both directions:
    choosing one set A falsifies every set that is not a subset or a superset
    of A, and one ``in`` literal falsifies every set of its size and beyond
    (or below) that disagrees with it.  With them a plan's clause below
    becomes unit or false as soon as the chain so far leaves it one set or
    none it can still pass through.
plan i
    one clause ``OR set(A)`` over the sets where its buffer can *first*
    overflow: ``|B_i(A)| = k + 1`` and ``|B_i(A - v)| <= k`` for some v in A
    (the chain's set before A); empty when the plan never overflows (then the
    formula is unsatisfiable: the plan covers every order).

Before the ``in`` variables the chain was kept by exactly-one per size
(sequential counters), ``set(A) -> OR set(A - v)`` and ``set(A) -> OR set(A +
v)``, and arrival positions ``at(v, t)`` linked to the sets; choosing a set
then propagated little beyond its neighbours, and the NDOP runs of
``benchmarks/fig14_sessions.py`` at Buf 2 and Buf 3 took 4 to 10 times as long
(``docs/encodings.md``, "Coverage sessions").

Sizes (n items, m plans): ``2^n - 2`` set and ``n (n - 1)`` arrival
variables, about ``n 2^n`` binary clauses, one clause per size, and m plan clauses of at most ``2^n`` literals each; no per-plan
variables.  The time-indexed formula of
:mod:`anyorder.encodings.buffered` needs about ``n^2 (k + 2)`` variables per plan,
which a solver must assign at every call, so beyond some hundred plans this one
is smaller; it is exponential in n and meant for small item counts
(:data:`MAX_SET_ITEMS`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pysat.formula import IDPool

from anyorder.model import CDG, ItemId

MAX_SET_ITEMS = 14


def ancestor_masks(items: Sequence[ItemId], cdg: CDG) -> list[int]:
    """Per item of ``items`` (in that order), the mask of its ancestors in ``cdg`` (bit i = ``items[i]``).

    The CDG's own masks (:attr:`~anyorder.model.CDG.ancestor_masks`, over its item order), renumbered.

    Examples
    --------
    >>> ancestor_masks(("a", "b", "c"), CDG(("c", "b", "a"), [("a", "b"), ("b", "c")]))
    [0, 1, 3]
    """
    own = cdg.ancestor_masks
    if tuple(items) == tuple(cdg.items):
        return [own[v] for v in items]
    index = {v: i for i, v in enumerate(items)}
    bits = [1 << index[u] for u in cdg.items]
    out = []
    for v in items:
        mask, renumbered = own[v], 0
        while mask:
            low = mask & -mask
            renumbered |= bits[low.bit_length() - 1]
            mask ^= low
        out.append(renumbered)
    return out


def blocked_counts(ancestors: Sequence[int], n: int) -> np.ndarray:
    """``out[A]``: how many items of the set A (a bit mask over ``n`` items) have an ancestor outside A.

    Examples
    --------
    >>> blocked_counts([0, 1, 1], 3).tolist()  # item 0 before items 1 and 2
    [0, 0, 1, 0, 1, 0, 2, 0]
    """
    sets = np.arange(1 << n, dtype=np.int64)
    out = np.zeros(1 << n, dtype=np.int8)
    for v, anc in enumerate(ancestors):
        if anc:
            out += (((sets >> v) & 1) & ((sets & anc) != anc)).astype(np.int8)
    return out


class SetChainCnf:
    """The formula of the module docstring, built a plan at a time (for a live solver).

    Same interface as :class:`anyorder.encodings.buffered.BufferedCnf`:
    ``base`` clauses, ``plan_block(i, cdg) -> (clauses, selectors)``, ``decode``.

    Parameters
    ----------
    items : sequence of str
        The item ids (at most :data:`MAX_SET_ITEMS`).
    k : int
        Buffer capacity.

    Examples
    --------
    >>> from pysat.solvers import Solver
    >>> items = ("a", "b", "c")
    >>> cnf = SetChainCnf(items, 1)
    >>> _, selectors = cnf.plan_block(0, CDG(items, [("a", "b"), ("a", "c")]))
    >>> with Solver(name="cadical195", bootstrap_with=cnf.base + [selectors]) as s:
    ...     s.solve(), cnf.decode(s.get_model())[2]  # b and c must both wait for a
    (True, 'a')
    """

    def __init__(self, items: Sequence[ItemId], k: int) -> None:
        self.items = tuple(items)
        self.k = k
        n = len(self.items)
        if n > MAX_SET_ITEMS:
            raise ValueError(f"the set-chain formula holds at most {MAX_SET_ITEMS} items")
        full = (1 << n) - 1
        # the variable of set A is A itself (masks 1 .. 2^n - 2), then in(v, t)
        self._var = np.zeros(1 << n, dtype=np.int64)
        self._var[1:full] = np.arange(1, full)

        def arrived(v: int, t: int) -> int:  # in(v, t): item v among the first t arrivals, 1 <= t <= n - 1
            return full + v * (n - 1) + t - 1

        top = full - 1 + n * (n - 1)
        levels: list[list[int]] = [[] for _ in range(n + 1)]
        for a in range(1, full):
            levels[a.bit_count()].append(a)
        base: list[list[int]] = [levels[size] for size in range(1, n)]
        for v in range(n):
            for t in range(1, n - 1):
                base.append([-arrived(v, t), arrived(v, t + 1)])
        for a in range(1, full):
            t = a.bit_count()
            for v in range(n):
                base.append([-a, arrived(v, t) if a >> v & 1 else -arrived(v, t)])
        self.base = base
        self.pool = IDPool(start_from=top + 1)  # further variables (guards) come after these

    def plan_block(self, i: int, g: CDG) -> tuple[list[list[int]], list[int]]:
        """No clauses of its own; the selectors are the sets where plan ``i``'s buffer first overflows."""
        return [], self.selectors(blocked_counts(ancestor_masks(self.items, g), len(self.items)))

    def selectors(self, counts: np.ndarray) -> list[int]:
        """The variables of the sets where a plan's buffer can first overflow, given its :func:`blocked_counts`.

        A set A with ``counts[A] = k + 1`` and an item v in A with
        ``counts[A - v] <= k`` (the arrival of v made the buffer overflow).
        """
        n, k = len(self.items), self.k
        sets = np.arange(1 << n, dtype=np.int64)
        first = np.zeros(1 << n, dtype=bool)
        for v in range(n):
            bit = 1 << v
            first |= ((sets & bit) != 0) & (counts[sets ^ bit] <= k)
        first &= counts == k + 1
        first[0] = first[-1] = False
        return self._var[np.flatnonzero(first)].tolist()

    def decode(self, model: Sequence[int]) -> tuple[ItemId, ...]:
        """The arrival order of a model (its chain of prefix sets)."""
        n = len(self.items)
        full = (1 << n) - 1
        chain = sorted((lit for lit in model[: max(full - 1, 0)] if lit > 0), key=int.bit_count)
        order: list[ItemId] = []
        seen = 0
        for a in [*chain, full]:
            new = a & ~seen
            if new.bit_count() != 1 or a & seen != seen:
                raise ValueError("the model's prefix sets do not form a chain")
            order.append(self.items[new.bit_length() - 1])
            seen = a
        return tuple(order)
