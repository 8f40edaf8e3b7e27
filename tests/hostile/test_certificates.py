"""Certificates are untrusted: check reads only what they embed, or PLY files inside their own folder.

A mesh reference outside the folder, a FIFO, a device, a missing file and a
file of another hash all get an answer in bounded time and memory, and the
missing and mismatched cases share one message (no oracle for which paths exist).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import zlib

import pytest

from conftest import anyorder, python, refused


@pytest.fixture(scope="module")
def certificate(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("cert")
    items = folder / "items.json"
    items.write_text(json.dumps({"items": ["box:0.1,0.1,0.05", "box:0.12,0.1,0.05", "box:0.08,0.1,0.05"]}))
    run = anyorder("certify", items, "-o", folder / "c.json", "--container", "medium-box", "--quiet")
    assert run.code == 0, run.err
    return json.loads((folder / "c.json").read_text())


def _check(tmp_path, doc: dict, *extra: str):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    return anyorder("check", path, *extra, memory_mb=2000, timeout=90)


def _with_mesh(certificate: dict, mesh: dict) -> dict:
    doc = json.loads(json.dumps(certificate))
    doc["items"][0]["mesh"] = mesh
    return doc


def _rejected(run, *words: str) -> str:
    assert run.code == 1, (run.code, run.out, run.err)
    for word in words:
        assert word in run.out, (word, run.out)
    return run.out


def test_the_embedded_mesh_is_standard_ply(certificate) -> None:
    mesh = certificate["items"][0]["mesh"]
    assert mesh["encoding"] == "ply-base64/1"
    raw = base64.b64decode(mesh["data"])
    assert raw.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert hashlib.sha256(raw).hexdigest() == mesh["sha256"]
    import io

    import trimesh

    loaded = trimesh.load(io.BytesIO(raw), file_type="ply", process=False)
    assert len(loaded.faces) == mesh["face_count"]


def test_a_valid_certificate_with_a_mesh_file_beside_it(certificate, tmp_path) -> None:
    mesh = certificate["items"][0]["mesh"]
    raw = base64.b64decode(mesh["data"])
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "a.ply").write_bytes(raw)
    run = _check(tmp_path, _with_mesh(certificate, {"file": "parts/a.ply", "sha256": mesh["sha256"]}))
    assert run.code == 0, run.out


@pytest.mark.parametrize("name", ["/etc/passwd", "../outside.ply", "parts/../../outside.ply", "C:\\\\x.ply"])
def test_paths_outside_the_folder_are_never_read(certificate, tmp_path, name) -> None:
    digest = hashlib.sha256(open("/etc/passwd", "rb").read()).hexdigest()
    _rejected(_check(tmp_path, _with_mesh(certificate, {"file": name, "sha256": digest})),
              "not a relative path inside the certificate's folder")


def test_missing_and_mismatched_files_get_one_message(certificate, tmp_path) -> None:
    (tmp_path / "present.ply").write_bytes(b"ply\nsomething else\n")
    digest = "0" * 64
    missing = _rejected(_check(tmp_path, _with_mesh(certificate, {"file": "absent.ply", "sha256": digest})))
    present = _rejected(_check(tmp_path, _with_mesh(certificate, {"file": "present.ply", "sha256": digest})))
    assert missing.replace("absent", "X") == present.replace("present", "X")


def test_a_fifo_does_not_hang(certificate, tmp_path) -> None:
    os.mkfifo(tmp_path / "pipe.ply")
    _rejected(_check(tmp_path, _with_mesh(certificate, {"file": "pipe.ply", "sha256": "0" * 64})),
              "is not beside the certificate or does not match")


def test_a_link_to_a_device_is_not_followed(certificate, tmp_path) -> None:
    os.symlink("/dev/zero", tmp_path / "zero.ply")
    _rejected(_check(tmp_path, _with_mesh(certificate, {"file": "zero.ply", "sha256": "0" * 64})),
              "not a relative path inside")


def test_a_compressed_bomb_in_the_old_encoding(certificate, tmp_path) -> None:
    bomb = base64.b64encode(zlib.compress(b"\0" * (400 * 2**20), 9)).decode()
    mesh = {"encoding": "zlib-base64-f64-i32/1", "vertex_count": 8, "face_count": 12, "data": bomb, "sha256": "0" * 64}
    _rejected(_check(tmp_path, _with_mesh(certificate, mesh)), "wrong length")
    mesh.update(vertex_count=10**9, face_count=10**9)
    _rejected(_check(tmp_path, _with_mesh(certificate, mesh)), "counts must be whole numbers up to")


def test_a_ply_header_claiming_a_billion_vertices(certificate, tmp_path) -> None:
    raw = base64.b64decode(certificate["items"][0]["mesh"]["data"]).replace(b"element vertex 8\n",
                                                                             b"element vertex 999999999\n")
    mesh = {"encoding": "ply-base64/1", "data": base64.b64encode(raw).decode(), "sha256": hashlib.sha256(raw).hexdigest(),
            "vertex_count": 8, "face_count": 12}
    _rejected(_check(tmp_path, _with_mesh(certificate, mesh)), "more than 2000000 vertices")


@pytest.mark.parametrize("literal", ["1500000000", "99999999999999999999"])
def test_huge_proof_literals_are_bounded(literal) -> None:
    # A formula unit propagation alone cannot refute, so the checker must read the proof lines.
    code = ("from anyorder.proofs.drup import check_drup; "
            f"r = check_drup([[1, 2], [-1, 2], [1, -2], [-1, -2]], ['{literal} 0', '2 0', '0']); "
            "print(r.valid, r.line, r.reason)")
    out = python(code, memory_mb=1000)
    assert out.startswith("False 1 ") and "past the limit of 10000000" in out, out


def test_a_results_file_sized_certificate_is_refused_unread(tmp_path) -> None:
    path = tmp_path / "big.json"
    with open(path, "wb") as fh:
        fh.truncate(128 * 2**20)
    refused(anyorder("check", path, memory_mb=1000), "larger than the limit of 64 MiB")


def test_a_pose_scaled_by_4e_7_is_not_rigid(certificate, tmp_path) -> None:
    doc = json.loads(json.dumps(certificate))
    plan = doc["plans"][0]
    item = next(iter(plan["poses"]))
    pose = plan["poses"][item]
    for row in range(3):
        for col in range(3):
            pose[row][col] *= 1 + 4e-7
    out = _rejected(_check(tmp_path, doc), "not a rigid transform", "allowed 1 +- 1e-06")
    assert "reflection" not in out


@pytest.mark.parametrize("line", ["1000000000000 0 1 2 0", "5 3000000000 0 1 0", "99999999999999999999 0 1 0"])
def test_huge_lrat_ids_and_literals_are_bounded(line) -> None:
    code = ("from anyorder.proofs.drup import check_lrat; "
            f"r = check_lrat([[1, 2], [-1, 2], [1, -2], [-1, -2]], ['{line}']); print(r.valid, r.line, r.reason)")
    out = python(code, memory_mb=1500)
    assert out.startswith("False 1 ") and "past the limit of 10000000" in out, out
