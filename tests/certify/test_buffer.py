"""k-buffered coverage: every engine against enumeration of all arrival orders."""

from __future__ import annotations

import json
from itertools import permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder import CDG, CoverageInstance, buffer_compatible, verify_coverage
from anyorder.certify import brute
from anyorder.certify.recursive_buffer import buffered_killing_prefix
from anyorder.certify.variants import validate_buffered_counterexample, verify_variant
from anyorder.cli import main
from anyorder.encodings.buffered import buffered_cnf
from anyorder.errors import InputError
from anyorder.orders import InvalidCounterexample
from strategies import NAMES, plan_sets

ENGINES = ("recursive", "sat", "cpsat")


def uncovered(order, cdgs, k):
    return not any(brute.buffer_compatible(order, g, k) for g in cdgs)


def shortest_dead_prefix(order, cdgs, k):
    """Brute force: the shortest t such that every completion of order[:t] is uncovered."""
    rest_items = lambda t: [v for v in order if v not in order[:t]]  # noqa: E731
    for t in range(len(order) + 1):
        if all(uncovered(tuple(order[:t]) + tail, cdgs, k) for tail in permutations(rest_items(t))):
            return t
    raise AssertionError("the full order is covered")


def check(items, cdgs, k, engine):
    result = verify_coverage(items, cdgs, engine, buffer=k)
    expect = brute.brute_force_coverage(items, cdgs, buffer=k)
    assert result.covered == (expect is None)
    if not result.covered:
        cx = result.counterexample
        assert cx.class_string is None
        assert k == 0 or cx.precedences == ()  # k = 0 is plain coverage, with its R
        assert uncovered(cx.order, cdgs, k)
        assert len(cx.prefix) == shortest_dead_prefix(cx.order, cdgs, k)
    return result


@settings(max_examples=200, deadline=None)
@given(plan_sets(), st.integers(0, 3))
def test_recursive_matches_brute_force(inst, k):
    check(*inst, k, "recursive")


@settings(max_examples=100, deadline=None)
@given(plan_sets(max_n=6), st.integers(0, 3))
def test_sat_matches_brute_force(inst, k):
    check(*inst, k, "sat")


@settings(max_examples=60, deadline=None)
@given(plan_sets(max_n=6), st.integers(0, 3))
def test_cpsat_matches_brute_force(inst, k):
    check(*inst, k, "cpsat")


@settings(max_examples=40, deadline=None)
@given(plan_sets(), st.sampled_from(ENGINES))
def test_zero_buffer_is_plain_coverage(inst, engine):
    items, cdgs = inst
    buffered = verify_variant(CoverageInstance.build(items, cdgs), engine)
    plain = verify_coverage(items, cdgs, engine)
    assert buffered.covered == plain.covered
    if not plain.covered:
        assert not any(g.is_compatible(buffered.counterexample.order) for g in cdgs)


@settings(max_examples=40, deadline=None)
@given(plan_sets(max_m=1), st.sampled_from(ENGINES))
def test_buffer_of_n_minus_one_lets_one_plan_cover_everything(inst, engine):
    items, cdgs = inst
    if cdgs:
        assert verify_coverage(items, cdgs, engine, buffer=max(len(items) - 1, 1)).covered


@settings(max_examples=40, deadline=None)
@given(plan_sets(), st.sampled_from(ENGINES))
def test_answer_is_monotone_in_k(inst, engine):
    items, cdgs = inst
    answers = [verify_coverage(items, cdgs, engine, buffer=k).covered for k in range(4)]
    assert answers == sorted(answers)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(plan_sets(max_n=7, max_m=5), st.integers(1, 3), st.sampled_from(ENGINES))
def test_seven_items_match_brute_force(inst, k, engine):
    check(*inst, k, engine)


# --- the worked example of Fig. 8 ----------------------------------------------------

FIG8_ITEMS = ("A", "B", "C", "D")
# Plan 1: A and B at the bottom, C on both, D on C.  Plan 2: D at the bottom, C on
# D, A and B on C.  Plan 3: plan 2 with C and D swapped.
FIG8 = (
    CDG(FIG8_ITEMS, [("A", "C"), ("B", "C"), ("C", "D")]),
    CDG(FIG8_ITEMS, [("D", "C"), ("C", "A"), ("C", "B")]),
    CDG(FIG8_ITEMS, [("C", "D"), ("D", "A"), ("D", "B")]),
)


def test_fig8_split_of_orders_between_plans():
    first_plan = {}
    for order in permutations(FIG8_ITEMS):
        first_plan[order] = next(i for i, g in enumerate(FIG8) if buffer_compatible(order, g, 1).compatible)
    split = [sum(1 for i in first_plan.values() if i == p) for p in range(3)]
    assert split == [12, 8, 4]
    plan1 = [o for o, i in first_plan.items() if i == 0]
    held = [buffer_compatible(o, FIG8[0], 0).overflow_item for o in plan1]
    assert (held.count(None), held.count("C"), held.count("D")) == (2, 4, 6)
    # ACDB, the text's counterexample to plan 1 alone: a later plan packs it with the buffer
    acdb = ("A", "C", "D", "B")
    assert not buffer_compatible(acdb, FIG8[0], 1).compatible
    assert not any(g.is_compatible(acdb) for g in FIG8)
    assert buffer_compatible(acdb, FIG8[2], 1).compatible


