"""The DRUP checker: generated proofs pass, mutated ones fail exactly when a naive reference says so."""

from __future__ import annotations

import random
from collections import Counter
from itertools import combinations, permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pysat.solvers import Solver

from anyorder.certify.proofgen import drup_proof_of_coverage
from anyorder.errors import Infeasible, InputError
from anyorder.model import CDG
from anyorder.proofs.canonical import BUFFER_CNF, PLAIN_CNF, canonical_cnf
from anyorder.proofs.coverage_check import check_coverage_proof
from anyorder.proofs.drup import check_drup, check_drup_reference, check_lrat, elaborate_lrat, parse_drup_line

NAMES = "abcdefg"


# --- a naive reference: unit propagation from scratch for every lemma ----------------


def closure(clauses, assumed):
    """Unit propagation from the ``assumed`` literals: (conflict, every implied literal)."""
    value = {}
    for lit in assumed:
        if value.get(abs(lit), lit > 0) != (lit > 0):
            return True, set()
        value[abs(lit)] = lit > 0
    changed = True
    while changed:
        changed = False
        for c in clauses:
            free = []
            for lit in c:
                v = value.get(abs(lit))
                if v is None:
                    free.append(lit)
                elif v == (lit > 0):
                    break
            else:
                if not free:
                    return True, set()
                if len(free) == 1:
                    value[abs(free[0])] = free[0] > 0
                    changed = True
    return False, {v if b else -v for v, b in value.items()}


def reference_verdict(formula, proof):
    """(valid, first failing line or None), by the textbook definition.

    Level-0 literals, once implied, stay (deletions remove clauses only).
    """
    db = Counter(tuple(sorted(set(c))) for c in formula)
    conflict, level0 = closure(list(db.elements()), [])
    if conflict:
        return True, None
    for number, text in enumerate(proof, start=1):
        words = text.split()
        if not words or words[0] == "c":
            continue
        if words[0] == "d":
            key = tuple(sorted(set(int(w) for w in words[1:-1])))
            if db[key]:
                db[key] -= 1
            continue
        lemma = [int(w) for w in words[:-1]]
        if not closure(list(db.elements()), [*level0, *(-x for x in lemma)])[0]:
            return False, number
        db[tuple(sorted(set(lemma)))] += 1
        conflict, level0 = closure(list(db.elements()), level0)
        if conflict:
            return True, None
    return False, None


def verdict(formula, proof):
    r = check_drup(formula, proof)
    assert r == check_drup_reference(formula, proof)  # the compiled checker and the plain-Python one agree
    return r.valid, r.line


# --- instances ----------------------------------------------------------------------


def books(n):
    items = tuple(NAMES[:n])
    return items, [CDG(items, [(j, i) for j in items if j != i]) for i in items]


@st.composite
def covered_instances(draw, max_n: int = 6):
    """Random DAG sets made covered by adding, for every uncovered order, a CDG sharing a few of its pairs."""
    n = draw(st.integers(2, max_n))
    items = tuple(NAMES[:n])
    rng = random.Random(draw(st.integers(0, 10**6)))
    cdgs = []
    for _ in range(draw(st.integers(1, 4))):
        perm = list(items)
        rng.shuffle(perm)
        pairs = list(combinations(perm, 2))
        cdgs.append(CDG(items, rng.sample(pairs, min(len(pairs), rng.randint(1, 3)))))
    for order in permutations(items):
        if not any(all(order.index(u) < order.index(v) for u, v in g.edges) for g in cdgs):
            pairs = list(combinations(order, 2))
            cdgs.append(CDG(items, rng.sample(pairs, min(len(pairs), rng.randint(1, 3)))))
    return items, cdgs


# --- generated proofs check ---------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(covered_instances(), st.sampled_from(["cadical195", "glucose4", "lingeling"]))
def test_generated_proofs_of_covered_instances_check(case, solver):
    items, cdgs = case
    name, lines = drup_proof_of_coverage(items, cdgs, solver=solver)
    assert name == PLAIN_CNF and lines[-1] == "0"
    cnf = canonical_cnf(items, cdgs)
    assert check_drup(cnf.clauses, lines).valid
    assert reference_verdict(cnf.clauses, lines) == (True, None)
    assert check_coverage_proof(items, cdgs, {"kind": "drup", "cnf": name, "lines": lines}) == []
    # Its LRAT elaboration checks in linear time; every hint dropped from a line breaks it.
    lrat = elaborate_lrat(cnf.clauses, lines)
    assert check_lrat(cnf.clauses, lrat).valid and lrat[-1].split()[1] == "0"
    assert check_coverage_proof(items, cdgs, {"kind": "drup", "cnf": name, "lines": [], "lrat": lrat}) == []
    for k, line in enumerate(lrat):
        words = line.split()
        if words[-2] != "0":
            broken = lrat[:k] + [" ".join(words[:-2] + ["0"])] + lrat[k + 1:]
            assert not check_lrat(cnf.clauses, broken).valid


