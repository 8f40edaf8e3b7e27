"""NDOP's last question before a refutation: a floor-only plan that covers every order alone.

An oracle that refuses every counterexample (it packs only the natural order) but offers the heightmap planner's
floor-only planner: NDOP is certified by that one plan, the certificate checks, and without the question the
same run is refuted.  Where the floor is too small the refutation stands, a planner call later.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from anyorder.certify.export import build_certificate
from anyorder.certify.ndop import certify_ndop
from anyorder.model import Container, Edge, Item, ItemId, Plan, Pose
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.options import CertifyOptions
from anyorder.proofs.certificate import load_certificate, save_certificate
from anyorder.proofs.check import check_certificate

OPTIONS = CertifyOptions(mode="ndop")


class NaturalOrderOnly:
    """The heightmap planner, refusing every request with precedences (a counterexample)."""

    def __init__(self) -> None:
        self.planner = HeightmapPlanner(resolution=0.01)

    def plan(self, items: Sequence[Item], container: Container, *, fixed: Mapping[ItemId, Pose] | None = None,
             prior: Plan | None = None, precedences: Sequence[Edge] = (), buffer: int = 0) -> Plan | PlanFailure:
        if precedences:
            return PlanFailure("refused: this oracle packs the natural order only")
        return self.planner.plan(items, container, fixed=fixed, prior=prior, buffer=buffer)

    def floor_only_planner(self) -> HeightmapPlanner:
        return self.planner.floor_only_planner()


def _stacked_start(items: list[Item], box: Container) -> Plan:
    plan = HeightmapPlanner(resolution=0.01).plan(items, box)
    assert isinstance(plan, Plan) and plan.cdg.edges  # stacked: some order is not covered
    return plan


def test_a_refused_counterexample_is_answered_by_an_edgeless_floor_plan(tmp_path: Path) -> None:
    items = [Item("slab", "box:0.14,0.12,0.02"), Item("brick", "box:0.06,0.05,0.04"), Item("cube", "box:0.04,0.04,0.04")]
    box = Container("tray", 0.30, 0.20, 0.12)
    # a stacked first plan (packed in a box as small as the slab) leaves orders uncovered; the tray's own offline
    # plan would stand everything on its floor and cover them all
    start = _stacked_start(items, Container("tight", 0.15, 0.13, 0.12))
    oracle = NaturalOrderOnly()
    refuted = certify_ndop(items, box, oracle, OPTIONS, initial_plans=[start], floor_fallback=False)
    assert not refuted.certified and "refused" in refuted.failure.reason
    result = certify_ndop(items, box, oracle, OPTIONS, initial_plans=[start])
    assert result.certified and result.stats["floor_plan"] and len(result.plans) == 1
    assert result.plans[0].cdg.edges == () and result.stats["oracle_calls"] == refuted.stats["oracle_calls"] + 1
    path = tmp_path / "ndop.json"
    save_certificate(build_certificate(result, items, oracle.planner), path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]


def test_a_floor_too_small_leaves_the_refutation() -> None:
    items = [Item(f"slab{k}", "box:0.11,0.11,0.03") for k in range(2)] + [Item("tile", "box:0.05,0.05,0.03")]
    box = Container("narrow", 0.12, 0.12, 0.10)  # too low for a slab on its edge: only a stack packs them
    oracle = NaturalOrderOnly()
    start = _stacked_start(items, box)
    plain = certify_ndop(items, box, oracle, OPTIONS, initial_plans=[start], floor_fallback=False)
    asked = certify_ndop(items, box, oracle, OPTIONS, initial_plans=[start])
    assert not plain.certified and not asked.certified and "floor_plan" not in asked.stats
    assert asked.failure.reason.startswith(plain.failure.reason)  # and says what the floor-only planner found
    assert "every item on the floor was tried as well: the items' smallest footprints need more floor" in asked.failure.reason
    assert asked.stats["oracle_calls"] == plain.stats["oracle_calls"] + 1
