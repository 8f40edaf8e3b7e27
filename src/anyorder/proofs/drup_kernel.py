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
conflict at level 0, the clause falsified at level 0]``; ``reason[v]`` is the
clause that implied variable ``v`` (-1 for an assumption).  The same loop
checks a proof and, given room for hints, elaborates it into LRAT: for each
lemma the clauses its reverse unit propagation used, in the order they
became unit, ending with the falsified one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TRAIL, HEAD, LEVEL0, CONFLICT, CONFLICT_CLAUSE = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True)
def _propagate(lits, start, length, deleted, value, trail, whead, wnext, state, reason):  # pragma: no cover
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
                return cid
            value[other] = 1
            reason[other >> 1] = cid
            trail[tl] = other
            tl += 1
            prev = node
            node = nxt
    state[TRAIL] = tl
    state[HEAD] = head
    return -1


@njit(cache=True, nogil=True)
def _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state, reason):  # pragma: no cover
    n = length[cid]
    if n == 0:
        state[CONFLICT] = 1
        state[CONFLICT_CLAUSE] = cid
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
        state[CONFLICT_CLAUSE] = cid
    elif value[first] == 0 and (n == 1 or value[lits[s + 1] ^ 1]):
        value[first] = 1
        reason[first >> 1] = cid
        trail[state[TRAIL]] = first
        state[TRAIL] += 1
        conflict = _propagate(lits, start, length, deleted, value, trail, whead, wnext, state, reason)
        if conflict >= 0:
            state[CONFLICT] = 1
            state[CONFLICT_CLAUSE] = conflict
        state[LEVEL0] = state[TRAIL]


@njit(cache=True, nogil=True)
def _falsify(cid, lits, start, length, deleted, value, trail, whead, wnext, state, reason):  # pragma: no cover
    """Assume every literal of clause ``cid`` false and propagate, leaving the trail for analysis.

    Returns the falsified clause (-1: none, the clause is not RUP); a literal
    of the clause already true at level 0 makes its reason the falsified clause.
    """
    s = start[cid]
    for t in range(s, s + length[cid]):
        x = lits[t]
        if value[x]:
            return reason[x >> 1]  # satisfied at level 0: its reason clashes with the assumption
        if value[x ^ 1] == 0:
            value[x ^ 1] = 1
            reason[x >> 1] = -1
            trail[state[TRAIL]] = x ^ 1
            state[TRAIL] += 1
    return _propagate(lits, start, length, deleted, value, trail, whead, wnext, state, reason)


@njit(cache=True, nogil=True)
def _undo(value, trail, state):  # pragma: no cover - compiled
    level0 = state[LEVEL0]
    for i in range(level0, state[TRAIL]):
        value[trail[i]] = 0
    state[TRAIL] = level0
    state[HEAD] = level0


@njit(cache=True, nogil=True)
def _explain(conflict, skip, lits, start, length, trail, state, reason, seen, stack, order, out, used):
    """Append to ``out`` (from ``used``) the reason clauses behind the falsified clause ``conflict``, in trail
    order, then ``conflict`` itself; the new length of ``out`` (-1 when it is too short)."""  # pragma: no cover
    top = 0
    count = 0
    if skip >= 0:
        seen[skip] = 1
        order[count] = skip
        count += 1
    # Mark the variables of the conflict, then of the reason of each marked variable that has one.
    c = conflict
    while c >= 0:
        s = start[c]
        for t in range(s, s + length[c]):
            v = lits[t] >> 1
            if not seen[v]:
                seen[v] = 1
                stack[top] = v
                top += 1
                order[count] = v
                count += 1
        c = -1
        while top > 0 and c < 0:
            top -= 1
            c = reason[stack[top]]
    # Reasons in the order their literals were assigned (positions on the trail).
    n = 0
    for i in range(state[TRAIL]):
        v = trail[i] >> 1
        if seen[v] and v != skip and reason[v] >= 0:
            if used + n >= len(out) - 1:
                n = -1
                break
            out[used + n] = reason[v]
            n += 1
    for i in range(count):
        seen[order[i]] = 0
    if n < 0:
        return -1
    out[used + n] = conflict
    return used + n + 1


@njit(cache=True, nogil=True)
def explain_final(conflict, lits, start, length, trail, state, reason, seen, stack, order, out):  # pragma: no cover
    """The hints of the empty clause when the formula alone propagates to ``conflict``; their count."""
    return _explain(conflict, -1, lits, start, length, trail, state, reason, seen, stack, order, out, 0)


@njit(cache=True, nogil=True)
def add_formula(count, lits, start, length, deleted, value, trail, whead, wnext, state, reason):  # pragma: no cover
    """Add clauses ``0 .. count - 1`` (the formula)."""
    for cid in range(count):
        if length[cid] >= 0:  # -1 marks a tautology, left out
            _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state, reason)