@settings(max_examples=40, deadline=None)
@given(covered_instances(max_n=5), st.integers(1, 2))
def test_generated_buffer_proofs_check(case, k):
    items, cdgs = case  # covered without a buffer, so covered with one
    name, lines = drup_proof_of_coverage(items, cdgs, buffer=k)
    assert name == BUFFER_CNF
    assert check_coverage_proof(items, cdgs, {"kind": "drup", "cnf": name, "lines": lines}, buffer=k) == []


def test_an_uncovered_instance_has_no_proof():
    items = ("a", "b", "c")
    with pytest.raises(Infeasible) as info:
        drup_proof_of_coverage(items, [[("a", "b")], [("b", "c")]])
    assert info.value.counterexample == ("c", "b", "a")
    with pytest.raises(Infeasible):
        drup_proof_of_coverage(items, [[("a", "b"), ("a", "c")]], buffer=1)
    assert drup_proof_of_coverage(items, [[("a", "b"), ("a", "c")]], buffer=2) == (BUFFER_CNF, ["0"])


# --- mutations ----------------------------------------------------------------------


def lemma_positions(lines):
    return [i for i, line in enumerate(lines) if line.split() and line.split()[0] not in ("d", "c")]


@settings(max_examples=40, deadline=None)
@given(covered_instances(max_n=5), st.integers(0, 10**6))
def test_mutated_proofs_fail_exactly_when_the_reference_says_so(case, seed):
    items, cdgs = case
    cnf = canonical_cnf(items, cdgs)
    _, lines = drup_proof_of_coverage(items, cdgs)
    rng = random.Random(seed)
    for _ in range(6):
        mutated = list(lines)
        kind = rng.choice(["flip", "drop", "delete-clause", "drop-lemma-kept-deletions"])
        lemmas = lemma_positions(mutated)
        if kind == "flip" and lemmas:
            i = rng.choice(lemmas)
            lits = mutated[i].split()[:-1]
            if lits:
                j = rng.randrange(len(lits))
                lits[j] = str(-int(lits[j]))
                mutated[i] = " ".join([*lits, "0"])
        elif kind == "drop" and mutated:
            del mutated[rng.randrange(len(mutated))]
        elif kind == "delete-clause":
            clause = rng.choice([c for c in cnf.clauses if c] or [(1,)])
            mutated.insert(rng.randrange(len(mutated) + 1), " ".join(["d", *map(str, clause), "0"]))
        elif lemmas:
            del mutated[rng.choice(lemmas)]
        assert verdict(cnf.clauses, mutated) == reference_verdict(cnf.clauses, mutated), kind


def test_every_single_line_removal_agrees_with_the_reference_and_some_fail():
    items, cdgs = books(5)
    cnf = canonical_cnf(items, cdgs)
    _, lines = drup_proof_of_coverage(items, cdgs)
    rejected = 0
    for i in range(len(lines)):
        mutated = lines[:i] + lines[i + 1 :]
        got = verdict(cnf.clauses, mutated)
        assert got == reference_verdict(cnf.clauses, mutated), i
        rejected += not got[0]
    assert rejected > 0


def test_a_flipped_literal_is_rejected_at_its_line():
    formula = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
    assert check_drup(formula, ["2 0", "0"]).valid
    r = check_drup(formula, ["3 0", "0"])
    assert (r.valid, r.line) == (False, 1)
    items, cdgs = books(5)
    cnf = canonical_cnf(items, cdgs)
    _, lines = drup_proof_of_coverage(items, cdgs)
    flipped = 0
    for i in lemma_positions(lines):
        lits = lines[i].split()[:-1]
        if not lits:
            continue
        mutated = list(lines)
        mutated[i] = " ".join([str(-int(lits[0])), *lits[1:], "0"])
        expect = reference_verdict(cnf.clauses, mutated)
        assert verdict(cnf.clauses, mutated) == expect
        flipped += expect == (False, i + 1)
    assert flipped > 0


def test_a_deletion_needed_later_breaks_the_proof():
    formula = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
    r = check_drup(formula, ["d -1 2 0", "2 0", "0"])
    assert (r.valid, r.line) == (False, 2)
    # Deleted clauses are gone, but literals implied at level 0 stay implied.
    formula = [[1], [-1, 2], [-2, 3, 4], [-2, 3, -4], [-2, -3, 4], [-2, -3, -4]]
    assert check_drup(formula, ["3 0"]).valid
    assert check_drup(formula, ["d 1 0", "d -1 2 0", "3 0"]).valid
    assert reference_verdict(formula, ["d 1 0", "d -1 2 0", "3 0"]) == (True, None)
    for proof, line in ((["d -2 3 4 0", "3 0"], 2), (["d -2 3 -4 0", "-3 0", "0"], 3)):
        r = check_drup(formula, proof)
        assert (r.valid, r.line) == reference_verdict(formula, proof) == (False, line), proof


