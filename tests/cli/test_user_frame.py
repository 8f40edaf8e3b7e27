"""Poses for the user's own mesh: units, the frame offset, and round trips through plan, certify and pack."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from anyorder.cli import main
from anyorder.model import Item
from anyorder.oracle.geometry import place
from anyorder.oracle.items import load_items, load_shape, mesh_frame
from anyorder.poses import matrix_from_record


def _cone_mm(folder: Path) -> Path:
    """A can 40 mm across and 50 mm high, centred far from the file's origin."""
    mesh = trimesh.creation.cylinder(radius=20.0, height=50.0, sections=24)
    mesh.apply_translation([130.0, -40.0, 12.0])
    path = folder / "cone_mm.stl"
    mesh.export(path)
    return path


def _wedge_m(folder: Path) -> Path:
    mesh = trimesh.creation.box((0.09, 0.06, 0.05))
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.3, [0, 0, 1]))
    mesh.apply_translation([0.5, 0.25, -0.1])
    path = folder / "block_m.stl"
    mesh.export(path)
    return path


@pytest.fixture()
def items_file(tmp_path) -> Path:
    _cone_mm(tmp_path)
    _wedge_m(tmp_path)
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"units": "mm", "items": [
        {"id": "cone", "source": "cone_mm.stl"},
        {"id": "block", "source": "block_m.stl", "units": "m"},
        {"id": "brick", "source": "box:100,60,40"},
    ]}))
    return path


def _file_vertices(item: Item) -> np.ndarray:
    """The vertices of the user's mesh as the file holds them, scaled by the item's unit."""
    raw = trimesh.load(item.source, force="mesh") if not item.source.startswith("box:") else None
    scale = {"m": 1.0, "cm": 0.01, "mm": 0.001}[item.unit]
    if raw is None:
        dims = [float(v) for v in item.source.partition(":")[2].split(",")]
        raw = trimesh.creation.box(extents=dims)
    return np.asarray(raw.vertices) * scale


def _assert_round_trip(item: Item, local_pose: np.ndarray, user_pose: np.ndarray) -> None:
    """The user's mesh moved by the user-frame pose lies where the planner put the item's solid."""
    shape = load_shape(item)
    placed = place(shape, local_pose).mesh
    moved = trimesh.transform_points(_file_vertices(item), user_pose)
    assert np.allclose(moved.min(axis=0), placed.bounds[0], atol=1e-6)
    assert np.allclose(moved.max(axis=0), placed.bounds[1], atol=1e-6)
    # every vertex of the user's mesh lies on the placed solid's surface
    _, distance, _ = trimesh.proximity.closest_point(placed, moved[:50])
    assert distance.max() < 1e-6


def test_units_scale_and_frame_offset(items_file):
    items = {i.id: i for i in load_items(items_file)}
    assert items["cone"].unit == "mm" and items["block"].unit == "m" and items["brick"].unit == "mm"
    assert np.allclose(load_shape(items["brick"]).mesh.extents, [0.1, 0.06, 0.04])
    frame = mesh_frame(items["cone"])
    assert frame.scale == 0.001
    assert np.allclose(frame.offset, [0.130, -0.040, 0.012], atol=1e-6)


def test_plan_poses_round_trip_to_the_users_mesh(items_file, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(items_file), "--container", "medium-box", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "quaternion scalar-last (x, y, z, w)" in text
    doc = json.loads(out.read_text())
    items = {i.id: i for i in load_items(items_file)}
    for v in doc["order"]:
        place_ = doc["placements"][v]
        user = np.asarray(place_["matrix"])
        assert np.allclose(matrix_from_record(place_), user, atol=1e-9)
        assert doc["frames"][v]["unit"] == items[v].unit
        _assert_round_trip(items[v], np.asarray(doc["poses"][v]), user)


def test_certificate_and_pack_poses_round_trip(items_file, tmp_path, capsys):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(items_file), "-o", str(cert), "--quiet", "--container", "medium-box"]) == 0
    data = json.loads(cert.read_text())
    assert {e["id"]: e["frame"]["unit"] for e in data["items"]} == {"cone": "mm", "block": "m", "brick": "mm"}
    assert main(["check", str(cert)]) == 0
    capsys.readouterr()
    order = list(data["plans"][0]["order"])
    assert main(["pack", str(cert), "--order", ",".join(order), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    items = {i.id: i for i in load_items(items_file)}
    for entry in answer["actions"]:
        if entry["action"] != "place":
            continue
        user = np.asarray(entry["matrix"])
        assert np.allclose(user[:3, 3], entry["position"])
        assert np.allclose(matrix_from_record(entry), user, atol=1e-9)
        _assert_round_trip(items[entry["item"]], np.asarray(entry["local_pose"]), user)
    plan = data["plans"][answer["plan"]]
    for v, record in plan["placements"].items():
        _assert_round_trip(items[v], np.asarray(plan["poses"][v]), np.asarray(record["matrix"]))


def test_the_checker_binds_each_source_in_its_unit(items_file, tmp_path, capsys):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(items_file), "-o", str(cert), "--quiet", "--container", "medium-box"]) == 0
    data = json.loads(cert.read_text())
    for entry in data["items"]:
        if entry["id"] == "brick":
            entry["frame"]["scale"] = 0.01  # claims the brick's numbers are centimetres: a 1 m brick
    forged = tmp_path / "forged.json"
    forged.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["check", str(forged)]) == 1
    out = capsys.readouterr().out
    assert "item 'brick': its mesh is not the shape of its source 'box:100,60,40'" in out


def test_a_millimetre_mesh_read_as_metres_is_rejected_naming_the_unit(tmp_path, capsys):
    _cone_mm(tmp_path)
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"items": [{"id": "cone", "source": "cone_mm.stl"}]}))
    assert main(["plan", str(path), "--container", "medium-box"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "item cone measures 40 x 40 x 50 m read in m" in err and '"units": "mm"' in err
    assert main(["plan", str(path), "--container", "medium-box", "--units", "mm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["packed"]


def test_a_bad_unit_is_one_line(tmp_path, capsys):
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"units": "inch", "items": ["box:1,1,1"]}))
    assert main(["plan", str(path)]) == 2
    assert "units must be one of ['m', 'cm', 'mm'], got 'inch'" in capsys.readouterr().err
