"""A QOP plan made with items already placed (fixed) keeps the loads of those items possible."""

from __future__ import annotations

import warnings
from pathlib import Path

from anyorder.certify.pipeline import certify_item_set
from anyorder.demo import DEMO_ITEMS
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.options import CertifyOptions
from anyorder.proofs.certificate import load_certificate, save_certificate
from anyorder.proofs.check import check_certificate


def test_the_demo_qop_certificate_passes_the_checker(tmp_path: Path) -> None:
    # One of its plans sets the tuna can on the second gelatin box, overhanging the first, which that planner
    # call had as a fixed item: the CDG must keep the first gelatin box before the can.
    warnings.simplefilter("ignore", UserWarning)
    items = list(items_from_json({"items": list(DEMO_ITEMS)}).items)
    outcome = certify_item_set(items, default_catalogue(), HeightmapPlanner(), CertifyOptions(mode="qop"))
    assert outcome.certified
    path = tmp_path / "qop.json"
    save_certificate(outcome.document, path)
    report = check_certificate(load_certificate(path), tmp_path)
    assert report.valid, report.reasons[:3]
