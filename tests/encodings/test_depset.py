"""The DEPSET-COMPAT encodings: chordal completion, exactness of every encoding, decoding."""

from __future__ import annotations

from itertools import combinations, permutations

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pysat.solvers import Solver
from strategies import sparse_plan_sets

from anyorder.certify.runner import SatRun, solve_cpsat
from anyorder.encodings.depset import (
    chordal_completion,
    encode_depset,
    encode_depset_cpsat,
    support_pairs,
)
from anyorder.errors import InputError
from anyorder.model import CDG
from anyorder.orders import validate_counterexample


@st.composite
def graphs(draw, max_n: int = 9):
    n = draw(st.integers(1, max_n))
    all_pairs = list(combinations(range(n), 2))
    pairs = draw(st.lists(st.sampled_from(all_pairs), unique=True)) if all_pairs else []
    return n, pairs


@st.composite
def instances(draw, max_items: int = 5, max_cdgs: int = 5):
    """Random DAG sets, sometimes with a CDG repeated."""
    items, pool = draw(sparse_plan_sets(max_items, max_cdgs, max_edges=3))
    if pool and draw(st.booleans()):
        pool.append(pool[0])  # a repeated CDG
    return items, tuple(pool)


def uncovered(items, cdgs):
    return [p for p in permutations(items) if not any(g.is_compatible(p) for g in cdgs)]


def all_models(clauses, variables):
    """Every assignment of ``variables`` extendable to a model, by blocking clauses."""
    found = set()
    with Solver(name="glucose4", bootstrap_with=clauses) as s:
        while s.solve():
            model = s.get_model()
            proj = tuple(v if v in model else -v for v in variables)
            found.add(proj)
            s.add_clause([-x for x in proj])
    return found


@given(graphs())
@settings(max_examples=80, deadline=None)
def test_chordal_completion_is_chordal_with_all_triangles(graph):
    n, pairs = graph
    c = chordal_completion(n, pairs)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(pairs)
    assert not set(c.fill) & {tuple(sorted(p)) for p in pairs}
    g.add_edges_from(c.fill)
    assert nx.is_chordal(g)
    assert sorted(c.elimination) == list(range(n))
    brute = {t for t in combinations(range(n), 3) if all(g.has_edge(a, b) for a, b in combinations(t, 2))}
    assert sorted(c.triangles) == sorted(brute)
    assert len(c.triangles) == len(set(c.triangles))


def test_chordal_completion_of_chordal_graphs_adds_nothing():
    tree = [(0, 1), (0, 2), (2, 3), (2, 4)]
    assert chordal_completion(5, tree).fill == ()
    assert chordal_completion(5, tree).triangles == ()
    k4 = list(combinations(range(4), 2))
    c = chordal_completion(4, k4)
    assert c.fill == () and len(c.triangles) == 4


def test_chordal_completion_of_a_cycle_adds_a_chord_per_extra_vertex():
    cycle = [(k, (k + 1) % 6) for k in range(6)]
    c = chordal_completion(6, [tuple(sorted(p)) for p in cycle])
    assert len(c.fill) == 3 and len(c.triangles) == 4


def test_support_graph_of_a_matching_family_has_no_triangles():
    items = ("x", "nx", "y", "ny")
    cdgs = (CDG(items, [("x", "nx"), ("y", "ny")]), CDG(items, [("nx", "x")]), CDG(items, [("ny", "y")]))
    assert support_pairs(items, cdgs) == [(0, 1), (2, 3)]
    cnf, dec = encode_depset(items, cdgs)
    assert dec.sizes["triangles"] == 0 and dec.sizes["variables"] == 2
    assert len(cnf.clauses) == 3


@given(instances())
@settings(max_examples=60, deadline=None)
def test_full_encoding_models_are_the_uncovered_orders(inst):
    items, cdgs = inst
    cnf, dec = encode_depset(items, cdgs, encoding="full")
    variables = list(range(1, dec.pool.top + 1))
    models = all_models(cnf.clauses, variables)
    orders = {dec.order(list(m)) for m in models}
    assert len(models) == len(orders)
    assert orders == set(uncovered(items, cdgs))


