"""The sat and cpsat engines against brute force: answers, minimal witnesses, DRUP proofs."""

from __future__ import annotations

import importlib.util
import json
from itertools import combinations, permutations, product

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.coverage import verify_coverage
from anyorder.certify.solvers import verify_sat
from anyorder.encodings.depset import encode_depset
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG
from anyorder.orders import shortest_dead_prefix, validate_counterexample

ENGINES = ["sat", "cpsat"]
if importlib.util.find_spec("anyorder.certify.recursive") is not None:
    ENGINES.append("recursive")


@st.composite
def instances(draw, max_items=7, max_cdgs=6, min_items=1, min_cdgs=0, min_edges=0):
    """Random DAG sets: each CDG takes up to 3 forward pairs of a random permutation.

    With ``min_edges=0`` a CDG may have no edge (it covers everything).
    """
    n = draw(st.integers(min_items, max_items))
    items = tuple(f"i{k}" for k in range(n))
    cdgs = []
    for _ in range(draw(st.integers(min_cdgs, max_cdgs))):
        perm = draw(st.permutations(items))
        forward = list(combinations(perm, 2))
        edges = draw(st.lists(st.sampled_from(forward), min_size=min_edges, max_size=3, unique=True)) if forward else []
        cdgs.append(CDG(items, edges))
    if cdgs and draw(st.booleans()):
        cdgs.append(cdgs[draw(st.integers(0, len(cdgs) - 1))])
    return items, tuple(cdgs)


def brute_uncovered(items, cdgs):
    return [p for p in permutations(items) if not any(g.is_compatible(p) for g in cdgs)]


def brute_min_prefix(items, cdgs):
    return min(len(shortest_dead_prefix(cdgs, p)) for p in brute_uncovered(items, cdgs))


def brute_min_pairs(items, cdgs):
    best = None
    for choice in product(*[g.edges for g in cdgs]):
        pairs = {(v, u) for u, v in choice}
        if nx.is_directed_acyclic_graph(nx.DiGraph(list(pairs))):
            best = len(pairs) if best is None else min(best, len(pairs))
    return best


def rup_refutes(clauses, proof_lines):
    """A forward DRUP check: each lemma must follow by unit propagation; the empty clause must appear."""
    db = [list(c) for c in clauses]

    def conflict(assumed):
        value = {}
        for lit in assumed:
            if value.get(-lit):
                return True
            value[lit] = True
        changed = True
        while changed:
            changed = False
            for clause in db:
                open_lits = []
                for lit in clause:
                    if value.get(lit):
                        break
                    if not value.get(-lit):
                        open_lits.append(lit)
                else:
                    if not open_lits:
                        return True
                    if len(open_lits) == 1:
                        value[open_lits[0]] = True
                        changed = True
        return False

    for line in proof_lines:
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] == "d":
            clause = sorted(int(t) for t in tokens[1:-1])
            for k, c in enumerate(db):
                if sorted(c) == clause:
                    del db[k]
                    break
            continue
        lemma = [int(t) for t in tokens[:-1]]
        if not conflict([-x for x in lemma]):
            return False
        if not lemma:
            return True
        db.append(lemma)
    return False


def parse_dimacs(text):
    names, clauses = {}, []
    for line in text.splitlines():
        if line.startswith("c var "):
            _, _, k, name = line.split(" ", 3)
            names[int(k)] = tuple(json.loads(name))
        elif line and not line.startswith(("c", "p")):
            clauses.append([int(t) for t in line.split()[:-1]])
    return names, clauses


@pytest.mark.parametrize("engine", ENGINES)
@given(inst=instances())
@settings(max_examples=60, deadline=None)
def test_engines_agree_with_brute_force(engine, inst):
    items, cdgs = inst
    result = verify_coverage(items, cdgs, engine=engine)
    bad = brute_uncovered(items, cdgs)
    assert result.covered == (not bad)
    assert result.engine == engine
    if result.counterexample is not None:
        cx = result.counterexample
        validate_counterexample(items, cdgs, cx)
        assert cx.order in set(bad)
        assert cx.prefix == shortest_dead_prefix(cdgs, cx.order)


@pytest.mark.parametrize("engine", ENGINES)
@given(inst=instances(max_items=4, max_cdgs=12, min_items=3, min_cdgs=4, min_edges=1))
@settings(max_examples=60, deadline=None)
def test_engines_agree_on_dense_small_sets(engine, inst):
    # Many CDGs on few items: about half of these are covered.
    items, cdgs = inst
    result = verify_coverage(items, cdgs, engine=engine)
    assert result.covered == (not brute_uncovered(items, cdgs))


