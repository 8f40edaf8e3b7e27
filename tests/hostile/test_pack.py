"""pack refuses what check rejects, and with --no-check still never acts outside the claim."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT, _MAIN, anyorder


@pytest.fixture(scope="module")
def qop(tmp_path_factory):
    folder = tmp_path_factory.mktemp("qop")
    items = folder / "items.json"
    items.write_text(json.dumps({"items": ["box:0.1,0.1,0.1", {"id": "tuna", "source": "cylinder:0.04,0.05"},
                                           {"id": "m", "source": "box:0.1,0.2,0.1"}]}))
    cert = folder / "c.json"
    run = anyorder("certify", items, "-o", cert, "--mode", "qop", "--oracle", "synthetic", "--container",
                   "shipping-box", "--quiet")
    assert run.code == 0, run.err
    return json.loads(cert.read_text())


def _tuna_child(doc: dict) -> dict:
    return next(c for c in doc["policy"]["root"]["children"] if c["arrival"] == "tuna")


def _write(tmp_path, doc: dict):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_hold_past_the_claimed_buffer_is_refused_with_or_without_check(qop, tmp_path) -> None:
    doc = json.loads(json.dumps(qop))
    child = _tuna_child(doc)
    child["packed"], child["buffer"] = [], ["tuna"]
    path = _write(tmp_path, doc)
    assert anyorder("check", path).code == 1
    run = anyorder("pack", path, "tuna")
    assert run.code == 1 and "rejected" in run.message and "buffer of 0" in run.message
    assert "hold" not in run.out
    run = anyorder("pack", path, "tuna", "--no-check")
    assert run.code == 1 and "more than the buffer of 0" in run.message
    assert "hold tuna" not in run.out


def test_a_leaf_naming_a_missing_plan_is_refused(qop, tmp_path) -> None:
    doc = json.loads(json.dumps(qop))
    _tuna_child(doc)["leaf"]["plan"] = 999
    run = anyorder("pack", _write(tmp_path, doc), "--no-check", "tuna")
    assert run.code == 1 and "names plan 999" in run.message


def test_a_placement_before_arrival_is_refused(qop, tmp_path) -> None:
    doc = json.loads(json.dumps(qop))
    child = _tuna_child(doc)
    child["packed"].append(["m", child["packed"][0][1]])
    run = anyorder("pack", _write(tmp_path, doc), "--no-check", "tuna")
    assert run.code == 1 and "before it arrives" in run.message


def test_flags_may_follow_the_certificate(qop, tmp_path) -> None:
    path = _write(tmp_path, qop)
    run = anyorder("pack", path, "--json", "tuna", "m")
    assert run.code == 0, run.err
    assert [json.loads(line)["arrival"] for line in run.out.splitlines()] == ["tuna", "m"]


def test_a_closed_pipe_is_not_a_traceback(qop, tmp_path) -> None:
    path = _write(tmp_path, qop)
    reader = subprocess.Popen(["head", "-1"], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL)
    writer = subprocess.run([sys.executable, "-c", _MAIN, "pack", str(path), "--json"], input="m\n" * 20000,
                            stdout=reader.stdin, stderr=subprocess.PIPE, text=True, timeout=60,
                            env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    reader.stdin.close()
    reader.wait(timeout=10)
    assert "Traceback" not in writer.stderr and "Error" not in writer.stderr, writer.stderr
    assert writer.returncode == 0