@njit(cache=True, nogil=True)
def run_ops(first, last, kind, target, lits, start, length, deleted, value, trail, whead, wnext, state, reason,
            seen, stack, order, hints, hint_end, used):  # pragma: no cover - compiled
    """Apply proof operations ``first .. last - 1``; the index where it stopped, why, and the hints used.

    ``kind[op]`` is 0 for a lemma (clause ``target[op]``) and 1 for a deletion
    (of clause ``target[op]``, -1 when it names no clause).  Returns
    ``(op, code, used)``: code 0 after the last operation, 1 when lemma ``op``
    closed the refutation, 2 when lemma ``op`` is not RUP, 3 when ``hints``
    is full (lemma ``op`` not yet applied).  With a non-empty ``hints``, each
    lemma's antecedents (LRAT hints, clause ids from 0) are appended there and
    ``hint_end[op]`` marks where they end; when lemma ``op`` closes the
    refutation, the hints of the empty clause follow its own, up to ``used``.
    """
    record = len(hints) > 0
    for op in range(first, last):
        cid = target[op]
        if kind[op] == 1:
            if cid >= 0:
                deleted[cid] = 1
            hint_end[op] = used
            continue
        if length[cid] < 0:  # a tautology: implied, and constrains nothing
            hint_end[op] = used
            continue
        conflict = _falsify(cid, lits, start, length, deleted, value, trail, whead, wnext, state, reason)
        if conflict < 0:
            _undo(value, trail, state)
            return op, 2, used
        if record:
            skip = -1  # a literal of the lemma true at level 0: the falsified clause is its reason
            for t in range(start[cid], start[cid] + length[cid]):
                if value[lits[t]] and reason[lits[t] >> 1] == conflict:
                    skip = lits[t] >> 1
            done = _explain(conflict, skip, lits, start, length, trail, state, reason, seen, stack, order, hints,
                            used)
            if done < 0:
                _undo(value, trail, state)
                return op, 3, used
            used = done
        _undo(value, trail, state)
        hint_end[op] = used
        _add(cid, lits, start, length, deleted, value, trail, whead, wnext, state, reason)
        if state[CONFLICT]:
            if record:
                done = _explain(state[CONFLICT_CLAUSE], -1, lits, start, length, trail, state, reason, seen, stack,
                                order, hints, used)
                if done < 0:
                    return op, 3, used  # hint_end[op] stays, but the lemma is in: the caller starts afresh
                used = done
            return op, 1, used
    return last, 0, used


def new_state(num_literals: int, num_clauses: int, total_literals: int) -> dict[str, np.ndarray]:
    """Empty arrays for a database of this size."""
    return {
        "deleted": np.zeros(num_clauses, dtype=np.uint8),
        "value": np.zeros(num_literals, dtype=np.uint8),
        "trail": np.zeros(num_literals // 2 + 2, dtype=np.int64),
        "whead": np.full(num_literals, -1, dtype=np.int64),
        "wnext": np.full(2 * num_clauses, -1, dtype=np.int64),
        "state": np.zeros(5, dtype=np.int64),
        "reason": np.full(num_literals // 2, -1, dtype=np.int64),
        "seen": np.zeros(num_literals // 2, dtype=np.uint8),
        "stack": np.zeros(num_literals // 2 + 1, dtype=np.int64),
        "order": np.zeros(num_literals // 2 + 1, dtype=np.int64),
    }


@njit(cache=True, nogil=True)
def check_lrat_steps(lits, start, length, slot, ids, hint_start, hint_end, hints, value, trail):  # pragma: no cover
    """Check LRAT additions in order; ``(step, code)``: code 0 all verified, else the first failing step and why.

    Clause ``slot[id]`` holds the literals of clause ``id`` (-1: none yet).
    Step k adds clause ``ids[k]`` (stored at slot ``first_lemma_slot + k``,
    already in ``lits``): its literals are assumed false, each hint must then
    be unit (its one unassigned literal is assumed true) until one is falsified.
    Codes: 1 an id not larger than every earlier one, 2 a hint naming no
    clause, 3 a hint neither unit nor falsified, 4 the hints end without a
    falsified clause.
    """
    first_slot = len(start) - len(ids)
    top = 0
    for k in range(len(slot)):
        if slot[k] >= 0 and k > top:
            top = k
    for k in range(len(ids)):
        cid = ids[k]
        if cid <= top:
            return k, 1
        own = first_slot + k
        tl = 0
        s = start[own]
        for t in range(s, s + length[own]):
            x = lits[t]
            if value[x ^ 1] == 0 and value[x] == 0:
                value[x ^ 1] = 1
                trail[tl] = x ^ 1
                tl += 1
        code = 4
        for h in range(hint_start[k], hint_end[k]):
            hid = hints[h]
            if hid <= 0 or hid >= len(slot) or slot[hid] < 0:
                code = 2
                break
            c = slot[hid]
            free = -1
            count = 0
            satisfied = False
            for t in range(start[c], start[c] + length[c]):
                x = lits[t]
                if value[x]:
                    satisfied = True
                    break
                if value[x ^ 1] == 0 and x != free:
                    count += 1
                    free = x
            if satisfied or count > 1:
                code = 3
                break
            if count == 0:
                code = 0
                break
            value[free] = 1
            trail[tl] = free
            tl += 1
        for i in range(tl):
            value[trail[i]] = 0
        if code != 0:
            return k, code
        slot[cid] = own
        top = cid
    return len(ids), 0
