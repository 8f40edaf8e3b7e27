"""The 3-SAT reduction (Theorem 2) against a direct PySAT solve, and DIMACS reading."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pysat.solvers import Minisat22

from anyorder.certify.brute import brute_force_coverage
from anyorder.certify.coverage import verify_instance
from anyorder.encodings.depset import encode_depset
from anyorder.encodings.instances import random_3sat
from anyorder.encodings.threesat import (
    ThreeSat,
    assignment_to_counterexample,
    clause_edges,
    read_dimacs,
    reduce_to_depset,
    to_dimacs,
)
from anyorder.errors import InputError
from anyorder.instance import instance_from_json, instance_to_json
from anyorder.orders import validate_counterexample


def _pysat_model(formula: ThreeSat) -> dict[int, bool] | None:
    with Minisat22(bootstrap_with=[list(c) for c in formula.clauses]) as solver:
        if not solver.solve():
            return None
        model = {abs(lit): lit > 0 for lit in solver.get_model()}
    return {k: model.get(k, False) for k in range(1, formula.num_vars + 1)}


def _random_formula(rng: random.Random) -> ThreeSat:
    """Small formulas of mixed widths (1..3), repeated literals and tautologies allowed."""
    n = rng.randint(1, 5)
    clauses = []
    for _ in range(rng.randint(0, 14)):
        width = rng.choice((1, 2, 3, 3, 3))
        clauses.append(tuple(rng.randint(1, n) * rng.choice((1, -1)) for _ in range(width)))
    return ThreeSat(n, tuple(clauses))


@pytest.mark.parametrize("batch", range(5))
def test_reduction_agrees_with_pysat(batch: int) -> None:
    rng = random.Random(batch)
    sat_seen = unsat_seen = 0
    for _ in range(60):
        formula = _random_formula(rng) if rng.random() < 0.5 else random_3sat(rng.randint(3, 6), rng.uniform(2, 8), rng.randint(0, 10**6))
        inst, decode = reduce_to_depset(formula)
        result = verify_instance(inst, "recursive")
        model = _pysat_model(formula)
        assert result.covered == (model is None), to_dimacs(formula)
        if model is None:
            unsat_seen += 1
            continue
        sat_seen += 1
        assignment = decode(result.counterexample)
        assert set(assignment) == set(range(1, formula.num_vars + 1))
        assert formula.satisfied_by(assignment)
        # The converse direction: PySAT's assignment maps to a valid counterexample.
        cx = assignment_to_counterexample(formula, model)
        validate_counterexample(inst.items, inst.cdgs, cx)
        assert decode(cx) == model
    assert sat_seen and unsat_seen


def test_reduction_agrees_with_brute_force_on_tiny_formulas() -> None:
    rng = random.Random(7)
    for _ in range(40):
        n = rng.randint(1, 3)
        clauses = tuple(
            tuple(rng.randint(1, n) * rng.choice((1, -1)) for _ in range(rng.randint(1, 3)))
            for _ in range(rng.randint(0, 6))
        )
        formula = ThreeSat(n, clauses)
        inst, _ = reduce_to_depset(formula)
        assert (brute_force_coverage(inst.items, inst.cdgs) is None) == (_pysat_model(formula) is None)


def test_structure_of_the_reduction() -> None:
    formula = ThreeSat(4, ((1, -2, 3), (4, -4, 1), (-1, -3, 2)))
    inst, _ = reduce_to_depset(formula)
    assert inst.items == ("x1", "x2", "x3", "x4", "not_x1", "not_x2", "not_x3", "not_x4")
    assert len(inst.cdgs) == 2  # the tautology x4 or not x4 is dropped
    assert set(inst.cdgs[0].edges) == {("not_x1", "x1"), ("x2", "not_x2"), ("not_x3", "x3")}
    assert set(inst.cdgs[1].edges) == {("x1", "not_x1"), ("x3", "not_x3"), ("not_x2", "x2")}
    assert clause_edges((-4,)) == [("x4", "not_x4")]


def test_all_tautological_means_satisfiable() -> None:
    formula = ThreeSat(2, ((1, -1, 2), (2, -2, 1)))
    inst, decode = reduce_to_depset(formula)
    assert inst.cdgs == ()
    result = verify_instance(inst, "recursive")
    assert not result.covered
    assert formula.satisfied_by(decode(result.counterexample))


def test_empty_clause_means_covered() -> None:
    formula = read_dimacs("p cnf 2 2\n1 2 0\n0\n", width=None)
    inst, _ = reduce_to_depset(formula)
    assert verify_instance(inst, "recursive").covered


def test_assignment_errors() -> None:
    formula = ThreeSat(2, ((1, 2),))
    with pytest.raises(InputError, match="falsifies clause 0"):
        assignment_to_counterexample(formula, {1: False, 2: False})
    with pytest.raises(InputError, match="variable 2 unset"):
        assignment_to_counterexample(formula, {1: True})
    with pytest.raises(InputError, match="no variables"):
        reduce_to_depset(ThreeSat(0, ()))


def test_dimacs_round_trip(tmp_path: Path) -> None:
    formula = random_3sat(12, 4.26, seed=5)
    text = to_dimacs(formula)
    assert read_dimacs(text) == formula
    path = tmp_path / "f.cnf"
    path.write_text(text)
    assert read_dimacs(path) == formula
    assert read_dimacs(str(path)) == formula


def test_dimacs_accepts_comments_split_clauses_and_satlib_end() -> None:
    text = "c a comment\np cnf 3 2\n1 -2\n 3 0 -1 2 -3 0\n%\n0\n"
    assert read_dimacs(text).clauses == ((1, -2, 3), (-1, 2, -3))


@pytest.mark.parametrize(
    ("text", "width", "message"),
    [
        ("p cnf 4 2\n1 2 3 0\n1 2 3 4 0\n", 3, r"^line 3: clause has 4 literals, expected 3$"),
        ("p cnf 3 1\n1 2 0\n", 3, r"^line 2: clause has 2 literals, expected 3$"),
        ("p cnf 3 1\n1 2 5 0\n", 3, r"^line 2: literal 5 is out of range for 3 variables$"),
        ("p cnf 3 1\n1 2 -4 0\n", None, r"^line 2: literal -4 is out of range"),
        ("p cnf three 1\n1 2 3 0\n", 3, r"^line 1: bad header"),
        ("p dnf 3 1\n1 2 3 0\n", 3, r"^line 1: bad header"),
        ("1 2 3 0\n", 3, r"^line 1: clause before the 'p cnf' header$"),
        ("c nothing\n", 3, r"^no 'p cnf"),
        ("p cnf 3 1\n1 x 3 0\n", 3, r"^line 2: 'x' is not an integer literal$"),
        ("p cnf 3 1\n1 2 3\n", 3, r"^line 2: the last clause is not terminated by 0$"),
        ("p cnf 3 2\n1 2 3 0\n", 3, r"^line 1: the header declares 2 clauses but the formula has 1$"),
        ("p cnf 3 1\np cnf 3 1\n1 2 3 0\n", 3, r"^line 2: a second 'p cnf' header$"),
    ],
)
def test_dimacs_errors_name_the_line(text: str, width: int | None, message: str) -> None:
    with pytest.raises(InputError, match=message) as info:
        read_dimacs(text, width=width)
    assert "\n" not in str(info.value)


def test_dimacs_width_any() -> None:
    text = "p cnf 4 2\n1 2 3 4 0\n-1 0\n"
    assert read_dimacs(text, width=None).clauses == ((1, 2, 3, 4), (-1,))
    assert read_dimacs(text, width=0).clauses == ((1, 2, 3, 4), (-1,))
    with pytest.raises(InputError, match="line 2"):
        read_dimacs(text)


def test_missing_file_is_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        read_dimacs(tmp_path / "none.cnf")
    with pytest.raises(InputError, match="does not exist"):
        read_dimacs(str(tmp_path / "none.cnf"))


def test_formula_validation() -> None:
    with pytest.raises(InputError, match="clause 0 has literal 3"):
        ThreeSat(2, ((1, 3),))
    with pytest.raises(InputError, match="literal 0"):
        ThreeSat(2, ((1, 0),))
    with pytest.raises(InputError, match="non-negative"):
        ThreeSat(-1, ())


@pytest.mark.parametrize("engine", ["sat", "cpsat"])
def test_solver_engines_agree_on_reduced_formulas(engine: str) -> None:
    pytest.importorskip("anyorder.certify.solvers")
    rng = random.Random(11)
    for _ in range(30):
        formula = random_3sat(rng.randint(3, 8), rng.uniform(2, 7), rng.randint(0, 10**6))
        inst, decode = reduce_to_depset(formula)
        result = verify_instance(inst, engine)
        model = _pysat_model(formula)
        assert result.covered == (model is None)
        if model is not None:
            assert formula.satisfied_by(decode(result.counterexample))


@st.composite
def _formulas(draw: st.DrawFn) -> ThreeSat:
    """Formulas of widths 1..3 over up to 6 variables: repeated literals, tautologies and repeated clauses allowed."""
    n = draw(st.integers(1, 6))
    literal = st.integers(1, n).flatmap(lambda k: st.sampled_from((k, -k)))
    clauses = draw(st.lists(st.lists(literal, min_size=1, max_size=3).map(tuple), max_size=12))
    return ThreeSat(n, tuple(clauses))


@settings(max_examples=150, deadline=None)
@given(_formulas(), st.booleans())
def test_engine_formula_of_a_reduction_is_the_original(formula: ThreeSat, through_file: bool) -> None:
    """The sat engine's formula of a reduced CNF is the CNF itself: same clauses, places, literal order and
    (when every variable occurs) numbering; tautologies, repeated literals and repeated clauses are what it drops."""
    inst, _ = reduce_to_depset(formula)
    if through_file:
        inst = instance_from_json(json.loads(json.dumps(instance_to_json(inst))))
    cnf, decoder = encode_depset(inst.items, inst.cdgs)
    number = {decoder.pool.obj(v): v for v in range(1, decoder.pool.top + 1)}
    kept: list[list[int]] = []
    for clause in formula.clauses:
        lits = list(dict.fromkeys(clause))
        if not any(-x in lits for x in lits) and all(set(lits) != set(k) for k in kept):
            kept.append(lits)
    var = [number.get(("before", f"x{k}", f"not_x{k}")) for k in range(formula.num_vars + 1)]
    assert cnf.clauses == [[var[x] if x > 0 else -var[-x] for x in lits] for lits in kept]
    if {abs(x) for c in kept for x in c} == set(range(1, formula.num_vars + 1)):
        assert var[1:] == list(range(1, formula.num_vars + 1))
        assert cnf.clauses == kept
