"""Shared QOP subtrees on the heightmap planner: the shared and the unshared search answer alike on a real set.

Set 5-0035 of ``docs/scale/datasets/5.jsonl`` in the shipping box (a 50-node greedy tree before sharing): both
searches certify it, the shared one with no more nodes, and its certificate, written with shared subtrees,
passes the independent checker.  About a minute of CPU, so it runs with ``make test-slow``.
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
def test_the_shared_search_certifies_a_real_set_as_the_unshared_one_does(tmp_path: Path) -> None:
    warnings.simplefilter("ignore", UserWarning)
    record = next(r for r in map(json.loads, DATASET.read_text().splitlines()) if r["id"] == "5-0035")
    items = list(items_from_json(record["items"]).items)
    box = next(c for c in default_catalogue() if c.name == "shipping-box")
    options = CertifyOptions(mode="qop")
    plain = certify_qop(items, box, HeightmapPlanner(), options, share=False)
    oracle = HeightmapPlanner()
    shared = certify_qop(items, box, oracle, options)
    assert plain.certified and shared.certified
    assert shared.stats["nodes"] <= plain.stats["nodes"]
    path = tmp_path / "qop.json"
    save_certificate(build_certificate(shared, items, oracle), path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]