@pytest.mark.parametrize("engine", ["sat", "cpsat"])
@given(inst=instances(max_items=6, max_cdgs=5))
@settings(max_examples=50, deadline=None)
def test_minimize_reversed_edges_is_minimal_among_reversed_edge_sets(engine, inst):
    items, cdgs = inst
    result = verify_coverage(items, cdgs, engine=engine, minimize="reversed-edges")
    best = brute_min_pairs(items, cdgs) if cdgs else 0
    if best is None:
        assert result.covered
        return
    cx = result.counterexample
    assert cx is not None
    validate_counterexample(items, cdgs, cx)
    assert len(cx.precedences) == best == result.stats["cost"]


@pytest.mark.parametrize("engine", ["sat", "cpsat"])
@given(inst=instances(max_items=6, max_cdgs=5))
@settings(max_examples=50, deadline=None)
def test_minimize_prefix_is_the_shortest_killing_prefix(engine, inst):
    items, cdgs = inst
    result = verify_coverage(items, cdgs, engine=engine, minimize="prefix")
    if not brute_uncovered(items, cdgs):
        assert result.covered
        return
    cx = result.counterexample
    validate_counterexample(items, cdgs, cx)
    assert len(cx.prefix) == brute_min_prefix(items, cdgs) == result.stats["cost"]
    assert set(cx.prefix) == {a for a, _ in cx.precedences}
    assert cx.order[: len(cx.prefix)] == cx.prefix


@pytest.mark.parametrize("encoding", ["full", "lazy"])
@pytest.mark.parametrize("minimize", ["none", "pairs", "prefix"])
@given(inst=instances(max_items=6, max_cdgs=5))
@settings(max_examples=25, deadline=None)
def test_other_encodings_give_the_same_answers(encoding, minimize, inst):
    items, cdgs = inst
    base = verify_sat(items, cdgs, minimize=minimize)
    other = verify_sat(items, cdgs, minimize=minimize, encoding=encoding)
    assert base.covered == other.covered
    if other.counterexample is not None:
        validate_counterexample(items, cdgs, other.counterexample)
        if minimize != "none":
            assert base.stats["cost"] == other.stats["cost"]


@pytest.mark.parametrize("solver", ["glucose4", "minisat22", "cadical153"])
@given(inst=instances(max_items=6))
@settings(max_examples=20, deadline=None)
def test_solver_choice_does_not_change_the_answer(solver, inst):
    items, cdgs = inst
    result = verify_sat(items, cdgs, solver=solver, minimize="pairs")
    assert result.covered == (not brute_uncovered(items, cdgs))
    assert result.stats["solver"] == solver


@pytest.mark.parametrize("engine", ENGINES)
def test_edge_cases(engine):
    items = ("a", "b", "c")
    none = verify_coverage(items, [], engine=engine)
    assert not none.covered and none.counterexample.precedences == () and none.counterexample.prefix == ()
    assert verify_coverage(items, [[]], engine=engine).covered
    assert verify_coverage(("a",), [[]], engine=engine).covered
    assert not verify_coverage(("a",), [], engine=engine).covered
    one = verify_coverage(items, [[("a", "b")]], engine=engine)
    assert not one.covered and one.counterexample.prefix == ("b",)
    repeated = verify_coverage(items, [[("a", "b")], [("a", "b")], [("b", "a")]], engine=engine)
    assert repeated.covered


def test_minimal_witnesses_on_a_known_case():
    # A chain a->b->c->d and a star a->{b,c,d}: among reversed edges only (b, a) hits both
    # at once; through transitivity any (x, a) closes a cycle with both; any one of b, c, d
    # arriving first kills both.
    items = ("a", "b", "c", "d")
    cdgs = [[("a", "b"), ("b", "c"), ("c", "d")], [("a", "b"), ("a", "c"), ("a", "d")]]
    for engine in ("sat", "cpsat"):
        r = verify_coverage(items, cdgs, engine=engine, minimize="reversed-edges")
        assert r.counterexample.precedences == (("b", "a"),)
        r = verify_coverage(items, cdgs, engine=engine, minimize="pairs")
        assert r.counterexample.precedences in ((("b", "a"),), (("c", "a"),), (("d", "a"),))
        r = verify_coverage(items, cdgs, engine=engine, minimize="prefix")
        assert r.counterexample.prefix in (("b",), ("c",), ("d",))


