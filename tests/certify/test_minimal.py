"""Smallest counterexamples against brute force: fewest must-precede pairs, shortest dead prefix, every variant."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.brute import brute_min_pairs, brute_min_precedences, brute_min_prefix
from anyorder.certify.coverage import verify_coverage
from anyorder.certify.minimal import (
    PrecedenceFormula,
    closes_every_cdg,
    min_precedences,
    shortest_dead_prefix_search,
)
from anyorder.certify.variants import validate_buffered_counterexample, validate_class_counterexample
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG
from anyorder.orders import validate_counterexample
from strategies import plan_sets

# The four instances where one reversed edge per CDG is not smallest: (items, CDGs, fewest pairs, reversed edges).
ISSUE_CASES = [
    (("i1", "i2", "i3"),
     [[("i3", "i2")], [("i1", "i3")], [("i1", "i2"), ("i3", "i1")], [("i1", "i2"), ("i3", "i2")]], 2, 3),
    (("i0", "i1", "i2", "i3"),
     [[("i0", "i2"), ("i0", "i3")], [("i2", "i0"), ("i2", "i3"), ("i3", "i1")], [("i0", "i1"), ("i1", "i2")],
      [("i0", "i1")]], 2, 3),
    (("i0", "i1", "i2"),
     [[("i2", "i1")], [("i2", "i0")], [("i0", "i1")], [("i1", "i0"), ("i2", "i0")], [("i0", "i1"), ("i2", "i1")]],
     2, 3),
    (("i0", "i1", "i2", "i3"),
     [[("i1", "i3")], [("i0", "i1"), ("i2", "i1")], [("i0", "i2"), ("i3", "i0")], [("i3", "i2")]], 3, 4),
]


@pytest.mark.parametrize("items, edges, fewest, reversed_edges", ISSUE_CASES)
@pytest.mark.parametrize("engine", ["sat", "cpsat", "recursive"])
def test_issue_instances_get_the_true_minimum(items, edges, fewest, reversed_edges, engine):
    cdgs = [CDG(items, e) for e in edges]
    assert brute_min_precedences(items, cdgs) == fewest
    assert brute_min_pairs(items, cdgs) == reversed_edges
    result = verify_coverage(items, edges, engine=engine, minimize="pairs")
    cx = result.counterexample
    validate_counterexample(items, cdgs, cx)
    assert len(cx.precedences) == fewest == result.stats["cost"]
    if engine != "recursive":
        old = verify_coverage(items, edges, engine=engine, minimize="reversed-edges")
        assert len(old.counterexample.precedences) == reversed_edges


def test_first_issue_instance_has_the_named_witness():
    items, edges, _, _ = ISSUE_CASES[0]
    cdgs = [CDG(items, e) for e in edges]
    # i2 < i3 < i1 violates all four
    assert closes_every_cdg(items, cdgs, [("i2", "i3"), ("i3", "i1")])
    assert not closes_every_cdg(items, cdgs, [("i2", "i3")])


@pytest.mark.parametrize("engine", ["sat", "cpsat", "recursive"])
@given(inst=plan_sets(max_n=6, max_m=6))
@settings(max_examples=40, deadline=None)
def test_pairs_is_the_fewest_over_all_acyclic_pair_sets(engine, inst):
    items, cdgs = inst
    best = brute_min_precedences(items, cdgs)
    result = verify_coverage(items, cdgs, engine=engine, minimize="pairs")
    if best is None:
        assert result.covered
        return
    cx = result.counterexample
    validate_counterexample(items, cdgs, cx)
    assert len(cx.precedences) == best == result.stats["cost"]
    reference = brute_min_pairs(items, cdgs)
    assert best <= reference


@given(inst=plan_sets(max_n=6, max_m=6))
@settings(max_examples=40, deadline=None)
def test_min_precedences_backends_agree(inst):
    items, cdgs = inst
    sat, _ = min_precedences(items, cdgs, backend="sat")
    cpsat, _ = min_precedences(items, cdgs, backend="cpsat")
    assert (sat is None) == (cpsat is None)
    if sat is not None:
        assert len(sat) == len(cpsat)
        assert closes_every_cdg(items, cdgs, sat) and closes_every_cdg(items, cdgs, cpsat)


@st.composite
def variant_instances(draw):
    items, cdgs = draw(plan_sets(max_n=6, max_m=4))
    buffer = draw(st.integers(0, 2))
    classes = None
    if draw(st.booleans()):
        names = draw(st.lists(st.sampled_from("xyz"), min_size=len(items), max_size=len(items)))
        classes = dict(zip(items, names))
    return items, cdgs, buffer, classes


@pytest.mark.parametrize("engine", ["sat", "cpsat", "recursive"])
@given(inst=variant_instances())
@settings(max_examples=40, deadline=None)
def test_prefix_is_the_shortest_dead_prefix_for_every_variant(engine, inst):
    items, cdgs, buffer, classes = inst
    best = brute_min_prefix(items, cdgs, buffer=buffer, classes=classes)
    result = verify_coverage(items, cdgs, engine=engine, buffer=buffer, classes=classes, minimize="prefix")
    if best is None:
        assert result.covered
        return
    cx = result.counterexample
    assert len(cx.prefix) == best == result.stats["cost"]
    if classes is not None:
        validate_class_counterexample(items, cdgs, classes, buffer, cx)
        assert result.stats["variant"].startswith("classes")
    elif buffer:
        validate_buffered_counterexample(items, cdgs, buffer, cx)
    else:
        validate_counterexample(items, cdgs, cx)


def test_prefix_search_on_small_known_cases():
    items = ("a", "b", "c")
    star = CDG(items, [("a", "b"), ("a", "c")])
    assert shortest_dead_prefix_search(items, [star])[0] == ("b",)
    assert shortest_dead_prefix_search(items, [star], buffer=1)[0] == ("b", "c")
    assert shortest_dead_prefix_search(items, [star], buffer=2)[0] is None
    assert shortest_dead_prefix_search(items, [])[0] == ()
    # b and c identical: "y" first kills the star plan
    assert shortest_dead_prefix_search(items, [star], classes={"a": "x", "b": "y", "c": "y"})[0] == ("y",)
    # all three identical: "x x x" is realised as a, b, c
    assert shortest_dead_prefix_search(items, [star], classes=dict.fromkeys(items, "x"))[0] is None


def test_pairs_and_reversed_edges_refuse_variants():
    items = ("a", "b")
    for minimize in ("pairs", "reversed-edges"):
        with pytest.raises(InputError, match="plain coverage"):
            verify_coverage(items, [[("a", "b")]], buffer=1, minimize=minimize)
        with pytest.raises(InputError, match="plain coverage"):
            verify_coverage(items, [[("a", "b")]], classes={"a": "x", "b": "y"}, minimize=minimize)
    with pytest.raises(InputError, match="sat or cpsat"):
        verify_coverage(items, [[("a", "b")]], engine="recursive", minimize="reversed-edges")
    with pytest.raises(InputError, match="backend"):
        min_precedences(items, [CDG(items, [("a", "b")])], backend="maxsat")


def test_minimisers_stop_at_the_deadline():
    from anyorder.encodings.instances import random_dag_set

    inst = random_dag_set(12, 40, seed=3)
    past = time.perf_counter() - 1.0
    with pytest.raises(TimeLimitReached):
        min_precedences(inst.items, inst.cdgs, deadline=past, time_limit=1.0)
    with pytest.raises(TimeLimitReached):
        shortest_dead_prefix_search(inst.items, inst.cdgs, buffer=1, deadline=past, time_limit=1.0)


def test_formula_sizes_are_cubic_in_items_and_linear_in_cdgs():
    items = tuple(f"v{i}" for i in range(5))
    one = PrecedenceFormula(items, [CDG(items, [("v0", "v1")])])
    two = PrecedenceFormula(items, [CDG(items, [("v0", "v1")]), CDG(items, [("v1", "v0")]), CDG(items, [("v0", "v1")])])
    assert one.sizes["must_pairs"] == 20 and two.sizes["distinct_cdgs"] == 2
    per_cdg = two.sizes["variables"] - one.sizes["variables"]
    assert per_cdg == 5 + 20 - 1  # one "cycle" flag per item, one "step" per ordered pair not joined by a path
    chain = PrecedenceFormula(items, [CDG(items, [("v0", "v1"), ("v1", "v2")])])
    # three pairs joined by paths (v0 -> v2 too), so 20 - 3 steps
    assert chain.sizes["variables"] - one.sizes["variables"] == (5 + 20 - 3) - (5 + 20 - 1)


@pytest.mark.parametrize("minimize", ["none", "pairs", "reversed-edges", "prefix"])
@pytest.mark.parametrize("buffer, classes", [(0, None), (1, None), (0, {"i0": "x", "i1": "x", "i2": "y", "i3": "y"})])
def test_ndop_with_smallest_counterexamples_certifies(minimize, buffer, classes):
    from anyorder.certify.ndop import certify_ndop
    from anyorder.options import CertifyOptions
    from anyorder.model import Container, CoverageInstance, Item
    from anyorder.oracle.synthetic import SyntheticOracle

    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(4)]
    r = certify_ndop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=0.5, seed=1),
                     CertifyOptions(buffer=buffer, minimize=minimize), classes=classes)
    assert r.certified and r.stats["rounds"] == len(r.plans)
    ids = tuple(i.id for i in items)
    cdgs = [p.cdg for p in r.plans]
    assert brute_min_prefix(ids, cdgs, buffer=buffer, classes=classes) is None
    # the last plan was needed: without it some arrival is uncovered
    inst = CoverageInstance(ids, tuple(cdgs[:-1]), classes, buffer)
    assert not verify_coverage(inst.items, inst.cdgs, buffer=buffer, classes=classes).covered


def test_certify_options_refuse_an_unknown_minimisation():
    from anyorder.options import CertifyOptions

    assert CertifyOptions(minimize="pairs").minimize == "pairs"
    with pytest.raises(InputError, match="minimize"):
        CertifyOptions(minimize="smallest")
