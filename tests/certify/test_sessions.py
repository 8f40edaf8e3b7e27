"""Coverage sessions answer every round exactly as a fresh verify_instance on the same CDGs."""

from __future__ import annotations

from itertools import permutations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import NAMES

from anyorder.certify.coverage import ENGINES, verify_instance
from anyorder.certify.ndop import certify_ndop
from anyorder.certify.sessions import (
    ClassStringSession,
    CpsatPlainSession,
    RecursivePlainSession,
    SatBufferSession,
    SatPlainSession,
    open_session,
)
from anyorder.certify.variants import validate_buffered_counterexample, validate_class_counterexample
from anyorder.errors import InputError
from anyorder.model import CDG, Container, CoverageInstance, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.orders import prefix_cover, validate_counterexample

VARIANTS = ("plain", "buffer", "classes")


@st.composite
def rounds(draw, max_n: int = 5, max_rounds: int = 7):
    """Items, a variant, and a random sequence of (CDG, temporary?) steps and 'clear' steps."""
    n = draw(st.integers(1, max_n))
    items = tuple(NAMES[:n])
    steps = []
    for _ in range(draw(st.integers(1, max_rounds))):
        if draw(st.integers(0, 5)) == 0:
            steps.append("clear")
            continue
        perm = draw(st.permutations(items))
        pairs = [(perm[i], perm[j]) for i in range(n) for j in range(i + 1, n)]
        mask = draw(st.integers(0, 2 ** len(pairs) - 1))
        steps.append((CDG(items, [p for b, p in enumerate(pairs) if mask >> b & 1]), draw(st.booleans())))
    variant = draw(st.sampled_from(VARIANTS))
    buffer = draw(st.integers(1, 2)) if variant == "buffer" else draw(st.integers(0, 1)) * (variant == "classes")
    classes = None
    if variant == "classes":
        labels = draw(st.lists(st.sampled_from("xy"), min_size=n, max_size=n))
        classes = dict(zip(items, labels))
    return items, steps, buffer, classes


def check(inst: CoverageInstance, cx, engine: str) -> None:
    fresh = verify_instance(inst, engine)
    assert fresh.covered == (cx is None)
    if cx is None:
        return
    if inst.classes is not None:
        validate_class_counterexample(inst.items, inst.cdgs, inst.classes, inst.buffer, cx)
    elif inst.buffer:
        validate_buffered_counterexample(inst.items, inst.cdgs, inst.buffer, cx)
    else:
        validate_counterexample(inst.items, inst.cdgs, cx)


def replay(session, steps, engine: str) -> None:
    """Apply each step (add a CDG, temporary or not, or clear the temporary ones), checking every round."""
    check(session.instance(), session.counterexample(), engine)
    for step in steps:
        if step == "clear":
            session.clear_temporary()
        else:
            session.add(step[0], temporary=step[1])
        check(session.instance(), session.counterexample(), engine)


@pytest.mark.parametrize("engine", ENGINES)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=rounds())
def test_session_answers_every_round_like_a_fresh_engine(engine, case):
    items, steps, buffer, classes = case
    with open_session(items, engine, buffer=buffer, classes=classes) as session:
        replay(session, steps, engine)


@pytest.mark.parametrize("table_after", [None, 0])
@settings(max_examples=30, deadline=None)
@given(case=rounds(max_n=6, max_rounds=10))
def test_order_witness_past_the_scan_limit_is_valid(table_after, case):
    items, steps, _, _ = case
    session = SatPlainSession(items, scan_edges=0, table_after=table_after)
    try:
        for step in steps:
            if step != "clear":
                session.add(step[0])
                cx = session.counterexample()
                inst = session.instance()
                assert verify_instance(inst, "recursive").covered == (cx is None)
                if cx is not None:
                    validate_counterexample(inst.items, inst.cdgs, cx)
                    assert cx.prefix == cx.order
    finally:
        session.close()


def test_lazy_mode_above_the_transitivity_limit_agrees():
    items = tuple(f"x{i}" for i in range(70))
    session = SatPlainSession(items)
    assert not session.full
    orders = [items, items[::-1]]
    for order in orders:
        session.add(CDG(items, list(zip(order, order[1:]))))
        cx = session.counterexample()
        assert cx is not None
        validate_counterexample(items, session.cdgs, cx)
    session.close()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=rounds(max_n=6, max_rounds=10), switch=st.integers(0, 4))
def test_table_and_solver_sessions_agree_and_the_table_answers_the_first_order_left(case, switch):
    items, steps, _, _ = case
    with SatPlainSession(items, table_after=switch) as table, SatPlainSession(items, table_after=None) as solver:
        for step in [None] + steps:
            if step == "clear":
                table.clear_temporary()
                solver.clear_temporary()
            elif step is not None:
                table.add(step[0], temporary=step[1])
                solver.add(step[0], temporary=step[1])
            mine, theirs = table.counterexample(), solver.counterexample()
            assert (mine is None) == (theirs is None)
            check(table.instance(), mine, "recursive")
            if table.stats.get("table_from_plan") is not None:  # the table answers the first order left
                cdgs = table.cdgs + table.temporary
                left = [q for q in permutations(items) if not any(g.is_compatible(q) for g in cdgs)]
                assert (mine is None and not left) or mine.order == left[0]
            else:  # before the switch the run is the solver's
                assert mine == theirs


