"""QOP revisions on the heightmap planner: a 5-item set the greedy tree refutes, certified, and its certificate checks.

Set 5-0099 of ``docs/scale/datasets/5.jsonl`` in the shipping box: the greedy tree finds no place for the plate
after the two Duplo bricks; revising placements finds a policy, and the independent checker accepts it.  About a
minute of CPU (two QOP searches and the geometric check), so it runs with ``make test-slow``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from anyorder.certify.export import build_certificate
from anyorder.certify.qop import certify_qop
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.options import CertifyOptions
from anyorder.proofs.certificate import load_certificate, save_certificate
from anyorder.proofs.check import check_certificate

DATASET = Path(__file__).resolve().parents[2] / "docs" / "scale" / "datasets" / "5.jsonl"


@pytest.mark.slow
def test_a_set_the_greedy_tree_refutes_is_certified_and_checks(tmp_path: Path) -> None:
    warnings.simplefilter("ignore", UserWarning)
    record = next(r for r in map(json.loads, DATASET.read_text().splitlines()) if r["id"] == "5-0099")
    items = list(items_from_json(record["items"]).items)
    box = next(c for c in default_catalogue() if c.name == "shipping-box")
    options = CertifyOptions(mode="qop")
    greedy = certify_qop(items, box, HeightmapPlanner(), options, revisions=0)
    assert not greedy.certified and "does not fit" in greedy.failure.reason
    oracle = HeightmapPlanner()
    result = certify_qop(items, box, oracle, options)
    assert result.certified and result.stats["revisions"] >= 1
    path = tmp_path / "qop.json"
    save_certificate(build_certificate(result, items, oracle), path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]
