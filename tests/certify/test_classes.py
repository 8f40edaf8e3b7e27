"""Coverage with classes of identical items (and with a buffer too), against enumeration."""

from __future__ import annotations

import json
from itertools import permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder import CDG, CoverageInstance, class_compatible, verify_coverage
from anyorder.certify import brute
from anyorder.certify.recursive_classes import ClassMachine, class_killing_string
from anyorder.certify.variants import validate_class_counterexample, verify_variant
from anyorder.cli import main
from anyorder.compat import class_string_of
from anyorder.errors import InputError
from anyorder.orders import InvalidCounterexample
from strategies import NAMES, plan_sets

ENGINES = ("recursive", "sat", "cpsat")


@st.composite
def classed_plan_sets(draw, max_n: int = 6, max_m: int = 4):
    items, cdgs = draw(plan_sets(max_n, max_m))
    n_classes = draw(st.integers(1, len(items)))
    classes = {v: "k" + str(draw(st.integers(0, n_classes - 1))) for v in items}
    return items, cdgs, classes


def string_uncovered(string, cdgs, classes, k):
    return not any(class_compatible(string, g, classes, buffer=k).compatible for g in cdgs)


def brute_string_uncovered(string, items, cdgs, classes, k):
    for order in permutations(items):
        if class_string_of(order, classes) == tuple(string):
            if any(brute.buffer_compatible(order, g, k) for g in cdgs):
                return False
    return True


def check(items, cdgs, classes, k, engine):
    result = verify_coverage(items, cdgs, engine, buffer=k, classes=classes)
    expect = brute.brute_force_coverage(items, cdgs, buffer=k, classes=classes)
    assert result.covered == (expect is None)
    if not result.covered:
        cx = result.counterexample
        assert cx.class_string == class_string_of(cx.order, classes)
        assert cx.precedences == ()
        assert brute_string_uncovered(cx.class_string, items, cdgs, classes, k)
        # the prefix: no completion of it is covered, and it is the shortest such prefix
        t = len(cx.prefix)
        assert cx.order[:t] == cx.prefix
        tails = {class_string_of(p, classes) for p in permutations(cx.order[t:])}
        assert all(string_uncovered(cx.class_string[:t] + tail, cdgs, classes, k) for tail in tails)
        if t:
            shorter = {class_string_of(p, classes) for p in permutations(cx.order[t - 1 :])}
            assert not all(string_uncovered(cx.class_string[: t - 1] + tail, cdgs, classes, k) for tail in shorter)
    return result


@settings(max_examples=200, deadline=None)
@given(classed_plan_sets())
def test_recursive_matches_brute_force(inst):
    check(*inst, 0, "recursive")


@settings(max_examples=80, deadline=None)
@given(classed_plan_sets(), st.sampled_from(("sat", "cpsat")))
def test_outer_solver_routes_match_brute_force(inst, engine):
    check(*inst, 0, engine)


@settings(max_examples=150, deadline=None)
@given(classed_plan_sets(), st.integers(1, 3))
def test_classes_with_buffer_recursive_matches_brute_force(inst, k):
    check(*inst, k, "recursive")


@settings(max_examples=60, deadline=None)
@given(classed_plan_sets(max_n=5), st.integers(1, 2), st.sampled_from(("sat", "cpsat")))
def test_classes_with_buffer_outer_routes_match_brute_force(inst, k, engine):
    check(*inst, k, engine)


@settings(max_examples=60, deadline=None)
@given(classed_plan_sets(), st.sampled_from(ENGINES))
def test_distinct_classes_is_plain_coverage(inst, engine):
    items, cdgs, _ = inst
    distinct = {v: v.upper() for v in items}
    plain = verify_coverage(items, cdgs, engine).covered
    assert verify_coverage(items, cdgs, engine, classes=distinct).covered == plain


@settings(max_examples=40, deadline=None)
@given(classed_plan_sets(max_m=1), st.sampled_from(ENGINES), st.integers(0, 2))
def test_one_class_lets_any_single_plan_cover_everything(inst, engine, k):
    items, cdgs, _ = inst
    if cdgs:
        assert verify_coverage(items, cdgs, engine, buffer=k, classes=dict.fromkeys(items, "same")).covered


@settings(max_examples=40, deadline=None)
@given(classed_plan_sets(), st.sampled_from(ENGINES))
def test_answer_is_monotone_in_k(inst, engine):
    items, cdgs, classes = inst
    answers = [verify_coverage(items, cdgs, engine, buffer=k, classes=classes).covered for k in range(3)]
    assert answers == sorted(answers)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(classed_plan_sets(max_n=7, max_m=5), st.integers(0, 2), st.sampled_from(ENGINES))
def test_seven_items_match_brute_force(inst, k, engine):
    check(*inst, k, engine)


# --- the singleton rule of Alg. 5 ----------------------------------------------------