def test_open_session_picks_the_incremental_engine():
    items = ("a", "b", "c")
    assert isinstance(open_session(items, "sat"), SatPlainSession)
    assert open_session(items, "sat").table_after == 1000
    assert open_session(tuple(f"x{k}" for k in range(13)), "sat").table_after is None
    assert isinstance(open_session(items, "cpsat"), CpsatPlainSession)
    assert isinstance(open_session(items, "recursive"), RecursivePlainSession)
    assert isinstance(open_session(items, "sat", buffer=1), SatBufferSession)
    assert isinstance(open_session(items, "cpsat", classes=dict.fromkeys(items, "x")), ClassStringSession)
    with pytest.raises(InputError):
        open_session(items, "nope")


def test_virtual_cdgs_are_forgotten_after_clear():
    items = ("a", "b")
    with open_session(items, "sat") as s:
        s.add(CDG(items, [("a", "b")]))
        s.add(prefix_cover(items, ("b",)), temporary=True)
        assert s.counterexample() is None
        s.clear_temporary()
        assert s.counterexample().order == ("b", "a")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("per_round", [1, 3])
def test_ndop_with_sessions_matches_the_combinatorial_count(engine, per_round):
    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(4)]
    r = certify_ndop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=1.0, seed=3),
                     CertifyOptions(engine=engine, counterexamples=per_round, max_plans=None))
    assert r.certified and len({p.order for p in r.plans}) == 24  # p = 1: one plan per order (a batch may repeat one)
    assert r.stats["verify_calls"] >= r.stats["rounds"] + 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=rounds(max_n=6, max_rounds=10))
def test_recursive_memo_is_used_and_every_round_agrees_with_a_fresh_search(case):
    """The kept memo answers like a fresh Alg. 1 run each round; covered prefixes it skips stay covered."""
    items, steps, _, _ = case
    with RecursivePlainSession(items) as session:
        replay(session, steps, "recursive")
        assert session._search.live_count == len(session.cdgs) + len(session.temporary)
        assert all(session._search.present)


def test_recursive_memo_skips_prefixes_proved_covered_in_earlier_rounds():
    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(6)]
    opened = []

    def spy(*args, **kwargs):
        opened.append(open_session(*args, **kwargs))
        return opened[-1]

    import anyorder.certify.ndop as ndop

    real, ndop.open_session = ndop.open_session, spy
    try:
        r = certify_ndop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=0.5, seed=6),
                         CertifyOptions(engine="recursive", max_plans=None))
    finally:
        ndop.open_session = real
    assert r.certified
    assert verify_instance(CoverageInstance(tuple(i.id for i in items), tuple(p.cdg for p in r.plans)), "sat").covered
    assert opened[0].stats["memo_hits"] > 0 and opened[0].stats["memo_prefixes"] > 0


@pytest.mark.parametrize("encoding", ["search", "sets", "times"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=rounds(max_n=6, max_rounds=10), buffer=st.integers(1, 3))
def test_buffer_session_encodings_answer_every_round_like_a_fresh_engine(encoding, case, buffer):
    """The chain search and both buffered formulas (chain of arrival sets; time-indexed blocks), with temporary
    CDGs and clears."""
    items, steps, _, _ = case
    with SatBufferSession(items, buffer, encoding=encoding) as session:
        assert session.encoding == encoding
        replay(session, steps, "recursive")


def test_buffer_session_picks_the_chain_search_for_small_item_counts():
    from anyorder.encodings.buffered_sets import MAX_SET_ITEMS

    small = tuple(f"x{i}" for i in range(MAX_SET_ITEMS))
    large = tuple(f"x{i}" for i in range(MAX_SET_ITEMS + 1))
    assert SatBufferSession(small, 1).encoding == "search"
    assert SatBufferSession(large, 1).encoding == "times"
    for encoding in ("search", "sets"):
        with pytest.raises(InputError):
            SatBufferSession(large, 1, encoding=encoding)
    with pytest.raises(InputError):
        SatBufferSession(small, 1, encoding="nope")


@pytest.mark.parametrize("encoding", ["search", "sets", "times"])
def test_buffered_ndop_run_is_certified_and_checks_with_a_fresh_engine(encoding):
    """A whole buffered NDOP run on one session: certified, and the final plans verified afresh."""
    import anyorder.certify.ndop as ndop

    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(6)]
    real = ndop.open_session
    ndop.open_session = lambda ids, engine, buffer=0, classes=None: SatBufferSession(ids, buffer, encoding=encoding)
    try:
        r = certify_ndop(items, Container("box", 1, 1, 1), SyntheticOracle(keep_probability=1.0, seed=2),
                         CertifyOptions(engine="sat", buffer=1, counterexamples=2, max_plans=None))
    finally:
        ndop.open_session = real
    assert r.certified
    inst = CoverageInstance(tuple(i.id for i in items), tuple(p.cdg for p in r.plans), None, 1)
    assert verify_instance(inst, "recursive").covered