def _covered_instances():
    items = tuple("abcd")
    yield items, [[(u, v)] for u, v in combinations(items, 2)] + [[(v, u)] for u, v in combinations(items, 2)]
    yield items, [list(zip(p, p[1:])) for p in permutations(items)]
    yield ("a", "b", "c"), [[("a", "b"), ("b", "c")], [("b", "a")], [("c", "b")]]
    yield ("a", "b"), [[]]


@pytest.mark.parametrize("case", range(4))
@pytest.mark.parametrize("solver", ["cadical195", "glucose4"])
def test_drup_proof_refutes_the_cnf(tmp_path, case, solver):
    items, cdgs = list(_covered_instances())[case]
    path = tmp_path / "proof.json"
    from anyorder.certify.coverage import verify_instance
    from anyorder.model import CoverageInstance

    inst = CoverageInstance.build(items, cdgs)
    result = verify_sat(inst.items, inst.cdgs, proof=path, solver=solver)
    assert result.covered and result.stats["proof"] == str(path)
    body = json.loads(path.read_text())
    assert body["format"] == "anyorder-drup/1" and body["items"] == list(items)
    names, clauses = parse_dimacs(body["cnf"])
    cnf, dec = encode_depset(inst.items, inst.cdgs)
    assert clauses == cnf.clauses
    assert names == {k: dec.pool.obj(k) for k in range(1, dec.pool.top + 1)}
    assert all(n[0] == "before" and n[1] in items and n[2] in items for n in names.values())
    proof_lines = body["drup"].splitlines()
    assert rup_refutes(clauses, proof_lines)
    # The same proof does not refute the transitivity clauses alone (they are satisfiable).
    transitivity = clauses[: 2 * dec.sizes["triangles"]]
    assert not rup_refutes(transitivity, proof_lines)
    assert verify_instance(inst, "sat").covered


@given(inst=instances(max_items=5, max_cdgs=12, min_items=3, min_cdgs=4, min_edges=1))
@settings(max_examples=40, deadline=None)
def test_drup_proof_checks_whenever_covered(tmp_path_factory, inst):
    items, cdgs = inst
    path = tmp_path_factory.mktemp("proof") / "p.json"
    result = verify_coverage(items, cdgs, engine="sat", proof=path)
    if not result.covered:
        assert not path.exists()
        return
    body = json.loads(path.read_text())
    _, clauses = parse_dimacs(body["cnf"])
    assert rup_refutes(clauses, body["drup"].splitlines())


def test_a_bogus_lemma_is_rejected_by_the_checker():
    clauses = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
    assert rup_refutes(clauses, ["2 0", "0"])
    assert not rup_refutes(clauses[:3], ["2 0", "0"])
    assert not rup_refutes(clauses, ["1 2 3 0"])


def _hard_instance():
    from anyorder.encodings.instances import random_dag_set

    return random_dag_set(30, 400, seed=0)


@pytest.mark.parametrize(
    "engine, options",
    [("sat", {}), ("sat", {"solver": "glucose4"}), ("cpsat", {}), ("sat", {"minimize": "pairs"})],
)
def test_time_limit_raises(engine, options):
    inst = _hard_instance()
    from anyorder.certify.solvers import verify_cpsat

    run = verify_sat if engine == "sat" else verify_cpsat
    with pytest.raises(TimeLimitReached) as info:
        run(inst.items, inst.cdgs, time_limit=0.05, **options)
    assert info.value.seconds == 0.05
    assert "variables" in info.value.stats


def test_bad_options_are_input_errors(tmp_path):
    items = ("a", "b")
    cdgs = (CDG(items, [("a", "b")]),)
    with pytest.raises(InputError, match="cannot log proofs"):
        verify_sat(items, cdgs, proof=tmp_path / "p.json", solver="minisat22")
    with pytest.raises(InputError, match="unknown SAT solver"):
        verify_sat(items, cdgs, solver="nosuch")
    with pytest.raises(InputError, match="unknown encoding"):
        verify_sat(items, cdgs, encoding="dense")


def test_stats_report_sizes_and_search():
    items = ("a", "b", "c")
    r = verify_coverage(items, [[("a", "b")], [("b", "c")], [("c", "a")]], engine="sat")
    assert r.covered
    for key in ("variables", "clauses", "triangles", "conflicts", "decisions", "solve_seconds", "encoding"):
        assert key in r.stats
    r = verify_coverage(items, [[("a", "b"), ("a", "c")], [("a", "b")]], engine="cpsat", minimize="reversed-edges")
    assert {"branches", "conflicts", "objective_value", "objective_bound"} <= set(r.stats)
    assert r.stats["objective_value"] == r.stats["objective_bound"] == r.stats["cost"] == 1