# Three items of class c and one of class d.  Plan 1: the two c-items y and z
# below w (d); plan 2: w below y and z.  x is free in both.
SINGLETON_ITEMS = ("x", "y", "z", "w")
SINGLETON_CLASSES = {"x": "c", "y": "c", "z": "c", "w": "d"}
SINGLETON_PLANS = (
    CDG(SINGLETON_ITEMS, [("y", "w"), ("z", "w")]),
    CDG(SINGLETON_ITEMS, [("w", "y"), ("w", "z")]),
)


@pytest.mark.parametrize("engine", ENGINES)
def test_removing_one_singleton_per_class_would_be_unsound(engine):
    # every plan has a singleton of class c (x), yet dropping it leaves "c d c"
    # uncovered while the full instance is covered: every string over c, c, c, d
    assert brute.brute_force_coverage(SINGLETON_ITEMS, SINGLETON_PLANS, classes=SINGLETON_CLASSES) is None
    reduced = SINGLETON_ITEMS[1:]
    plans = [g.restricted(reduced) for g in SINGLETON_PLANS]
    cls = {v: SINGLETON_CLASSES[v] for v in reduced}
    assert brute.brute_force_coverage(reduced, plans, classes=cls) is not None
    assert verify_coverage(SINGLETON_ITEMS, SINGLETON_PLANS, engine, classes=SINGLETON_CLASSES).covered


def test_whole_free_classes_are_removed():
    items = ("a1", "a2", "b1", "b2")
    cls = {"a1": "a", "a2": "a", "b1": "b", "b2": "b"}
    plans = [CDG(items, [("b1", "b2")])]  # the a-items are free, the b's are identical: covered
    string, stats = class_killing_string(items, plans, cls)
    # the a's are never branched on: one call at the root, one after the first b
    assert string is None and stats["calls"] == 2


def test_memo_merges_repeated_states():
    items = tuple(NAMES[:6])
    cls = {v: "x" if i % 2 else "y" for i, v in enumerate(items)}
    chain = CDG(items, list(zip(items, items[1:])))
    anti = CDG(items, list(zip(items[::-1], items[::-1][1:])))
    string, stats = class_killing_string(items, [chain, anti], cls)
    assert string is not None and string_uncovered(string, [chain, anti], cls, 0)


def test_covering_prefix():
    items = ("m1", "m2", "b")
    mach = ClassMachine(items, [CDG(items, [("m1", "b")])], {"m1": "mug", "m2": "mug", "b": "box"}, 0)
    assert mach.covering_prefix((0, 1, 0), 0) == 1  # after one mug (m1) nothing is left to order
    assert mach.covering_prefix((1, 0, 0), 0) is None


def test_validation_rejects_a_covered_string():
    items = ("m1", "m2", "b")
    cls = {"m1": "mug", "m2": "mug", "b": "box"}
    g = CDG(items, [("m1", "b")])
    cx = verify_coverage(items, [g], "recursive", classes=cls).counterexample
    assert cx.class_string == ("box", "mug", "mug") and cx.prefix == ("b",)
    validate_class_counterexample(items, [g], cls, 0, cx)
    with pytest.raises(InvalidCounterexample):
        validate_class_counterexample(items, [g], cls, 1, cx)


def test_proof_is_refused_for_classes():
    inst = CoverageInstance.build(("a",), [[]], classes={"a": "x"})
    with pytest.raises(InputError, match="plain coverage"):
        verify_variant(inst, "sat", proof="p.drup")


# --- command line --------------------------------------------------------------------


def run(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def write(tmp_path, data):
    path = tmp_path / "inst.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("engine", ENGINES)
def test_cli_verify_with_classes(tmp_path, capsys, engine):
    data = {
        "items": ["m1", "m2", "b"],
        "cdgs": [[["m1", "b"]]],
        "classes": {"m1": "mug", "m2": "mug", "b": "box"},
    }
    path = write(tmp_path, data)
    assert run(["verify", path, "--engine", engine]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["covered"] is False and out["engine"] == engine
    assert out["counterexample"]["class_string"] == ["box", "mug", "mug"]
    assert out["counterexample"]["prefix"] == ["b"]
    assert run(["verify", path, "--engine", engine, "--buffer", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["covered"] is True


@pytest.mark.parametrize(
    ("classes", "message"),
    [
        ({"a": "x", "b": "x", "zz": "y"}, "unknown item 'zz'"),
        ({"a": "x"}, "misses item 'b'"),
        (["x", "y"], "classes"),
        ({"a": "x", "b": 3}, "class of item 'b'"),
    ],
)
def test_cli_bad_class_map(tmp_path, capsys, classes, message):
    path = write(tmp_path, {"items": ["a", "b"], "cdgs": [[["a", "b"]]], "classes": classes})
    assert run(["verify", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
