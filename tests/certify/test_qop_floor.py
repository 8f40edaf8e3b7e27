"""QOP's first question: a plan with every item on the floor that packs in every arrival order.

* When the floor-only plan has no CDG edges the policy tree is its one leaf: one plan, one planner call, and the
  independent checker accepts the certificate (every subset of the items is checked as a pile).
* When the floor cannot hold the items the search is the one without the question, a planner call more.
* An oracle without a floor-only planner is searched as before.
* A refutation says what the floor-only planner found.
"""

from __future__ import annotations

from pathlib import Path

from anyorder.certify.export import build_certificate
from anyorder.certify.qop import certify_qop
from anyorder.model import Container, Item
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.options import CertifyOptions
from anyorder.proofs.certificate import load_certificate, save_certificate
from anyorder.proofs.check import check_certificate

OPTIONS = CertifyOptions(mode="qop")
ITEMS = [Item("slab", "box:0.12,0.10,0.03"), Item("brick", "box:0.08,0.06,0.05"), Item("can", "cylinder:0.03,0.07")]


def test_an_edgeless_floor_plan_is_the_whole_tree_and_checks(tmp_path: Path) -> None:
    box = Container("tray", 0.30, 0.20, 0.12)
    oracle = HeightmapPlanner(resolution=0.01)
    result = certify_qop(ITEMS, box, oracle, OPTIONS)
    assert result.certified
    assert (result.stats["nodes"], result.stats["leaves"], result.stats["plans"], result.stats["oracle_calls"]) == (1, 1, 1, 1)
    assert result.root is not None and result.root.leaf_plan == 0 and result.plans[0].cdg.edges == ()
    path = tmp_path / "qop.json"
    save_certificate(build_certificate(result, ITEMS, oracle), path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]
    assert report.stats["geometry"]["down_sets"] == 2 ** len(ITEMS)
    searched = certify_qop(ITEMS, box, HeightmapPlanner(resolution=0.01), OPTIONS, floor_first=False)
    assert searched.certified and searched.stats["nodes"] > 1  # without the question the tree branches


def test_a_floor_too_small_leaves_the_search_as_it_was() -> None:
    # too low for a slab to stand on its edge: only a stack packs them
    items = [Item(f"slab{k}", "box:0.11,0.11,0.03") for k in range(2)] + [Item("tile", "box:0.05,0.05,0.03")]
    box = Container("narrow", 0.12, 0.12, 0.10)
    asked = certify_qop(items, box, HeightmapPlanner(resolution=0.01), OPTIONS)
    plain = certify_qop(items, box, HeightmapPlanner(resolution=0.01), OPTIONS, floor_first=False)
    assert asked.certified == plain.certified
    if not asked.certified:
        assert asked.failure.reason.startswith(plain.failure.reason) and "on the floor was tried" in asked.failure.reason
    assert asked.stats["oracle_calls"] == plain.stats["oracle_calls"] + 1
    for key in ("nodes", "leaves", "plans"):
        assert asked.stats[key] == plain.stats[key]
    assert all(a.order == b.order and a.cdg.edges == b.cdg.edges for a, b in zip(asked.plans, plain.plans))


def test_an_oracle_without_a_floor_planner_is_searched_as_before() -> None:
    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]
    box = Container("box", 1, 1, 1)
    first = certify_qop(items, box, SyntheticOracle(keep_probability=0.0, seed=0), OPTIONS)
    second = certify_qop(items, box, SyntheticOracle(keep_probability=0.0, seed=0), OPTIONS, floor_first=False)
    assert first.stats == {**second.stats, "seconds": first.stats["seconds"], "oracle_seconds": first.stats["oracle_seconds"]}


class _NothingAroundFixedItems(HeightmapPlanner):
    """The heightmap planner, refusing every request with items already in the box."""

    def plan(self, items, container, *, fixed=None, prior=None, precedences=(), buffer=0):  # type: ignore[override]
        if fixed:
            return PlanFailure("refused: this planner plans an empty box only")
        return super().plan(items, container, prior=prior, precedences=precedences, buffer=buffer)


def test_a_refutation_says_what_the_floor_only_planner_found() -> None:
    items = [Item(f"slab{k}", "box:0.11,0.11,0.03") for k in range(2)] + [Item("tile", "box:0.05,0.05,0.03")]
    box = Container("narrow", 0.12, 0.12, 0.10)  # one stack of three: some arrival needs a plan around another
    result = certify_qop(items, box, _NothingAroundFixedItems(resolution=0.01), OPTIONS)
    assert not result.certified and result.failure.reason.startswith("refused")
    assert ("a plan with every item on the floor was tried as well: the items' smallest footprints need more floor"
            in result.failure.reason)
