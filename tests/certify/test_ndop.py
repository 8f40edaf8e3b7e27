"""NDOP-Solve with the synthetic oracle, checked by brute force over every arrival order."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import NAMES

from anyorder.certify.brute import brute_force_coverage
from anyorder.certify.ndop import certify_ndop, serves
from anyorder.graphs import find_cycle
from anyorder.model import CDG, Container, Item, Plan
from anyorder.options import CertifyOptions
from anyorder.orders import prefix_cover
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.synthetic import SyntheticOracle

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)  # the solvers' own tests run without caps

BOX = Container("box", 1.0, 1.0, 1.0)


def _items(n: int) -> list[Item]:
    return [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(n)]


def _classes(n: int, k: int) -> dict[str, str]:
    return {f"i{j}": f"c{j % k}" for j in range(n)}


@pytest.mark.parametrize("engine", ["recursive", "sat", "cpsat"])
@pytest.mark.parametrize("p", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_every_order_has_a_compatible_plan(engine, p, n):
    items = _items(n)
    r = certify_ndop(items, BOX, SyntheticOracle(p, seed=n), UNCAPPED.replace(engine=engine))
    assert r.certified
    ids = [i.id for i in items]
    assert brute_force_coverage(ids, [pl.cdg for pl in r.plans]) is None
    if p == 1.0:
        assert len(r.plans) == [1, 1, 2, 6, 24, 120][n]  # one order per plan: n! plans
    assert r.stats["oracle_calls"] == len(r.plans)


@pytest.mark.parametrize("engine", ["recursive", "sat", "cpsat"])
@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("n", [4, 5])
def test_buffered_ndop_covers_every_order_under_the_buffer(engine, k, n):
    items = _items(n)
    r = certify_ndop(items, BOX, SyntheticOracle(1.0, seed=7), UNCAPPED.replace(engine=engine, buffer=k))
    assert r.certified
    ids = [i.id for i in items]
    assert brute_force_coverage(ids, [pl.cdg for pl in r.plans], buffer=k) is None
    plain = certify_ndop(items, BOX, SyntheticOracle(1.0, seed=7), UNCAPPED.replace(engine=engine))
    assert len(r.plans) < len(plain.plans)


@pytest.mark.parametrize("engine", ["recursive", "sat", "cpsat"])
@pytest.mark.parametrize("n, k", [(4, 2), (5, 2), (5, 3), (6, 2)])
def test_class_ndop_covers_every_class_string(engine, n, k):
    items = _items(n)
    classes = _classes(n, k)
    r = certify_ndop(items, BOX, SyntheticOracle(1.0, seed=3), UNCAPPED.replace(engine=engine), classes=classes)
    assert r.certified
    ids = [i.id for i in items]
    assert brute_force_coverage(ids, [pl.cdg for pl in r.plans], classes=classes) is None


def test_classes_with_buffer():
    items = _items(5)
    classes = _classes(5, 2)
    r = certify_ndop(items, BOX, SyntheticOracle(0.7, seed=1), UNCAPPED.replace(engine="recursive", buffer=1),
                     classes=classes)
    assert r.certified
    assert brute_force_coverage([i.id for i in items], [pl.cdg for pl in r.plans], classes=classes, buffer=1) is None


def test_several_counterexamples_per_round_on_a_pool():
    items = _items(4)
    r = certify_ndop(items, BOX, SyntheticOracle(1.0, seed=0),
                     UNCAPPED.replace(engine="sat", counterexamples=3, workers=2))
    # Parallel rounds trade a few extra plans (two counterexamples may be planned alike) for fewer rounds.
    assert r.certified and len(r.plans) >= 24
    assert r.stats["rounds"] < 24 and r.stats["oracle_calls"] == len(r.plans)
    assert brute_force_coverage([i.id for i in items], [pl.cdg for pl in r.plans]) is None


def test_prefix_cover_covers_exactly_the_orders_with_that_prefix():
    import itertools

    g = prefix_cover(["a", "b", "c", "d"], ["c", "a"])
    ok = [o for o in itertools.permutations("abcd") if g.is_compatible(o)]
    assert sorted(ok) == [("c", "a", "b", "d"), ("c", "a", "d", "b")]


class _Refusing:
    def plan(self, items, container, **kw):
        return PlanFailure("nothing fits", item=items[0].id)


def test_failure_reports_the_counterexample():
    r = certify_ndop(_items(3), BOX, _Refusing(), UNCAPPED.replace(engine="sat"))
    assert not r.certified
    assert r.failure.reason == "nothing fits"
    assert r.counterexample is not None and len(r.counterexample.order) == 3


def test_plan_cap():
    r = certify_ndop(_items(4), BOX, SyntheticOracle(1.0, seed=0), CertifyOptions(max_plans=5))
    assert not r.certified and len(r.plans) == 5 and "cap" in r.failure.reason


def test_fig8_needs_the_buffer():
    """Three explicit plans: no plain NDOP guarantee, but a 1-buffer covers all 4! orders."""
    from anyorder.model import CDG, Plan, Pose
    from anyorder.oracle.table import TableOracle

    ids = ("A", "B", "C", "D")
    edges = ([("A", "C"), ("B", "C"), ("C", "D")], [("D", "C"), ("C", "A"), ("C", "B")],
             [("C", "D"), ("D", "A"), ("D", "B")])
    plans = [Plan(ids, {v: Pose(Pose.identity().rotation, (float(j), float(i), 0.0)) for i, v in enumerate(ids)},
                  CDG(ids, e)) for j, e in enumerate(edges)]
    items = [Item(v, "box:0.1,0.1,0.1") for v in ids]
    for engine in ("recursive", "sat", "cpsat"):
        plain = certify_ndop(items, BOX, TableOracle(plans), UNCAPPED.replace(engine=engine))
        assert not plain.certified and plain.failure.reason == "no listed plan serves the request"
        buffered = certify_ndop(items, BOX, TableOracle(plans), UNCAPPED.replace(engine=engine, buffer=1))
        assert buffered.certified and len(buffered.plans) <= 3
        assert brute_force_coverage(list(ids), [p.cdg for p in buffered.plans], buffer=1) is None


def test_a_time_limit_reports_the_plans_found_so_far():
    from anyorder.errors import TimeLimitReached

    with pytest.raises(TimeLimitReached) as caught:
        certify_ndop(_items(7), BOX, SyntheticOracle(1.0, seed=0), UNCAPPED.replace(engine="recursive", time_limit=0.3))
    assert caught.value.stats["plans"] > 0 and caught.value.stats["verify_calls"] > 0


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n=st.integers(1, 6))
def test_serves_answers_as_the_cycle_search_on_both_edge_sets(data, n):
    items = tuple(NAMES[:n])
    pairs = [(u, v) for u in items for v in items if u != v]
    perm = data.draw(st.permutations(items))
    forward = [(perm[a], perm[b]) for a in range(n) for b in range(a + 1, n)]
    cdg = CDG(items, data.draw(st.lists(st.sampled_from(forward), max_size=6)) if forward else [])
    precedences = data.draw(st.lists(st.sampled_from(pairs), max_size=4)) if pairs else []
    order = tuple(data.draw(st.permutations(items)))[: data.draw(st.integers(0, n))]
    plan = Plan(order, {}, cdg)
    assert serves(plan, precedences) == (find_cycle(items, list(precedences) + list(cdg.edges)) is None)


class _GeneralSynthetic(SyntheticOracle):
    """The synthetic oracle with every request on its general path (the reference for the plain one)."""

    def plan(self, items, container, **kwargs):
        self.calls += 1
        return self.general_plan(items, container, **kwargs)


def test_a_table_session_run_plans_as_the_general_oracle_and_its_certificate_checks(monkeypatch):
    """n = 7, p = 0.5, the table of every order from the 50th plan: the plain path's plans, certified and checked."""
    import anyorder.certify.ndop as ndop
    from anyorder.certify.pipeline import certify_item_set
    from anyorder.certify.sessions import SatPlainSession
    from anyorder.oracle.synthetic import SlotPoses
    from anyorder.proofs import check_certificate

    monkeypatch.setattr(ndop, "open_session", lambda ids, engine, **kw: SatPlainSession(ids, table_after=50))
    items, box = _items(7), Container("c", 1, 1, 1)
    options = CertifyOptions(engine="sat", max_plans=None)
    plain = certify_ndop(items, box, SyntheticOracle(0.5, seed=7), options)
    general = certify_ndop(items, box, _GeneralSynthetic(0.5, seed=7), options)
    assert plain.certified and len(plain.plans) > 100
    assert plain.plans == general.plans
    assert all(isinstance(p.poses, SlotPoses) for p in plain.plans)
    doc = certify_item_set(items, [box], SyntheticOracle(0.5, seed=7),
                           CertifyOptions(mode="ndop", classes="none", engine="sat", max_plans=None)).document
    assert len(doc["plans"]) == len(plain.plans)
    assert check_certificate(doc, abstract=True).valid
