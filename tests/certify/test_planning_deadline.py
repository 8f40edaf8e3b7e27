"""The certifiers' time limit reaches inside planner calls, so a long call stops at the deadline."""

from __future__ import annotations

import contextlib
import pickle
import time
import warnings

import pytest

from anyorder import deadline as limits
from anyorder.certify.containers import optimise_container
from anyorder.certify.ndop import certify_ndop
from anyorder.certify.qop import certify_qop
from anyorder.deadline import check_planning_deadline, cpu_clock, planning_deadline, seconds_left
from anyorder.errors import TimeLimitReached
from anyorder.model import Container, Item, Plan
from anyorder.options import CertifyOptions
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.synthetic import SyntheticOracle

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)  # the solvers' own tests run without caps

BOX = Container("box", 1.0, 1.0, 1.0)
ITEMS = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]


class StallingOracle(SyntheticOracle):
    """A planner that works far longer than any limit here, polling the deadline as a real one does."""

    def __init__(self, stall_in: str | None = None) -> None:
        super().__init__(0.5, seed=0)
        self.stall_in = stall_in

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        if self.stall_in is None or container.name == self.stall_in:
            for _ in range(3000):  # 30 s at most
                check_planning_deadline({"stalled": True})
                time.sleep(0.01)
            return PlanFailure("the deadline never reached the planner")
        return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)


class TimeLeftOracle(SyntheticOracle):
    """Fails every request, naming the seconds its caller left it (readable across processes)."""

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        return PlanFailure(f"{seconds_left()!r}")


def test_nested_deadlines_keep_the_earlier_one():
    assert seconds_left() is None
    with planning_deadline(100.0):
        with planning_deadline(1000.0):
            assert seconds_left() <= 100.0
        with planning_deadline(None):
            assert seconds_left() <= 100.0
        with planning_deadline(1.0):
            assert seconds_left() <= 1.0
        assert 1.0 < seconds_left() <= 100.0
    assert seconds_left() is None


def test_a_passed_deadline_raises_with_the_stats_and_survives_pickling():
    with planning_deadline(0.0), pytest.raises(TimeLimitReached) as caught:
        check_planning_deadline({"candidates": 4})
    copy = pickle.loads(pickle.dumps(caught.value))
    assert copy.seconds == 0.0 and copy.stats == {"candidates": 4}
    assert str(copy) == str(caught.value)


def test_the_heightmap_planner_stops_at_the_deadline_and_packs_without_one():
    planner = HeightmapPlanner(resolution=0.01)
    items = [Item("a", "box:0.1,0.1,0.05"), Item("b", "box:0.1,0.1,0.05")]
    box = Container("c", 0.2, 0.1, 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        with planning_deadline(0.0), pytest.raises(TimeLimitReached):
            planner.plan(items, box)
        assert isinstance(planner.plan(items, box), Plan)


def test_ndop_stops_inside_a_long_planner_call():
    with pytest.raises(TimeLimitReached) as caught:
        certify_ndop(ITEMS, BOX, StallingOracle(), UNCAPPED.replace(time_limit=0.3))
    assert caught.value.seconds == 0.3
    assert caught.value.stats["oracle_calls"] == 1 and "stalled" not in caught.value.stats


@pytest.mark.parametrize("workers", [1, 2])
def test_ndop_hands_its_remaining_time_to_every_planner_call(workers):
    result = certify_ndop(ITEMS, BOX, TimeLeftOracle(),
                          UNCAPPED.replace(time_limit=50.0, workers=workers, counterexamples=2))
    assert not result.certified
    left = float(result.failure.reason)
    assert 0.0 < left <= 50.0


@pytest.mark.parametrize("clock", ["wall", "cpu"])
@pytest.mark.parametrize("mode", ["ndop", "qop"])
def test_every_planner_call_gets_the_time_left_on_the_limit_clock(mode, clock):
    certify = certify_ndop if mode == "ndop" else certify_qop
    with cpu_clock() if clock == "cpu" else contextlib.nullcontext():
        result = certify(ITEMS, BOX, TimeLeftOracle(), UNCAPPED.replace(time_limit=50.0))
    assert not result.certified
    assert 0.0 < float(result.failure.reason) <= 50.0


def test_without_a_limit_planner_calls_get_no_deadline():
    result = certify_ndop(ITEMS, BOX, TimeLeftOracle(), UNCAPPED)
    assert result.failure.reason == "None"


def test_qop_stops_inside_a_long_planner_call():
    with pytest.raises(TimeLimitReached) as caught:
        certify_qop(ITEMS, BOX, StallingOracle(), UNCAPPED.replace(time_limit=0.3))
    assert caught.value.seconds == 0.3
    assert caught.value.stats["oracle_calls"] == 1 and "stalled" not in caught.value.stats


def test_container_optimisation_stops_inside_an_offline_check():
    boxes = [Container("s", 0.5, 0.5, 0.5), BOX]
    choice = optimise_container(ITEMS, boxes, StallingOracle(stall_in="s"), CertifyOptions(time_limit=0.3))
    assert choice.container is None
    assert [(a.container, a.outcome) for a in choice.attempts] == [("s", "timeout")]


@contextlib.contextmanager
def stepped_clock():
    """A limit clock that stands still until the test moves it (``reading[0] += s``): the same on any machine."""
    reading = [0.0]
    token = limits._CLOCK.set(lambda: reading[0])
    try:
        yield reading
    finally:
        limits._CLOCK.reset(token)


class SlowOfflineOracle(SyntheticOracle):
    """The offline check takes 0.4 s of the limit clock; every later request fails, naming the seconds left to it."""

    def __init__(self, clock: list[float]) -> None:
        super().__init__(1.0, seed=0)  # chain CDGs: the offline plan alone never covers every order
        self.clock = clock

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        if not precedences and not fixed:
            self.clock[0] += 0.4
            return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)
        return PlanFailure(f"{seconds_left()!r}")


