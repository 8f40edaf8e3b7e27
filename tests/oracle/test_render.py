"""Pictures of packings, and the ``anyorder plan`` command that draws them."""

from __future__ import annotations

import json
import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh

from anyorder.cli import main
from anyorder.model import CDG, Container, Item, Plan, Pose
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.render import plan_bodies, render_bodies, render_plan

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


def _body(name: str, lo, hi) -> PlacedBody:
    mesh = trimesh.creation.box(bounds=[lo, hi])
    return PlacedBody(name, mesh, 1.0, mesh.center_mass)


def test_render_draws_items_in_their_colours(tmp_path):
    bodies = [_body("low", [0, 0, 0], [0.1, 0.1, 0.05]), _body("high", [0.15, 0.05, 0], [0.25, 0.15, 0.1])]
    out = render_bodies(bodies, Container("c", 0.3, 0.2, 0.15), tmp_path / "two.png", title="two boxes")
    assert out.read_bytes()[:8] == PNG_MAGIC
    image = mpimg.imread(out)
    assert image.shape[0] > 300 and image.shape[1] > 600
    # far more than white and black: the items are filled with colour
    rgb = image[:, :, :3].reshape(-1, 3)
    coloured = np.ptp(rgb, axis=1) > 0.2
    assert coloured.mean() > 0.05


def test_render_plan_places_the_items_at_their_poses(tmp_path):
    plan = Plan(("a",), {"a": Pose(Pose.identity().rotation, (0.05, 0.05, 0.025))}, CDG(("a",)))
    bodies = plan_bodies(plan, [Item("a", "box:0.1,0.1,0.05")])
    assert np.allclose(bodies["a"].mesh.bounds, [[0, 0, 0], [0.1, 0.1, 0.05]])
    out = render_plan(plan, [Item("a", "box:0.1,0.1,0.05")], Container("c", 0.3, 0.2, 0.2), tmp_path / "p.png")
    assert out.exists()


def test_render_an_empty_container(tmp_path):
    assert render_bodies([], Container("c", 0.3, 0.2, 0.2), tmp_path / "empty.png").exists()


@pytest.fixture
def items_file(tmp_path):
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"items": [
        {"id": "a", "source": "box:0.1,0.1,0.05"},
        {"id": "b", "source": "box:0.1,0.1,0.05"},
        {"id": "c", "source": "box:0.15,0.1,0.05"},
    ]}))
    return path


def test_plan_command_writes_a_png_and_a_plan(items_file, tmp_path, capsys):
    png, plan = tmp_path / "packed.png", tmp_path / "plan.json"
    code = main(["plan", str(items_file), "--container", "mailer", "--resolution", "0.01",
                 "--png", str(png), "-o", str(plan)])
    out = capsys.readouterr().out
    assert code == 0
    assert png.read_bytes()[:8] == PNG_MAGIC
    doc = json.loads(plan.read_text())
    assert sorted(doc["order"]) == ["a", "b", "c"] and doc["container"]["name"] == "mailer"
    assert all(len(m) == 4 for m in doc["poses"].values())
    assert "packed in mailer" in out and "CDG edges" in out
    for v in "abc":
        assert f" {v} " in out


def test_plan_command_refuses_to_overwrite(items_file, tmp_path, capsys):
    png = tmp_path / "packed.png"
    png.write_bytes(b"mine")
    code = main(["plan", str(items_file), "--container", "small-mailer", "--resolution", "0.01", "--png", str(png)])
    assert code == 2 and "already exists" in capsys.readouterr().err
    assert png.read_bytes() == b"mine"
    code = main(["plan", str(items_file), "-o", str(items_file), "--force"])
    assert code == 2 and "also an input" in capsys.readouterr().err


def test_plan_command_tries_the_cheapest_container_first(tmp_path, capsys):
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"items": [{"id": "long", "source": "box:0.27,0.1,0.05"}]}))
    code = main(["plan", str(path), "--resolution", "0.01", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["packed"]
    assert doc["container"]["name"] == "medium-box"  # the two mailers are too short
    assert [t[0] for t in doc["tried"]] == ["small-mailer", "mailer", "medium-box"]


def test_plan_command_reports_items_that_fit_nowhere(tmp_path, capsys):
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"items": [{"id": "pole", "source": "box:0.9,0.05,0.05"}]}))
    code = main(["plan", str(path), "--resolution", "0.01", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and not doc["packed"]
    assert "item pole does not fit" in doc["reason"] and doc["item"] == "pole"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--container", "no-such-box"], "no-such-box"),
        (["--yaw-steps", "0"], "yaw-steps"),
        (["--resolution", "-1"], "positive"),
    ],
)
def test_plan_command_bad_input(items_file, capsys, args, message):
    try:
        code = main(["plan", str(items_file), *args])
    except SystemExit as exc:  # argparse rejects malformed option values itself
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_plan_command_bad_items_file(tmp_path, capsys):
    path = tmp_path / "items.json"
    path.write_text("{not json")
    assert main(["plan", str(path)]) == 2
    assert main(["plan", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("anyorder: error:") == 2


def test_crowded_labels_are_pushed_apart_and_stay_near():
    from anyorder.oracle.render import label_positions

    anchors = np.array([[0.05, 0.05], [0.051, 0.05], [0.05, 0.0505], [0.2, 0.1]])
    spread = label_positions(anchors, 0.012)
    gaps = [np.linalg.norm(spread[i] - spread[j]) for i in range(4) for j in range(i + 1, 4)]
    assert min(gaps) >= 0.012 - 1e-9
    assert np.allclose(spread[3], anchors[3])  # a label with room is not moved
    assert np.abs(spread - anchors).max() < 0.02


def test_the_side_view_has_its_own_range_and_the_cdg_a_panel(tmp_path):
    from anyorder.oracle.render import render_steps

    bodies = [_body("low", [0, 0, 0], [0.1, 0.1, 0.05]), _body("high", [0.0, 0.0, 0.05], [0.1, 0.1, 0.1])]
    flat = Container("flat", 0.6, 0.5, 0.1)
    two = mpimg.imread(render_bodies(bodies, flat, tmp_path / "two.png"))
    three = mpimg.imread(render_bodies(bodies, flat, tmp_path / "three.png", cdg=[("low", "high")]))
    assert three.shape[1] > two.shape[1] * 1.3
    import matplotlib.pyplot as plt

    captured = {}
    real_savefig = plt.Figure.savefig

    def spy(fig, *args, **kwargs):
        captured["axes"] = [(ax.get_title(), ax.get_ylim()) for ax in fig.axes]
        return real_savefig(fig, *args, **kwargs)

    plt.Figure.savefig = spy
    try:
        render_bodies(bodies, flat, tmp_path / "spy.png", cdg=[("low", "high")])
    finally:
        plt.Figure.savefig = real_savefig
    ranges = dict(captured["axes"])
    assert ranges["from the side (x right, z up)"][1] < 0.2 < ranges["from above (x right, y up)"][1]
    assert "dependency graph (u -> v: u before v)" in ranges
    steps = mpimg.imread(render_steps(bodies, flat, tmp_path / "steps.png"))
    assert steps.shape[1] > steps.shape[0]