@given(instances())
@settings(max_examples=60, deadline=None)
def test_chordal_encoding_models_are_projections_of_uncovered_orders(inst):
    items, cdgs = inst
    cnf, dec = encode_depset(items, cdgs)
    variables = list(range(1, dec.pool.top + 1))
    models = all_models(cnf.clauses, variables)
    projections = set()
    for order in uncovered(items, cdgs):
        pos = {v: i for i, v in enumerate(order)}
        proj = []
        for k in variables:
            _, a, b = dec.pool.obj(k)
            proj.append(k if pos[a] < pos[b] else -k)
        projections.add(tuple(proj))
    assert models == projections
    for m in models:
        validate_counterexample(items, cdgs, dec.counterexample(list(m)))


@given(instances())
@settings(max_examples=60, deadline=None)
def test_sizes_follow_the_formulas(inst):
    items, cdgs = inst
    n = len(items)
    m_distinct = len({g.edges for g in cdgs})
    cnf, dec = encode_depset(items, cdgs)
    p, f, t = dec.sizes["support_pairs"], dec.sizes["fill_edges"], dec.sizes["triangles"]
    assert dec.sizes["variables"] == p + f
    assert len(cnf.clauses) == dec.sizes["clauses"] == m_distinct + 2 * t
    cnf, dec = encode_depset(items, cdgs, encoding="full")
    assert dec.sizes["variables"] == n * (n - 1) // 2
    assert len(cnf.clauses) == m_distinct + 2 * (n * (n - 1) * (n - 2) // 6)
    cnf, dec = encode_depset(items, cdgs, encoding="lazy")
    assert dec.sizes["variables"] == dec.sizes["support_pairs"] and len(cnf.clauses) == m_distinct


@given(instances())
@settings(max_examples=60, deadline=None)
def test_lazy_cuts_reach_the_right_answer(inst):
    items, cdgs = inst
    cnf, dec = encode_depset(items, cdgs, encoding="lazy")
    with SatRun(cnf.clauses) as run:
        answer = run.solve_refined(dec.cycle_cuts)
        assert answer == bool(uncovered(items, cdgs))
        if answer:
            assert dec.cycle_cuts(run.model) == []
            validate_counterexample(items, cdgs, dec.counterexample(run.model))


def test_cycle_cuts_forbid_the_cycle_of_the_model():
    items = ("a", "b", "c")
    cdgs = (CDG(items, [("b", "a")]), CDG(items, [("c", "b")]), CDG(items, [("a", "c")]))
    cnf, dec = encode_depset(items, cdgs, encoding="lazy")
    with SatRun(cnf.clauses) as run:
        assert run.solve()
        cuts = dec.cycle_cuts(run.model)
        assert len(cuts) == 1 and len(cuts[0]) == 3
        assert not any(dec.is_true(run.model, x) for x in cuts[0])
        assert run.solve_refined(dec.cycle_cuts) is False


@given(instances(), st.sampled_from(["none", "pairs", "prefix"]))
@settings(max_examples=40, deadline=None)
def test_cpsat_model_agrees_with_brute_force(inst, objective):
    items, cdgs = inst
    formula, dec = encode_depset_cpsat(items, cdgs, objective=objective)
    outcome = solve_cpsat(formula)
    assert (outcome.status == "optimal") == bool(uncovered(items, cdgs))
    if outcome.model is not None:
        validate_counterexample(items, cdgs, dec.counterexample(outcome.model))


def test_objective_selectors_are_named_and_soft():
    items = ("a", "b", "c")
    cdgs = (CDG(items, [("a", "b"), ("a", "c")]),)
    _, dec = encode_depset(items, cdgs, objective="pairs")
    assert sorted(dec.pool.obj(abs(x)) for x in dec.soft) == [("pick", "b", "a"), ("pick", "c", "a")]
    _, dec = encode_depset(items, cdgs, objective="prefix")
    assert sorted(dec.pool.obj(abs(x)) for x in dec.soft) == [("head", "b"), ("head", "c")]


def test_edge_cases_of_the_formula():
    items = ("a", "b")
    cnf, dec = encode_depset(items, ())
    assert cnf.clauses == [] and dec.counterexample([]).order == items
    cnf, _ = encode_depset(items, (CDG(items, []),))
    assert cnf.clauses == [[]]


def test_bad_options_are_input_errors():
    items = ("a", "b")
    with pytest.raises(InputError, match="encoding"):
        encode_depset(items, (), encoding="dense")
    with pytest.raises(InputError, match="objective"):
        encode_depset(items, (), objective="heads")
    with pytest.raises(InputError, match="lazy"):
        encode_depset_cpsat(items, (), encoding="lazy")
