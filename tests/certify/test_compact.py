"""Compact NDOP rounds (anyorder.certify.compact) answer exactly as the general loop does."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import anyorder.certify.compact as compact
import anyorder.certify.ndop as ndop
from anyorder.certify.compact import compact_route
from anyorder.certify.ndop import certify_ndop
from anyorder.certify.sessions import SatPlainSession
from anyorder.errors import TimeLimitReached
from anyorder.model import Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SlotPoses, SyntheticOracle

BOX = Container("c", 1, 1, 1)


def _items(n: int) -> list[Item]:
    return [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(n)]


class _Plain(SyntheticOracle):
    """The synthetic oracle through ``plan`` itself (its plain path): a subclass, so the loop stays general."""

    def plan(self, *args, **kwargs):
        return super().plan(*args, **kwargs)


def _sessions(monkeypatch, table_after: int, scan_edges: int) -> list:
    opened: list = []

    def open_session(ids, engine, **kwargs):
        opened.append(SatPlainSession(ids, table_after=table_after, scan_edges=scan_edges))
        return opened[-1]

    monkeypatch.setattr(ndop, "open_session", open_session)
    return opened


def _run(oracle, n, options, events=None):
    progress = events.append if events is not None else None
    return certify_ndop(_items(n), BOX, oracle, options, progress=progress)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 7), p=st.sampled_from([0.0, 0.3, 0.5, 1.0]), seed=st.integers(0, 1000),
       table_after=st.sampled_from([0, 3, 30]), scan_edges=st.sampled_from([0, 20, 1000]),
       cap=st.one_of(st.none(), st.integers(1, 400)))
def test_compact_rounds_give_the_general_loops_plans_counterexamples_stats_and_draws(
        n, p, seed, table_after, scan_edges, cap):
    with pytest.MonkeyPatch.context() as monkeypatch:
        opened = _sessions(monkeypatch, table_after, scan_edges)
        entered: list[int] = []
        rounds = compact.compact_rounds

        def spy(*args, **kwargs):
            entered.append(kwargs["done"])
            return rounds(*args, **kwargs)

        monkeypatch.setattr(ndop, "compact_rounds", spy)
        options = CertifyOptions(engine="sat", max_plans=cap)
        fast, general = SyntheticOracle(p, seed=seed), _Plain(p, seed=seed)
        fast_events: list = []
        general_events: list = []
        a = _run(fast, n, options, fast_events)
        b = _run(general, n, options, general_events)
    assert len(entered) <= 1 and len(opened) == 2
    assert (a.certified, a.plans, a.counterexample, a.failure) == (b.certified, b.plans, b.counterexample, b.failure)
    for key in ("plans", "rounds", "oracle_calls", "verify_calls"):
        assert a.stats[key] == b.stats[key]
    assert fast_events == general_events
    assert fast.calls == general.calls and fast.rng.bit_generator.state == general.rng.bit_generator.state
    assert opened[0].stats["calls"] == opened[1].stats["calls"]
    assert opened[0]._table is None or (opened[0]._table.bits == opened[1]._table.bits).all()
    assert all(isinstance(plan.poses, SlotPoses) for plan in a.plans)


def test_a_run_of_eight_items_takes_the_compact_rounds_and_its_certificate_checks(monkeypatch):
    from anyorder.certify.pipeline import certify_item_set
    from anyorder.proofs import check_certificate

    _sessions(monkeypatch, 100, 1000)
    entered: list[int] = []
    rounds = compact.compact_rounds
    monkeypatch.setattr(ndop, "compact_rounds", lambda *a, **k: entered.append(k["done"]) or rounds(*a, **k))
    items = _items(8)
    options = CertifyOptions(mode="ndop", classes="none", engine="sat", max_plans=None)
    doc = certify_item_set(items, [BOX], SyntheticOracle(0.5, seed=8), options).document
    assert entered and entered[0] >= 100  # the table from the 100th plan, the witness the order past 1,000 edges
    general = certify_ndop(items, BOX, _Plain(0.5, seed=8), CertifyOptions(engine="sat", max_plans=None))
    assert general.certified and len(doc["plans"]) == len(general.plans) > entered[0]
    assert check_certificate(doc, abstract=True).valid


def test_the_deadline_stops_compact_rounds_with_the_plans_found(monkeypatch):
    _sessions(monkeypatch, 0, 0)
    calls = [0]

    def stepped(deadline):  # a stepped clock: 25 rounds' worth of time, then none
        calls[0] += 1
        return 1.0 if calls[0] <= 50 else 0.0

    monkeypatch.setattr(compact, "time_left", stepped)
    with pytest.raises(TimeLimitReached) as caught:
        certify_ndop(_items(6), BOX, SyntheticOracle(0.5, seed=1), CertifyOptions(engine="sat", time_limit=1e6))
    stats = caught.value.stats
    assert stats["plans"] == stats["oracle_calls"] == 26  # the first round's plan before the table, 25 compact ones
    assert stats["verify_calls"] == 26  # the 26th compact round ran out of time before its answer


@pytest.mark.parametrize("change", [
    {"buffer": 1}, {"engine": "cpsat"}, {"engine": "recursive"}, {"minimize": "prefix"}, {"counterexamples": 2},
])
def test_other_runs_keep_the_general_loop(change):
    options = CertifyOptions(**change)
    session = ndop.open_session(tuple(f"i{k}" for k in range(4)), options.engine, buffer=options.buffer)
    try:
        assert compact_route(SyntheticOracle(), _items(4), BOX, options, None, session) is None
    finally:
        session.close()
    plain = SatPlainSession(tuple(f"i{k}" for k in range(4)))
    assert compact_route(SyntheticOracle(), _items(4), BOX, CertifyOptions(), {"i0": "a"}, plain) is None
    assert compact_route(_Plain(), _items(4), BOX, CertifyOptions(), None, plain) is None
    assert compact_route(SyntheticOracle(), _items(4), BOX, CertifyOptions(), None, plain) is not None
    assert compact_route(SyntheticOracle(), _items(13), BOX, CertifyOptions(), None,
                         SatPlainSession(tuple(f"i{k}" for k in range(13)))) is None  # no table above 12 items
