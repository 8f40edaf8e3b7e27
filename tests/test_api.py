"""The public Python API: plan, certify_items, check, pack and Arrivals, as complete as the command line."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import anyorder
from anyorder.options import OracleOptions
from anyorder.oracle.geometry import place
from anyorder.oracle.items import load_shape

BOXES = {"units": "mm", "items": [{"id": "a", "source": "box:100,80,60"}, {"id": "b", "source": "box:90,70,50"},
                                  {"id": "c", "source": "box:120,60,40"}]}


def test_item_sets_are_iterable_and_accepted_in_every_form(tmp_path):
    path = tmp_path / "items.json"
    path.write_text(json.dumps(BOXES))
    loaded = anyorder.load_items(path)
    assert [i.id for i in loaded] == ["a", "b", "c"] and len(loaded) == 3
    assert anyorder.load_items_data(BOXES) == loaded
    assert anyorder.api.as_item_set(list(loaded)) == loaded
    assert anyorder.api.as_item_set(str(path)) == loaded


def test_round_trip_certify_save_load_check_pack(tmp_path):
    result = anyorder.certify_items(BOXES, container="small-mailer")
    assert isinstance(result, anyorder.CertifyResult) and result.certified and result.container.name == "small-mailer"
    path = tmp_path / "cert.json"
    result.certificate.save(path)
    cert = anyorder.Certificate.load(path)
    assert cert.kind == "ndop" and cert.items == ["a", "b", "c"]
    report = anyorder.check(cert)
    assert report.valid and report.reasons == []
    assert anyorder.check(path).valid
    items = {i.id: i for i in anyorder.load_items_data(BOXES)}
    for order in itertools.permutations("abc"):
        packed = anyorder.pack(cert, list(order))
        assert isinstance(packed.plan, int) and sorted(p.item for p in packed.placed) == ["a", "b", "c"]
        plan = cert.document["plans"][packed.plan]
        for p in packed.placed:
            assert np.allclose(p.local_pose, plan["poses"][p.item], atol=1e-12)
            bounds = place(load_shape(items[p.item]), np.asarray(p.local_pose)).mesh.bounds
            assert np.all(bounds[0] >= -1e-6) and bounds[1][0] <= 0.2 + 1e-6
            assert np.allclose(anyorder.poses.matrix_from_record(p.to_json()), p.matrix, atol=1e-9)


def test_a_tampered_certificate_is_rejected_through_the_api():
    result = anyorder.certify_items(BOXES, container="small-mailer")
    doc = json.loads(json.dumps(result.certificate.document))
    doc["plans"][0]["poses"]["a"][0][3] += 0.5  # out of the box
    report = anyorder.check(doc)
    assert not report.valid and report.reasons


def test_qop_arrivals_one_by_one_match_pack():
    result = anyorder.certify_items(["2 x box:0.1,0.1,0.1", "box:0.2,0.1,0.1"], container="small-mailer",
                                    mode="qop", buffer=1, oracle=OracleOptions("synthetic", seed=2))
    assert result.certified and result.certificate.kind == "qop"
    ids = result.certificate.items
    for order in itertools.permutations(ids):
        session = anyorder.Arrivals(result.certificate)
        steps = [p for v in order for p in session.arrive(v)]
        assert steps == anyorder.pack(result.certificate, list(order)).steps
        assert sorted(p.item for p in steps if p.action == "place") == sorted(ids)
    session = anyorder.Arrivals(result.certificate)
    session.arrive(ids[0])
    with pytest.raises(anyorder.InputError, match="already arrived"):
        session.arrive(ids[0])


def test_plan_gives_poses_scenes_and_the_plan_file(tmp_path):
    result = anyorder.plan(BOXES, "small-mailer")
    assert result.packed and set(result.placements) == {"a", "b", "c"}
    result.save(tmp_path / "plan.json")
    assert json.loads((tmp_path / "plan.json").read_text())["placements"] == result.placements
    written = result.write_scene(tmp_path / "p.glb", steps=True)
    assert [p.name for p in written] == ["p.glb", "p-step01.glb", "p-step02.glb", "p-step03.glb"]
    assert result.write_mjcf(tmp_path / "p.xml").exists()
    nothing = anyorder.plan(["box:0.5,0.5,0.5"], "small-mailer")
    assert not nothing.packed and nothing.reason


def test_errors_are_input_errors():
    with pytest.raises(anyorder.InputError, match="unknown oracle"):
        anyorder.certify_items(BOXES, oracle="magic")
    result = anyorder.certify_items(["2 x box:0.1,0.1,0.1"], container="small-mailer", oracle="synthetic")
    with pytest.raises(anyorder.InputError, match="misses item"):
        anyorder.pack(result.certificate, ["box#1"])
    with pytest.raises(anyorder.InputError, match="need a QOP certificate"):
        anyorder.Arrivals(result.certificate)