def test_an_empty_proof_and_the_proof_of_another_instance_are_rejected():
    items = tuple("abcde")
    cdgs = books(5)[1] + [CDG(items, [("a", "b"), ("c", "d")])]
    name, lines = drup_proof_of_coverage(items, cdgs)
    proof = {"kind": "drup", "cnf": name, "lines": lines}
    assert check_coverage_proof(items, cdgs, proof) == []
    assert check_coverage_proof(items, cdgs, {**proof, "lines": []}) != []
    # Another covered instance: its CNF is different, the proof does not fit.
    other = [CDG(items, [(i, j) for j in items if j != i]) for i in items]
    assert canonical_cnf(items, other).clauses != canonical_cnf(items, cdgs).clauses
    assert check_coverage_proof(items, other, proof) != []
    # A CDG removed from the claim makes it uncovered: no proof can pass.
    assert check_coverage_proof(items, cdgs[1:], proof) != []


def test_a_proof_for_another_item_order_is_rejected():
    # Ten two-edge CDGs, one per order left uncovered so far; no symmetry maps the
    # formula for one item order onto the formula for the reversed order.
    edges = ["bc de", "be cd", "ab ed", "ab ac", "bd be", "ae de", "cb db", "bd cb", "cd ed", "eb ec"]
    items = tuple("abcde")
    cdgs = [CDG(items, [tuple(p) for p in e.split()]) for e in edges]
    name, lines = drup_proof_of_coverage(items, cdgs)
    proof = {"kind": "drup", "cnf": name, "lines": lines}
    assert check_coverage_proof(items, cdgs, proof) == []
    for other in (items[::-1], items[1:] + items[:1]):
        assert canonical_cnf(other, cdgs).clauses != canonical_cnf(items, cdgs).clauses
        reasons = check_coverage_proof(other, cdgs, proof)
        assert reasons and reasons[0].startswith("DRUP proof")
        assert reference_verdict(canonical_cnf(other, cdgs).clauses, lines)[0] is False


@settings(max_examples=40, deadline=None)
@given(covered_instances(max_n=5), st.data())
def test_a_proof_never_passes_for_an_uncovered_claim(case, data):
    items, cdgs = case
    _, lines = drup_proof_of_coverage(items, cdgs)
    drop = data.draw(st.integers(0, len(cdgs) - 1))
    weaker = cdgs[:drop] + cdgs[drop + 1 :]
    still_covered = all(
        any(all(o.index(u) < o.index(v) for u, v in g.edges) for g in weaker) for o in permutations(items)
    )
    result = check_coverage_proof(items, weaker, {"kind": "drup", "cnf": PLAIN_CNF, "lines": lines})
    if not still_covered:
        assert result != []


def test_claim_and_name_mismatches():
    items, cdgs = books(3)
    name, lines = drup_proof_of_coverage(items, cdgs)
    proof = {"kind": "drup", "cnf": name, "lines": lines}
    assert "does not fit" in check_coverage_proof(items, cdgs, proof, buffer=1)[0]
    assert "unknown canonical CNF" in check_coverage_proof(items, cdgs, {**proof, "cnf": "x/1"})[0]
    assert "search tree" in check_coverage_proof(items, cdgs, proof, classes=dict.fromkeys(items, "k"))[0]
    assert "kind" in check_coverage_proof(items, cdgs, {"kind": "magic"})[0]
    assert "list of strings" in check_coverage_proof(items, cdgs, {**proof, "lines": [1, 2]})[0]
    with pytest.raises(InputError):
        check_coverage_proof(items, [[("a", "zz")]], proof)


def test_format_details():
    formula = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
    assert check_drup(formula, "c a comment\n\n2 0\n0\n").valid
    assert check_drup(formula, ["2 0\n0"]).valid
    r = check_drup(formula, ["c fine", "x 0"])
    assert (r.valid, r.line) == (False, 2) and "not a clause" in r.reason
    r = check_drup(formula, ["2"])
    assert (r.valid, r.line) == (False, 1) and "end with" in r.reason
    r = check_drup(formula[:2], ["2 0"])
    assert (r.valid, r.line, r.lemmas) == (False, None, 1) and "without a conflict" in r.reason
    assert check_drup(formula, ["d 7 8 0", "2 0", "0"]).missing_deletions == 1
    assert parse_drup_line("  d  3 -4 0 ") == (True, [3, -4])
    assert check_drup([[1, 2], []], []).valid  # the formula holds the empty clause


@pytest.mark.slow
def test_pigeonhole_proofs_of_every_proof_solver_check():
    n, m = 6, 5
    var = lambda p, h: p * m + h + 1  # noqa: E731
    formula = [[var(p, h) for h in range(m)] for p in range(n)]
    formula += [[-var(p, h), -var(q, h)] for h in range(m) for p, q in combinations(range(n), 2)]
    for name in ("cadical195", "cadical153", "glucose4", "glucose42", "lingeling"):
        with Solver(name=name, bootstrap_with=formula, with_proof=True) as s:
            assert not s.solve()
            assert check_drup(formula, s.get_proof()).valid, name