def test_the_offline_check_counts_against_the_limit():
    # On the stepped clock only the offline check spends time, so no machine is too slow for the rest to fit.
    with stepped_clock() as clock:
        choice = optimise_container(ITEMS, [BOX], SlowOfflineOracle(clock), CertifyOptions(mode="ndop", time_limit=1.0))
    assert choice.container is None
    left = float(choice.last_refuted.failure.reason)
    # 1 s less the 0.4 s of the offline check, not a fresh second
    assert 0.0 < left <= 0.6 and left == pytest.approx(0.6)


def test_qop_spends_no_offline_check_before_its_search():
    with stepped_clock() as clock:
        choice = optimise_container(ITEMS, [BOX], SlowOfflineOracle(clock), CertifyOptions(mode="qop", time_limit=1.0))
    assert choice.container is None and [a.outcome for a in choice.attempts] == ["not-certified"]
    # the search's first request had the whole second; the offline check came after the search found no plan,
    # and told a refutation (the box packs offline) from an offline failure
    assert float(choice.last_refuted.failure.reason) == pytest.approx(1.0)
    assert clock[0] == pytest.approx(0.4) and choice.stats["oracle_calls"] == 2


def test_a_timed_out_box_counts_its_planner_calls():
    choice = optimise_container(ITEMS, [BOX], StallingOracle(stall_in=None), CertifyOptions(time_limit=0.3))
    assert [a.outcome for a in choice.attempts] == ["timeout"]
    assert choice.stats["oracle_calls"] == 1  # the offline check that ran out of time


class StallAfterOffline(StallingOracle):
    """Packs the offline check at once, then stalls in every request with precedences."""

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):
        if not precedences and not fixed:
            return SyntheticOracle.plan(self, items, container, prior=prior, buffer=buffer)
        return super().plan(items, container, fixed=fixed, prior=prior, precedences=precedences, buffer=buffer)


@pytest.mark.parametrize("mode, calls", [("ndop", 2), ("qop", 1)])
def test_a_timed_out_certification_counts_the_calls_it_made(mode, calls):
    choice = optimise_container(ITEMS, [BOX], StallAfterOffline(), CertifyOptions(mode=mode, time_limit=0.5))
    assert [a.outcome for a in choice.attempts] == ["timeout"]
    # NDOP: the offline check and the stalled call; QOP asks for no offline plan first: the stalled call
    assert choice.stats["oracle_calls"] == calls
