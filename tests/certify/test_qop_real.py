"""QOP on the heightmap planner with real 5-item sets of ``docs/scale/datasets/5.jsonl`` in the shipping box.

* Revisions: set 5-0099, where the greedy tree finds no place for the plate after the two Duplo bricks; revising
  placements finds a policy, and the independent checker accepts it.
* Shared subtrees: set 5-0035 (a 50-node greedy tree before sharing); the shared and the unshared search both
  certify it, the shared one with no more nodes, and its certificate, written with shared subtrees, passes the
  independent checker.

Both search the tree (``floor_first=False``): in the shipping box a floor-only plan of either set packs in every
order, which would make the tree one leaf.  About a minute of CPU each (two QOP searches and the geometric check), so they run with ``make test-slow``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from anyorder.certify.export import build_certificate
from anyorder.certify.qop import QopResult, certify_qop
from anyorder.model import Container, Item
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.options import CertifyOptions
from anyorder.proofs.certificate import load_certificate, save_certificate
from anyorder.proofs.check import check_certificate

DATASET = Path(__file__).resolve().parents[2] / "docs" / "scale" / "datasets" / "5.jsonl"
OPTIONS = CertifyOptions(mode="qop")


def _set_in_shipping_box(set_id: str) -> tuple[list[Item], Container]:
    warnings.simplefilter("ignore", UserWarning)
    record = next(r for r in map(json.loads, DATASET.read_text().splitlines()) if r["id"] == set_id)
    box = next(c for c in default_catalogue() if c.name == "shipping-box")
    return list(items_from_json(record["items"]).items), box


def _assert_certificate_checks(result: QopResult, items: list[Item], oracle: HeightmapPlanner, tmp_path: Path) -> None:
    path = tmp_path / "qop.json"
    save_certificate(build_certificate(result, items, oracle), path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]


@pytest.mark.slow
def test_a_set_the_greedy_tree_refutes_is_certified_and_checks(tmp_path: Path) -> None:
    items, box = _set_in_shipping_box("5-0099")
    greedy = certify_qop(items, box, HeightmapPlanner(), OPTIONS, revisions=0, floor_first=False)
    assert not greedy.certified and "does not fit" in greedy.failure.reason
    oracle = HeightmapPlanner()
    result = certify_qop(items, box, oracle, OPTIONS, floor_first=False)
    assert result.certified and result.stats["revisions"] >= 1
    _assert_certificate_checks(result, items, oracle, tmp_path)


@pytest.mark.slow
def test_the_shared_search_certifies_a_real_set_as_the_unshared_one_does(tmp_path: Path) -> None:
    items, box = _set_in_shipping_box("5-0035")
    plain = certify_qop(items, box, HeightmapPlanner(), OPTIONS, share=False, floor_first=False)
    oracle = HeightmapPlanner()
    shared = certify_qop(items, box, oracle, OPTIONS, floor_first=False)
    assert plain.certified and shared.certified
    assert shared.stats["nodes"] <= plain.stats["nodes"]
    _assert_certificate_checks(shared, items, oracle, tmp_path)
