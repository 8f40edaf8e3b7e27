"""Container optimisation: the cheapest box with a guarantee, never one without."""

from __future__ import annotations

import pytest

from anyorder.certify.brute import brute_force_coverage
from anyorder.certify.containers import optimise_container
from anyorder.deadline import cpu_clock
from anyorder.errors import InputError
from anyorder.model import Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.synthetic import SyntheticOracle

BOXES = [Container("xl", 1.0, 1.0, 1.0), Container("s", 0.3, 0.3, 0.3), Container("m", 0.5, 0.5, 0.5),
         Container("l", 0.7, 0.7, 0.7)]


def _items(n: int) -> list[Item]:
    return [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(n)]


class PickyOracle(SyntheticOracle):
    """Nothing fits in "s"; in "m" only orders starting with i0 fit (offline packs, NDOP fails)."""

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        if container.name == "s":
            return PlanFailure("too small")
        if container.name == "m":
            first = [("i0", it.id) for it in items if it.id != "i0"]
            try:
                return super().plan(items, container, fixed=fixed, prior=prior,
                                    precedences=list(precedences) + first, buffer=buffer)
            except InputError:
                return PlanFailure("only i0 can go first in m")
        return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)


@pytest.mark.parametrize("mode", ["offline", "ndop", "qop"])
def test_cheapest_first_when_everything_packs(mode):
    oracle = SyntheticOracle(0.5, seed=0)
    if mode == "offline":
        choice = optimise_container(_items(3), BOXES, oracle, offline_only=True)
    else:
        choice = optimise_container(_items(3), BOXES, oracle, CertifyOptions(mode=mode))
    assert choice.container.name == "s"
    assert [a.container for a in choice.attempts] == ["s"]


def test_offline_and_ndop_disagree_and_the_guarantee_is_real():
    offline = optimise_container(_items(3), BOXES, PickyOracle(1.0, seed=0), offline_only=True)
    assert offline.container.name == "m"
    ndop = optimise_container(_items(3), BOXES, PickyOracle(1.0, seed=0), CertifyOptions(mode="ndop"))
    assert ndop.container.name == "l"
    assert [(a.container, a.outcome) for a in ndop.attempts] == [
        ("s", "offline-failed"), ("m", "not-certified"), ("l", "certified")]
    assert [a.detail for a in ndop.attempts[:2]] == ["too small", "only i0 can go first in m"]
    assert brute_force_coverage([i.id for i in _items(3)], [p.cdg for p in ndop.result.plans]) is None
    qop = optimise_container(_items(3), BOXES, PickyOracle(1.0, seed=0), CertifyOptions(mode="qop"))
    assert qop.container.name == "l" and qop.result.certified


def test_large_to_small_returns_the_best_found_in_time():
    with cpu_clock():  # 30 CPU s of this process: a loaded machine does not cut the search short
        choice = optimise_container(_items(3), BOXES, PickyOracle(1.0, seed=0),
                                    CertifyOptions(mode="ndop", strategy="large-to-small", time_limit=30))
    assert choice.container.name == "l"
    assert [a.container for a in choice.attempts][:2] == ["xl", "l"]


def test_no_container_means_no_answer():
    class Never:
        def plan(self, items, container, **kw):
            return PlanFailure("no")

    choice = optimise_container(_items(2), BOXES, Never())
    assert choice.container is None and choice.result is None
    assert all(a.outcome == "offline-failed" for a in choice.attempts)


@pytest.mark.parametrize("options", [CertifyOptions(max_plans=3), CertifyOptions(mode="qop", max_nodes=3)])
def test_caps_give_no_guarantee_and_say_capped(options):
    choice = optimise_container(_items(4), BOXES[:1], SyntheticOracle(1.0, seed=0), options)
    assert choice.container is None and choice.attempts[0].outcome == "capped"
    assert "cap" in choice.attempts[0].detail


def test_an_attempt_file_tells_a_refutation_from_a_cap():
    from anyorder.certify.pipeline import certify_item_set

    refuted = certify_item_set(_items(3), BOXES[2:3], PickyOracle(1.0, seed=0), CertifyOptions(classes="none"))
    assert not refuted.certified and "capped" not in refuted.document
    assert refuted.document["reason"] == "no container of the catalogue has a guarantee"
    capped = certify_item_set(_items(3), BOXES[2:3], SyntheticOracle(1.0, seed=0),
                              CertifyOptions(classes="none", max_plans=2))
    assert capped.document["capped"] == ["m"] and "not refuted: m (plan cap of 2 reached)" in capped.document["reason"]


def test_bad_arguments():
    with pytest.raises(InputError, match="mode"):
        optimise_container(_items(2), BOXES, SyntheticOracle(), CertifyOptions(mode="best"))
    with pytest.raises(InputError, match="time limit"):
        optimise_container(_items(2), BOXES, SyntheticOracle(), CertifyOptions(strategy="large-to-small"))
    with pytest.raises(InputError, match="empty"):
        optimise_container(_items(2), [], SyntheticOracle())


class _Logged(PickyOracle):
    """PickyOracle that logs each request: (box, fixed items, precedences)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log = []

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        self.log.append((container.name, len(fixed or {}), len(precedences)))
        return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)


def test_qop_asks_for_an_offline_plan_only_after_a_search_that_found_none():
    oracle = _Logged(1.0, seed=0)
    qop = optimise_container(_items(3), BOXES, oracle, CertifyOptions(mode="qop"))
    assert qop.container.name == "l" and qop.result.certified
    # s: the search's first request (i0 first) is refused, then the offline check tells it is an offline failure;
    # m: the search finds plans (i0 first) and is refuted when i1 arrives first, with no offline plan asked;
    # l: certified, every request from the search (each with the first arrival first)
    assert [(a.container, a.outcome) for a in qop.attempts] == [
        ("s", "offline-failed"), ("m", "not-certified"), ("l", "certified")]
    assert qop.attempts[0].detail == "too small"
    unconstrained = [box for box, fixed, precedences in oracle.log if not fixed and not precedences]
    assert unconstrained == ["s"]
    assert qop.stats["oracle_calls"] == len(oracle.log)


def test_a_limit_that_runs_out_between_two_boxes_names_the_box_it_cut():
    """The offline check in the first box fails just as the time runs out: the row says which box the limit kept
    from being tried (a timeout), not only the failed check before it."""
    import time

    class SlowFailure(SyntheticOracle):
        def plan(self, items, container, **kwargs):
            time.sleep(0.3)  # past the whole limit, inside the planner's own work
            return PlanFailure("too small")

    result = optimise_container(_items(2), BOXES, SlowFailure(keep_probability=1.0, seed=0),
                                CertifyOptions(mode="ndop", time_limit=0.1))
    assert result.container is None
    assert [a.outcome for a in result.attempts] == ["offline-failed", "timeout"]
    assert result.attempts[1].container == "m"  # the next box by cost after the small one
