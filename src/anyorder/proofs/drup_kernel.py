"""The DRUP checker's inner loop, compiled with numba: the same algorithm as the reference in :mod:`.drup`.

Clauses live in one flat array of coded literals (``2|l| + (l < 0)``), the
formula first, then every lemma of the proof in order, each clause sorted and
without repeated literals.  Each clause of two or more literals has two watch
nodes (``2 cid`` and ``2 cid + 1``) kept in singly linked lists, one list per
literal; a node moves to another literal's list when its clause finds a new
watch, and the nodes of deleted clauses are unlinked when met.  The state
between calls is all in arrays, so a long proof is checked in slices and the
caller can stop between two (a time limit).

``state`` holds ``[trail length, propagation head, level-0 trail length,
conflict at level 0]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TRAIL, HEAD, LEVEL0, CONFLICT = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def _propagate(lits, start, length, deleted, value, trail, whead, wnext, state):  # pragma: no cover - compiled
    tl = state[TRAIL]
    head = state[HEAD]
    while head < tl:
        false_lit = trail[head] ^ 1
        head += 1
        prev = -1
        node = whead[false_lit]
        while node != -1:
            nxt = wnext[node]
            cid = node >> 1
            if deleted[cid]:
                if prev == -1:
                    whead[false_lit] = nxt
                else:
                    wnext[prev] = nxt
                node = nxt
                continue
            s = start[cid]
            if lits[s] == false_lit:
                lits[s] = lits[s + 1]
                lits[s + 1] = false_lit
            other = lits[s]
            if value[other]:
                prev = node
                node = nxt
                continue
            moved = False
            for t in range(s + 2, s + length[cid]):
                cand = lits[t]
                if value[cand ^ 1] == 0:
                    lits[s + 1] = cand
                    lits[t] = false_lit
                    if prev == -1:
                        whead[false_lit] = nxt
                    else:
                        wnext[prev] = nxt
                    wnext[node] = whead[cand]
                    whead[cand] = node
                    moved = True
                    break
            if moved:
                node = nxt
                continue
            if value[other ^ 1]:
                state[TRAIL] = tl
                state[HEAD] = head
                return True
            value[other] = 1
            trail[tl] = other
            tl += 1
            prev = node
            node = nxt
    state[TRAIL] = tl
    state[HEAD] = head
    return False


@njit(cache=True, nogil=True)
def _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state):  # pragma: no cover - compiled
    n = length[cid]
    if n == 0:
        state[CONFLICT] = 1
    if state[CONFLICT]:
        return
    s = start[cid]
    k = s
    for t in range(s, s + n):  # literals not false first, so the watches obey the invariant
        if value[lits[t] ^ 1] == 0:
            x = lits[k]
            lits[k] = lits[t]
            lits[t] = x
            k += 1
    if n >= 2:
        for slot in range(2):
            node = 2 * cid + slot
            lit = lits[s + slot]
            wnext[node] = whead[lit]
            whead[lit] = node
    first = lits[s]
    if value[first ^ 1]:
        state[CONFLICT] = 1
    elif value[first] == 0 and (n == 1 or value[lits[s + 1] ^ 1]):
        value[first] = 1
        trail[state[TRAIL]] = first
        state[TRAIL] += 1
        if _propagate(lits, start, length, deleted, value, trail, whead, wnext, state):
            state[CONFLICT] = 1
        state[LEVEL0] = state[TRAIL]


@njit(cache=True, nogil=True)
def _implied(cid, lits, start, length, deleted, value, trail, whead, wnext, state):  # pragma: no cover - compiled
    s = start[cid]
    conflict = False
    for t in range(s, s + length[cid]):
        x = lits[t]
        if value[x]:
            conflict = True  # satisfied at level 0
            break
        if value[x ^ 1] == 0:
            value[x ^ 1] = 1
            trail[state[TRAIL]] = x ^ 1
            state[TRAIL] += 1
    if not conflict:
        conflict = _propagate(lits, start, length, deleted, value, trail, whead, wnext, state)
    level0 = state[LEVEL0]
    for i in range(level0, state[TRAIL]):
        value[trail[i]] = 0
    state[TRAIL] = level0
    state[HEAD] = level0
    return conflict


@njit(cache=True, nogil=True)
def add_formula(count, lits, start, length, deleted, value, trail, whead, wnext, state):  # pragma: no cover
    """Add clauses ``0 .. count - 1`` (the formula)."""
    for cid in range(count):
        if length[cid] >= 0:  # -1 marks a tautology, left out
            _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state)


@njit(cache=True, nogil=True)
def run_ops(first, last, kind, target, lits, start, length, deleted, value, trail, whead, wnext,
            state):  # pragma: no cover - compiled
    """Apply proof operations ``first .. last - 1``; the index where it stopped and why.

    ``kind[op]`` is 0 for a lemma (clause ``target[op]``) and 1 for a deletion
    (of clause ``target[op]``, -1 when it names no clause).  Returns
    ``(op, 0)`` after the last operation, ``(op, 1)`` when lemma ``op`` closed
    the refutation, ``(op, 2)`` when lemma ``op`` is not RUP.
    """
    for op in range(first, last):
        cid = target[op]
        if kind[op] == 1:
            if cid >= 0:
                deleted[cid] = 1
            continue
        if length[cid] < 0:  # a tautology: implied, and constrains nothing
            continue
        if not _implied(cid, lits, start, length, deleted, value, trail, whead, wnext, state):
            return op, 2
        _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state)
        if state[CONFLICT]:
            return op, 1
    return last, 0


def new_state(num_literals: int, num_clauses: int, total_literals: int) -> dict[str, np.ndarray]:
    """Empty arrays for a database of this size."""
    return {
        "deleted": np.zeros(num_clauses, dtype=np.uint8),
        "value": np.zeros(num_literals, dtype=np.uint8),
        "trail": np.zeros(num_literals // 2 + 2, dtype=np.int64),
        "whead": np.full(num_literals, -1, dtype=np.int64),
        "wnext": np.full(2 * num_clauses, -1, dtype=np.int64),
        "state": np.zeros(4, dtype=np.int64),
    }
