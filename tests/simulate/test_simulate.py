"""The pybullet replay: resting piles stay, lifted and tilted items are flagged; the command's exits."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from anyorder.cli import main
from anyorder.model import Container
from anyorder.simulate import Placement, collision_parts, simulate_placements

BOX = Container("box", 0.4, 0.3, 0.3)
BRICK = trimesh.creation.box((0.2, 0.1, 0.05))


def _pose(x: float, y: float, z: float, rotation: np.ndarray | None = None) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) if rotation is None else rotation
    pose[:3, 3] = (x, y, z)
    return pose


def _brick(name: str, pose: np.ndarray, mass: float = 0.5) -> Placement:
    return Placement(name, BRICK.vertices, BRICK.faces, mass, pose)


def test_a_resting_brick_stack_stays() -> None:
    stack = [_brick(f"b{k}", _pose(0.2, 0.15, 0.025 + 0.05 * k)) for k in range(3)]
    replay = simulate_placements(stack, BOX)
    assert replay.ok, [m for m in replay.motions]
    assert all(m.displacement < 0.002 and m.rotation_degrees < 1.0 for m in replay.motions)


def test_an_item_lifted_3_cm_is_flagged_and_the_one_below_is_not() -> None:
    pile = [_brick("low", _pose(0.2, 0.15, 0.025)), _brick("high", _pose(0.2, 0.15, 0.075 + 0.03))]
    replay = simulate_placements(pile, BOX)
    low, high = replay.motions
    assert not low.moved
    assert high.moved and high.moved_at == "high" and 0.025 < high.displacement < 0.035


def test_an_item_tilted_45_degrees_is_flagged() -> None:
    turn = Rotation.from_euler("x", 45, degrees=True).as_matrix()
    lowest = float((BRICK.vertices @ turn.T)[:, 2].min())
    replay = simulate_placements([_brick("tilted", _pose(0.2, 0.15, -lowest, turn))], BOX)
    (tilted,) = replay.motions
    assert tilted.moved and tilted.rotation_degrees > 30.0


def test_a_brick_far_over_an_edge_topples_and_takes_the_blame() -> None:
    pile = [_brick("base", _pose(0.1, 0.15, 0.025)), _brick("over", _pose(0.1 + 0.16, 0.15, 0.075))]
    replay = simulate_placements(pile, BOX)
    assert [m.item for m in replay.moved] == ["over"]


def test_a_flat_piece_of_surface_gets_its_slab_without_numpy_warnings() -> None:
    import warnings

    from anyorder.simulate import _FLAT_THICKNESS, _part_hull

    # four coplanar points of a toy airplane's scan: trimesh builds a hull of zero volume from them, and its
    # centre of mass divides by that volume (ten lines of "invalid value encountered" in `anyorder simulate`)
    flat = np.array([[0.06141955208553807, 0.03922862473306371, 0.13013152627012825],
                     [0.06141955208553807, 0.04127778193954013, 0.13050116244949309],
                     [0.06540521216495922, 0.03922862473306371, 0.13021636972220005],
                     [0.06540521216495922, 0.04127778193954013, 0.13058600590156488]])
    normal = np.cross(flat[1] - flat[0], flat[2] - flat[0])
    normal /= np.linalg.norm(normal)
    with warnings.catch_warnings(record=True) as caught:  # recorded, not raised: an error would take the slab path
        warnings.simplefilter("always")
        hull = _part_hull(flat, normal)
    assert [str(w.message) for w in caught] == [] and hull is not None
    area = np.linalg.norm(np.cross(flat[1] - flat[0], flat[2] - flat[0]))
    assert hull.volume == pytest.approx(area * _FLAT_THICKNESS, rel=1e-6)


def test_a_concave_solid_gets_convex_parts_close_to_it() -> None:
    # the ring of the docstring examples, so that one decomposition serves both in one process
    cup = trimesh.creation.annulus(0.03, 0.05, 0.04)
    kind, deviation, parts = collision_parts(cup.vertices, cup.faces)
    assert kind == "parts" and deviation <= 0.0011
    # the parts cover the solid: every vertex of the cup is inside (or on) some part
    hulls = [trimesh.convex.convex_hull(p) for p in parts]
    inside = np.zeros(len(cup.vertices), dtype=bool)
    for h in hulls:
        inside |= h.contains(cup.vertices) | (np.abs(trimesh.proximity.signed_distance(h, cup.vertices)) < 1e-6)
    assert inside.all()
    # and a ring rests on the floor where it was put (its hole is not filled in)
    replay = simulate_placements([Placement("ring", cup.vertices, cup.faces, 0.2, _pose(0.2, 0.15, 0.02))], BOX,
                                 settle=0.5)
    assert replay.ok


def _plan_file(tmp_path, lift: float = 0.0):
    doc = {
        "format": "anyorder-plan/1",
        "container": {"name": "box", "length": 0.4, "width": 0.3, "height": 0.3},
        "order": ["low", "high"],
        "poses": {"low": _pose(0.2, 0.15, 0.025).tolist(), "high": _pose(0.2, 0.15, 0.075 + lift).tolist()},
        "cdg": [["low", "high"]],
        "items": [{"id": "low", "source": "box:0.2,0.1,0.05", "mass": 0.5},
                  {"id": "high", "source": "box:0.2,0.1,0.05", "mass": 0.5}],
    }
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    return path


def test_the_command_passes_a_resting_plan_and_fails_a_lifted_one(tmp_path, capsys) -> None:
    assert main(["simulate", str(_plan_file(tmp_path)), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["placed"] == 2 and out["moved"] == 0
    (tmp_path / "plan.json").unlink()
    assert main(["simulate", str(_plan_file(tmp_path, lift=0.03))]) == 1
    text = capsys.readouterr().out
    assert "MOVED" in text and "1 moved" in text


@pytest.mark.parametrize(
    "content, args, message",
    [
        ("not json", [], "not valid JSON"),
        ('{"format": "other"}', [], "no readable container"),
        (None, ["--order", "high,low"], "against the plan's CDG"),
        (None, ["--order", "low"], "every item of the plan"),
        (None, ["--mu", "-1"], "non-negative"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, content, args, message) -> None:
    path = _plan_file(tmp_path)
    if content is not None:
        path.write_text(content)
    assert main(["simulate", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_plan_without_items_needs_the_items_file(tmp_path, capsys) -> None:
    path = _plan_file(tmp_path)
    doc = json.loads(path.read_text())
    del doc["items"]
    path.write_text(json.dumps(doc))
    assert main(["simulate", str(path)]) == 2
    assert "--items" in capsys.readouterr().err
    items = tmp_path / "items.json"
    items.write_text(json.dumps({"items": [{"id": "low", "source": "box:0.2,0.1,0.05", "mass": 0.5},
                                           {"id": "high", "source": "box:0.2,0.1,0.05", "mass": 0.5}]}))
    assert main(["simulate", str(path), "--items", str(items)]) == 0


def test_a_concave_scan_gets_parts_within_a_millimetre_both_ways() -> None:
    from anyorder.model import Item
    from anyorder.oracle.items import load_shape
    from anyorder.simulate import HULL_ACCURACY, shape_deviation

    mesh = load_shape(Item("brick", "ycb:061_foam_brick")).mesh
    hull_poke, _ = shape_deviation(mesh.vertices, mesh.faces, [mesh.convex_hull.vertices])
    assert hull_poke > 2 * HULL_ACCURACY  # concave: its hull would not do
    kind, claimed, parts = collision_parts(mesh.vertices, mesh.faces)
    poke, uncovered = shape_deviation(mesh.vertices, mesh.faces, parts)
    assert kind == "parts" and claimed <= HULL_ACCURACY
    assert poke <= 1.1 * HULL_ACCURACY and uncovered < 1e-4, (poke, uncovered)


@pytest.fixture(scope="module")
def certificate_file(tmp_path_factory):
    """A real NDOP certificate (heightmap planner) of three boxes, with a second plan: its first in another order."""
    import anyorder

    r = anyorder.certify_items(["box:0.12,0.1,0.05", "box:0.1,0.08,0.04", "box:0.06,0.06,0.06"],
                               container="mailer", mode="ndop", classes="none")
    assert r.certified
    doc = r.certificate.document
    first = doc["plans"][0]
    rank = {v: i for i, v in enumerate(first["order"])}
    later = [v for v in reversed(first["order"])]
    if any(rank[u] < rank[w] for u, w in first["cdg"]):  # keep the CDG: only reorder if it allows
        later = list(first["order"])
    doc["plans"].append({**first, "order": later})
    path = tmp_path_factory.mktemp("cert") / "cert.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_replayed_certificate_reports_each_plan_and_an_arrival_order(certificate_file, capsys) -> None:
    assert main(["simulate", str(certificate_file), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["plan"] for r in out["replays"]] == [0, 1]
    doc = json.loads(certificate_file.read_text())
    assert [r["order"] for r in out["replays"]] == [p["order"] for p in doc["plans"]]
    assert all(r["placed"] == 3 and r["moved"] == 0 for r in out["replays"]) and out["placed"] == 6
    arrival = list(reversed(doc["plans"][0]["order"]))
    assert main(["simulate", str(certificate_file), "--order", ",".join(arrival), "--json"]) == 0
    (replay,) = json.loads(capsys.readouterr().out)["replays"]
    assert replay["arrival"] == arrival and sorted(replay["order"]) == sorted(arrival) and replay["placed"] == 3


def test_the_benchmark_replays_certificates_and_resumes(certificate_file, tmp_path) -> None:
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "physics_replay", Path(__file__).parents[2] / "benchmarks" / "physics_replay.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    (tmp_path / "S-1.json").write_text(certificate_file.read_text())
    index = tmp_path / "certified.jsonl"
    index.write_text(json.dumps({"id": "S-1", "certified": True, "certificate": "S-1.json"}) + "\n")
    out = tmp_path / "replays.jsonl"
    bench.replay_plans(index, out, orders=2)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert sorted(r["key"] for r in rows) == ["S-1/order/0", "S-1/order/1", "S-1/plans/0", "S-1/plans/1"]
    assert all(r["placed"] == 3 for r in rows)
    # resumed: nothing done twice; a lost line is done again
    out.write_text("".join(line + "\n" for line in out.read_text().splitlines() if '"S-1/order/1"' not in line))
    bench.replay_plans(index, out, orders=2)
    again = [json.loads(line) for line in out.read_text().splitlines()]
    assert sorted(r["key"] for r in again) == sorted(r["key"] for r in rows)
    assert next(r for r in again if r["key"] == "S-1/order/1")["order"] == \
        next(r for r in rows if r["key"] == "S-1/order/1")["order"]


def test_the_replay_benchmark_plans_with_and_without_the_touching_balance_side_by_side(tmp_path) -> None:
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "physics_replay", Path(__file__).parents[2] / "benchmarks" / "physics_replay.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    dataset = tmp_path / "set.jsonl"
    lines = [{"id": f"P-{k}", "category": "2-5", "offline_container": "mailer",
              "items": {"items": ["box:0.1,0.08,0.05", "box:0.06,0.06,0.04"]}} for k in range(2)]
    dataset.write_text("".join(json.dumps(e) + "\n" for e in lines))
    out, before = tmp_path / "after.plans", tmp_path / "before.plans"
    bench.plan_sets(dataset, 2, out, before, 1)
    rows, old = [json.loads(line) for line in out.read_text().splitlines()], before.read_text().splitlines()
    assert [r["id"] for r in rows] == ["P-0", "P-1"] and [json.loads(line)["id"] for line in old] == ["P-0"]
    assert all(r["packed"] and r["cpu_seconds"] >= 0.0 and "touching" not in r["rejections"] for r in rows)
    bench.plan_sets(dataset, 2, out, before, 1)  # resumed: nothing planned twice
    assert len(out.read_text().splitlines()) == 2 and len(before.read_text().splitlines()) == 1


def test_a_plan_past_the_size_limit_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch) -> None:
    import anyorder.limits

    path = _plan_file(tmp_path)
    monkeypatch.setattr(anyorder.limits, "MAX_JSON_BYTES", path.stat().st_size - 1)
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "larger than the limit" in err and err.count("\n") == 1