@pytest.mark.parametrize("engine", ENGINES)
def test_fig8_needs_the_buffer(engine):
    assert not verify_coverage(FIG8_ITEMS, FIG8, engine).covered
    assert verify_coverage(FIG8_ITEMS, FIG8, engine, buffer=1).covered
    r = verify_coverage(FIG8_ITEMS, FIG8[:2], engine, buffer=1)
    assert not r.covered and uncovered(r.counterexample.order, FIG8[:2], 1)


# --- details -------------------------------------------------------------------------


def test_alg7_prefix_and_stats():
    items = ("a", "b", "c")
    g = CDG(items, [("a", "b"), ("a", "c")])
    prefix, stats = buffered_killing_prefix(items, [g], 1)
    assert prefix == ("b", "c") and stats["calls"] >= 2
    assert buffered_killing_prefix(items, [g], 2)[0] is None
    assert buffered_killing_prefix(items, [], 1)[0] == ("a",)


def test_no_plans_is_uncovered_with_empty_prefix():
    for engine in ENGINES:
        r = verify_coverage(("a", "b"), [], engine, buffer=1)
        assert not r.covered and r.counterexample.prefix == ()


def test_validation_rejects_a_covered_order():
    items = ("a", "b")
    g = CDG(items, [("a", "b")])
    cx = verify_variant(CoverageInstance.build(items, [g]), "recursive").counterexample
    assert cx.order == ("b", "a") and cx.prefix == ("b",)
    validate_buffered_counterexample(items, [g], 0, cx)
    with pytest.raises(InvalidCounterexample):
        validate_buffered_counterexample(items, [g], 1, cx)


def test_cnf_sizes_grow_as_documented():
    items = tuple(NAMES[:5])
    chain = CDG(items, list(zip(items, items[1:])))
    cnf0, _ = buffered_cnf(items, [chain], 0)
    cnf3, _ = buffered_cnf(items, [chain], 3)
    assert cnf3.nv < cnf0.nv  # fewer overflow times, fewer waiting variables
    cnf4, _ = buffered_cnf(items, [chain], 4)  # a plan that cannot overflow: unsatisfiable
    assert [] in cnf4.clauses


def test_proof_is_refused_for_the_buffer_variant():
    with pytest.raises(InputError, match="plain coverage"):
        verify_variant(CoverageInstance.build(("a",), [[]], buffer=1), "sat", proof="x.drup")


# --- command line --------------------------------------------------------------------


def run(argv):
    """The exit status of the command line, whether it returns or exits."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def write(tmp_path, data, name="inst.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("engine", ENGINES)
def test_cli_verify_with_buffer(tmp_path, capsys, engine):
    data = {"items": list(FIG8_ITEMS), "cdgs": [g.to_json() for g in FIG8]}
    path = write(tmp_path, data)
    assert main(["verify", path, "--engine", engine]) == 0
    assert json.loads(capsys.readouterr().out)["covered"] is False
    assert main(["verify", path, "--engine", engine, "--buffer", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["covered"] is True and out["engine"] == engine and out["stats"]["buffer"] == 1
    data["cdgs"] = data["cdgs"][:1]
    data["buffer"] = 1
    assert main(["verify", write(tmp_path, data, "one.json"), "--engine", engine]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["covered"] is False
    order = tuple(out["counterexample"]["order"])
    assert not buffer_compatible(order, FIG8[0], 1).compatible
    assert out["counterexample"]["precedences"] == []


@pytest.mark.parametrize("flag", ["-1", "1.5", "x"])
def test_cli_bad_buffer_flag(tmp_path, capsys, flag):
    path = write(tmp_path, {"items": ["a"], "cdgs": [[]]})
    assert run(["verify", path, "--buffer", flag]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "buffer" in err


@pytest.mark.parametrize("value", [-1, 1.5, "2", True])
def test_instance_file_bad_buffer(tmp_path, capsys, value):
    path = write(tmp_path, {"items": ["a", "b"], "cdgs": [[["a", "b"]]], "buffer": value})
    assert run(["verify", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "buffer" in err and "Traceback" not in err


def test_cli_proof_with_buffer_is_refused(tmp_path, capsys):
    path = write(tmp_path, {"items": ["a", "b"], "cdgs": [[["a", "b"]]], "buffer": 1})
    assert run(["verify", path, "--proof", str(tmp_path / "p.drup")]) == 2
    assert not (tmp_path / "p.drup").exists()
    assert capsys.readouterr().err.count("\n") == 1


def test_time_limit_is_reported():
    from anyorder.encodings.instances import books_instance
    from anyorder.errors import TimeLimitReached

    books = books_instance(10)  # covered, about 5000 calls of Alg. 7 with k = 0
    with pytest.raises(TimeLimitReached) as info:
        verify_variant(books, "recursive", time_limit=1e-9)
    assert info.value.stats["calls"] >= 512


def test_cli_time_limit_exits_3(tmp_path, capsys):
    from anyorder.encodings.instances import books_instance

    books = books_instance(10)
    data = {"items": list(books.items), "cdgs": [g.to_json() for g in books.cdgs],
            "classes": {v: v for v in books.items}}
    path = write(tmp_path, data)
    assert run(["verify", path, "--engine", "recursive", "--time-limit", "1e-9"]) == 3
    assert "time limit" in capsys.readouterr().err
