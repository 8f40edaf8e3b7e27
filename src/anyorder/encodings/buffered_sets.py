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
    A is a prefix set of the arrival order: exactly one set of each size,
    ``set(A) -> OR_{v in A} set(A - v)`` (size >= 2) and
    ``set(A) -> OR_{v not in A} set(A + v)`` (size <= n - 2), which makes the
    chosen sets a chain; exactly-one per size by a sequential counter.
``at(v, t)``, the positions (variables ``2^n .. 2^n - 1 + n^2``)
    v arrives t-th: a permutation (exactly one per item and per position), linked
    to the chain by ``set(A) and at(v, |A| + 1) <-> set(A) and set(A + v)``
    (the empty and the full set hold).  Redundant, but with them a choice of
    positions propagates the whole chain and back, which measured about 1.4
    times faster on the NDOP runs of ``benchmarks/fig14_sessions.py``.
plan i
    one clause ``OR set(A)`` over the sets where its buffer can *first*
    overflow: ``|B_i(A)| = k + 1`` and ``|B_i(A - v)| <= k`` for some v in A
    (the chain's set before A); empty when the plan never overflows (then the
    formula is unsatisfiable: the plan covers every order).

Sizes (n items, m plans): ``2^n - 2`` set and ``n^2`` position variables plus
about as many counter auxiliaries, about ``4 n 2^n`` literals of chain and
link clauses, and m plan clauses of at most ``2^n`` literals each; no per-plan
variables.  The time-indexed formula of
:mod:`anyorder.encodings.buffered` needs about ``n^2 (k + 2)`` variables per plan,
which a solver must assign at every call, so beyond some hundred plans this one
is smaller; it is exponential in n and meant for small item counts
(:data:`MAX_SET_ITEMS`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pysat.card import CardEnc, EncType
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
        # the variable of set A is A itself (masks 1 .. 2^n - 2), then the positions, then the counters' auxiliaries
        self._var = np.zeros(1 << n, dtype=np.int64)
        self._var[1:full] = np.arange(1, full)

        def at(v: int, t: int) -> int:  # item v arrives t-th (1-based)
            return full + v * n + t - 1

        top = full - 1 + n * n
        base: list[list[int]] = []

        def exactly_one(lits: list[int]) -> None:
            nonlocal top
            base.append(lits)
            if len(lits) > 1:
                amo = CardEnc.atmost(lits, 1, top_id=top, encoding=EncType.seqcounter)
                top = max(top, amo.nv)
                base.extend(amo.clauses)

        levels: list[list[int]] = [[] for _ in range(n + 1)]
        for a in range(1, full):
            levels[a.bit_count()].append(a)
        for size in range(1, n):
            exactly_one(levels[size])
            for a in levels[size]:
                if size >= 2:
                    base.append([-a] + [a & ~(1 << v) for v in range(n) if a >> v & 1])
                if size <= n - 2:
                    base.append([-a] + [a | (1 << v) for v in range(n) if not a >> v & 1])
        for v in range(n):
            exactly_one([at(v, t) for t in range(1, n + 1)])
        for t in range(1, n + 1):
            exactly_one([at(v, t) for v in range(n)])
        for a in range(full):  # set(A) and v arriving next <-> set(A + v); the empty and the full set always hold
            head = [-a] if a else []
            t = a.bit_count() + 1
            for v in range(n):
                b = a | (1 << v)
                if b == a:
                    continue
                if b != full:
                    base.append([*head, -at(v, t), b])
                    base.append([*head, -b, at(v, t)])
                else:
                    base.append([*head, at(v, t)])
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
