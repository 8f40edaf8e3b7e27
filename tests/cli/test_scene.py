"""`--scene` and `--mjcf`: the files re-load with the plan's poses, one node per item."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from anyorder.cli import main
from anyorder.oracle.geometry import place
from anyorder.oracle.items import load_items, load_shape

ITEMS = {"units": "mm", "items": [{"id": "a", "source": "box:100,80,60"}, {"id": "b", "source": "part.stl"},
                                  {"id": "c", "source": "box:120,60,40"}]}


@pytest.fixture()
def items_file(tmp_path) -> Path:
    part = trimesh.creation.box((90.0, 70.0, 50.0))
    part.apply_translation([300.0, 200.0, 25.0])  # the file's origin is far from the part
    part.export(tmp_path / "part.stl")
    path = tmp_path / "items.json"
    path.write_text(json.dumps(ITEMS))
    return path


def _nodes(path: Path) -> dict[str, np.ndarray]:
    scene = trimesh.load(str(path), force="scene")
    return {name: scene.graph.get(name)[0] for name in scene.graph.nodes_geometry}, scene


def _world_bounds(scene: trimesh.Scene, node: str) -> np.ndarray:
    matrix, geometry = scene.graph.get(node)
    return trimesh.transform_points(scene.geometry[geometry].vertices, matrix)


def test_plan_scene_reloads_with_the_plans_poses(items_file, tmp_path, capsys):
    plan_path, glb, xml = tmp_path / "plan.json", tmp_path / "packing.glb", tmp_path / "packing.xml"
    assert main(["plan", str(items_file), "--container", "medium-box", "-o", str(plan_path),
                 "--scene", str(glb), "--steps", "--mjcf", str(xml)]) == 0
    doc = json.loads(plan_path.read_text())
    nodes, scene = _nodes(glb)
    assert set(nodes) == {"container", "a", "b", "c"}
    items = {i.id: i for i in load_items(items_file)}
    for v in doc["order"]:
        assert np.allclose(nodes[v], doc["placements"][v]["matrix"], atol=1e-6)
        placed = place(load_shape(items[v]), np.asarray(doc["poses"][v])).mesh
        world = _world_bounds(scene, v)
        assert np.allclose(world.min(axis=0), placed.bounds[0], atol=1e-5)
        assert np.allclose(world.max(axis=0), placed.bounds[1], atol=1e-5)
    for k in range(1, 4):
        step_nodes, _ = _nodes(tmp_path / f"packing-step{k:02d}.glb")
        assert set(step_nodes) == {"container", *doc["order"][:k]}
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for v in doc["order"]:
        # the mesh geom sits at the mesh's centre of mass: the local-frame pose's translation
        assert np.allclose(data.geom_xpos[model.geom(f"{v}_geom").id], np.asarray(doc["poses"][v])[:3, 3], atol=1e-6)
        assert abs(model.body(v).mass[0] - load_shape(items[v]).mass) < 1e-6
    # a second run refuses to overwrite any of them
    capsys.readouterr()
    assert main(["plan", str(items_file), "--container", "medium-box", "--scene", str(glb)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_pack_scene_follows_the_arrival_order(items_file, tmp_path, capsys):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(items_file), "-o", str(cert), "--quiet", "--container", "medium-box"]) == 0
    order = ["c", "b", "a"]
    glb = tmp_path / "pack.glb"
    capsys.readouterr()
    assert main(["pack", str(cert), "--order", ",".join(order), "--json", "--scene", str(glb), "--steps"]) == 0
    answer = json.loads(capsys.readouterr().out)
    placed = [e for e in answer["actions"] if e["action"] == "place"]
    nodes, _ = _nodes(glb)
    for entry in placed:
        assert np.allclose(nodes[entry["item"]], entry["matrix"], atol=1e-6)
    for k in range(1, len(placed) + 1):
        step_nodes, _ = _nodes(tmp_path / f"pack-step{k:02d}.glb")
        assert set(step_nodes) - {"container"} == {e["item"] for e in placed[:k]}


def test_scene_option_errors_are_one_line(items_file, tmp_path, capsys):
    assert main(["plan", str(items_file), "--steps"]) == 2
    assert "--steps needs --scene" in capsys.readouterr().err
    assert main(["plan", str(items_file), "--container", "medium-box", "--scene", str(tmp_path / "x.dae")]) == 2
    assert "a scene file must end in" in capsys.readouterr().err
