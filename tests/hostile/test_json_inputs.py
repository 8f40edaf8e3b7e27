"""Every JSON file read is held to one size and one depth limit, and says which line is bad."""

from __future__ import annotations

import json

import pytest

from conftest import anyorder, refused

DEEP = "[" * 100_000


def _deep_dataset(tmp_path):
    path = tmp_path / "d.jsonl"
    path.write_text(json.dumps({"id": "a", "items": ["ycb:062_dice"]}) + "\n" + DEEP + "\n")
    return ["batch", path, "-o", tmp_path / "r.jsonl", "--workers", "0", "--oracle", "synthetic"]


CASES = {
    "instance": lambda p: ["verify", p],
    "items": lambda p: ["plan", p],
    "certificate": lambda p: ["check", p],
    "catalogue": lambda p: ["plan", "--containers", p, p.parent / "items.json"],
    "results": lambda p: ["report", p],
}


@pytest.mark.parametrize("what", sorted(CASES))
def test_deep_json_is_one_line(tmp_path, what) -> None:
    path = tmp_path / ("deep.jsonl" if what == "results" else "deep.json")
    path.write_text(DEEP)
    (tmp_path / "items.json").write_text('{"items": ["box:0.1,0.1,0.1"]}')
    refused(anyorder(*CASES[what](path)), "nested deeper than 100 levels" if what != "results" else "no complete")


def test_deep_json_in_a_dataset_line(tmp_path) -> None:
    refused(anyorder(*_deep_dataset(tmp_path)), "line 2", "nested deeper")


def test_deep_policy_of_3000_levels_is_refused_at_reading(tmp_path) -> None:
    node: dict = {"arrival": None, "item": None, "packed": [], "buffer": [], "children": []}
    root = node
    for _ in range(3000):
        child = {"arrival": "a", "item": "a", "packed": [], "buffer": [], "children": []}
        node["children"].append(child)
        node = child
    import sys

    sys.setrecursionlimit(20000)
    doc = {"format": "anyorder-certificate/1", "claim": {"kind": "qop", "buffer": 0}, "items": [], "plans": [],
           "policy": {"root": root}}
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    refused(anyorder("check", path), "nested deeper")
    refused(anyorder("pack", path, "--no-check", "a"), "nested deeper")


def test_oversized_json_is_refused_before_reading(tmp_path) -> None:
    path = tmp_path / "big.json"
    with open(path, "wb") as fh:
        fh.truncate(65 * 2**20)  # sparse: costs no disk
    refused(anyorder("check", path, memory_mb=1500), "larger than the limit of 64 MiB")


def test_a_device_as_input_is_capped(tmp_path) -> None:
    refused(anyorder("verify", "/dev/zero", memory_mb=1500), "larger than the limit")


def test_not_utf8_is_one_line(tmp_path) -> None:
    path = tmp_path / "i.json"
    path.write_bytes(b"\xff\xfe{}")
    refused(anyorder("verify", path), "not UTF-8")


def test_unsafe_dataset_ids_are_refused(tmp_path) -> None:
    path = tmp_path / "d.jsonl"
    lines = [{"id": "sub/dir/x", "items": ["box:0.1,0.1,0.1"]}, {"id": "../../escaped_cert", "items": ["box:0.1,0.1,0.1"]},
             {"id": "/abs", "items": ["box:0.1,0.1,0.1"]}, {"id": "ok-1", "items": ["box:0.1,0.1,0.1"]}]
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))
    certs = tmp_path / "out" / "inner"
    line = refused(anyorder("batch", path, "-o", tmp_path / "r.jsonl", "--workers", "0", "--oracle", "synthetic",
                            "--certificates", certs), "3 bad lines", "not a safe name")
    assert "'sub/dir/x'" in line and "'../../escaped_cert'" in line and "'/abs'" in line
    assert not (tmp_path / "escaped_cert.json").exists() and not (tmp_path / "r.jsonl").exists()
