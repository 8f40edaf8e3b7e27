"""Bad arguments are refused before the command loads its planner, meshes or engines; outputs never replace inputs.

Each refusal runs ``anyorder.cli.main`` in one fresh interpreter, which reports after each command the heavy
modules it has imported so far: a refusal must have imported none of them, whatever the command would load first.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from anyorder.cli import build_parser, main

HEAVY = ("trimesh", "numba", "scipy", "fcl", "pybullet", "anyorder.oracle.planner", "anyorder.oracle.items",
         "anyorder.certify.pipeline", "anyorder.certify.ndop", "anyorder.scene", "anyorder.viewer", "anyorder.simulate")

PROBE = r"""
import contextlib, io, json, sys
from anyorder.cli import main
heavy = json.loads(sys.argv[1])
for argv in json.loads(sys.argv[2]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code
    print(json.dumps({"argv": argv, "code": code, "err": err.getvalue(),
                      "loaded": sorted(m for m in heavy if m in sys.modules)}), flush=True)
"""


def _refusals(cases: list[list[str]], cwd: Path) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    run = subprocess.run([sys.executable, "-c", PROBE, json.dumps(HEAVY), json.dumps(cases)], capture_output=True,
                         text=True, timeout=300, cwd=cwd, env=env)
    assert run.returncode == 0, run.stderr
    return [json.loads(line) for line in run.stdout.splitlines()]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    items = tmp_path / "items.json"
    items.write_text(json.dumps({"items": ["box:0.1,0.1,0.1"]}))
    formula = tmp_path / "f.cnf"
    formula.write_text("p cnf 3 1\n1 2 3 0\n")
    return {"items": str(items), "cnf": str(formula), "missing": str(tmp_path / "typo.json"),
            "out": str(tmp_path / "out.json"), "tmp": str(tmp_path)}


# (argv, words the one line must hold); {missing} is a file that does not exist
MISSING_FILES = [
    (["plan", "{missing}"], "items file"),
    (["plan", "{items}", "--containers", "{missing}"], "catalogue file"),
    (["certify", "{missing}", "-o", "{out}"], "items file"),
    (["certify", "{items}", "-o", "{out}", "--containers", "{missing}"], "catalogue file"),
    (["certify", "{missing}", "-o", "{out}", "--oracle", "synthetic"], "items file"),
    (["verify", "{missing}"], "instance file"),
    (["check", "{missing}"], "certificate"),
    (["pack", "{missing}", "a"], "certificate"),
    (["view", "{missing}", "-o", "{tmp}/v.html"], "certificate"),
    (["simulate", "{missing}"], "plan or certificate"),
    (["simulate", "{items}", "--items", "{missing}"], "items file"),
    (["reduce", "{missing}", "-o", "{out}"], "formula file"),
    (["reduce", "{cnf}", "--assignment", "{missing}"], "counterexample file"),
    (["batch", "{missing}", "-o", "{tmp}/r.jsonl"], "dataset file"),
    (["dataset", "--category", "5", "--count", "1", "-o", "{tmp}/d.jsonl", "--containers", "{missing}"],
     "catalogue file"),
    (["report", "{missing}"], "results file"),
]

# other arguments a command checks before its expensive work
BAD_VALUES = [
    (["plan", "{items}", "--container", "no-such-box"], "unknown container 'no-such-box'"),
    (["certify", "{items}", "-o", "{out}", "--container", "no-such-box"], "unknown container 'no-such-box'"),
    (["plan", "{items}", "--yaw-steps", "0"], "--yaw-steps"),
    (["plan", "{items}", "--yaw-steps", "361"], "1..360"),
    (["plan", "{items}", "--resolution", "inf"], "--resolution"),
    (["plan", "{items}", "--resolution", "1e-5"], "heightmap cells, past the limit"),
    (["plan", "{items}", "--resolution", "1e-320"], "needs inf heightmap cells, past the limit"),
    (["certify", "{items}", "-o", "{out}", "--resolution", "1e-300"], "heightmap cells, past the limit"),
    (["certify", "{items}", "-o", "{out}", "--resolution", "1e-5"], "heightmap cells, past the limit"),
    (["batch", "{items}", "-o", "{tmp}/r.jsonl", "--resolution", "1e-5"], "heightmap cells, past the limit"),
    (["dataset", "--category", "5", "--count", "1", "-o", "{tmp}/d.jsonl", "--resolution", "1e-5"],
     "heightmap cells, past the limit"),
    (["plan", "{items}", "--scene", "{tmp}/scene.glv"], "a scene file must end in"),
    (["plan", "{items}", "--mjcf", "{tmp}/model.txt"], "must end in .xml"),
    (["plan", "{items}", "-o", "{items}", "--force"], "is also an input"),
    (["certify", "{items}", "-o", "{items}", "--force"], "is also an input"),
    (["certify", "{items}", "-o", "{out}", "--strategy", "large-to-small"], "needs a time limit"),
    (["view", "{items}", "-o", "{tmp}/v.txt"], "a view file must end in .html or .png"),
    (["pack", "{items}", "--scene", "{tmp}/s.glv"], "a scene file must end in"),
    (["simulate", "{items}", "--mu", "-1"], "--mu"),
    (["simulate", "{items}", "--settle", "inf"], "--settle"),
    (["verify", "{items}", "--proof", "{tmp}/p.json", "--dimacs", "{tmp}/p.cnf"], "name the same file"),
]


def _refused(table, files) -> list[tuple[str, str]]:
    """Run the table's commands; each must exit 2 with one line and no heavy module loaded: (words, line) each."""
    cases = [([a.format(**files) for a in argv], words.format(**files)) for argv, words in table]
    answers = _refusals([argv for argv, _ in cases], Path(files["tmp"]))
    assert len(answers) == len(cases)
    out = []
    for (argv, words), answer in zip(cases, answers):
        lines = answer["err"].splitlines()
        assert answer["code"] == 2 and len(lines) == 1 and lines[0].startswith("anyorder: error: "), (argv, answer)
        assert answer["loaded"] == [], (argv, answer["loaded"])  # cumulative: the first case that loads shows it
        out.append((words, lines[0]))
    return out


def test_a_missing_input_file_is_refused_in_one_line_before_anything_heavy_loads(files) -> None:
    for words, line in _refused(MISSING_FILES, files):
        assert line == f"anyorder: error: {words} {files['missing']!r} does not exist"


def test_other_bad_arguments_are_refused_in_one_line_before_anything_heavy_loads(files) -> None:
    for words, line in _refused(BAD_VALUES, files):
        assert words in line, (words, line)
    assert json.loads(Path(files["items"]).read_text()) == {"items": ["box:0.1,0.1,0.1"]}
    assert not any(Path(files["tmp"], name).exists() for name in ("p.json", "p.cnf", "p.drup"))


OUTPUTS = {"output", "png", "scene", "mjcf", "proof", "dimacs", "plot", "out", "export", "certificates"}


def test_every_path_argument_is_an_output_or_checked_as_an_input_when_parsed() -> None:
    """A path option declared ``type=Path`` is written; every file read is declared with the shared input check."""
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    plain, checked = set(), set()
    for name, sub in action.choices.items():
        for arg in sub._actions:
            if arg.type is Path:
                plain.add(arg.dest)
            elif getattr(arg.type, "__qualname__", "").startswith("_input_file."):
                checked.add((name, arg.dest))
    assert plain <= OUTPUTS, plain - OUTPUTS
    assert {("plan", "items"), ("certify", "items"), ("plan", "containers"), ("batch", "dataset"),
            ("report", "results"), ("simulate", "items")} <= checked


def test_a_pipe_named_as_an_input_is_not_waited_on_while_parsing(tmp_path) -> None:
    pipe = tmp_path / "pipe.json"
    os.mkfifo(pipe)
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    args = action.choices["check"].parse_args([str(pipe)])  # a writer may come later: the reader waits, not the parse
    assert args.certificate == pipe


def test_an_unreadable_input_is_refused_when_parsed(tmp_path, capsys) -> None:
    if os.geteuid() == 0:
        pytest.skip("root reads any file")
    secret = tmp_path / "secret.json"
    secret.write_text("{}")
    secret.chmod(0)
    assert main(["verify", str(secret)]) == 2
    assert capsys.readouterr().err == f"anyorder: error: cannot read instance file {str(secret)!r}: Permission denied\n"


def test_a_plan_never_writes_over_a_mesh_file_its_items_name(tmp_path, capsys) -> None:
    import trimesh

    mesh = tmp_path / "brick.stl"
    trimesh.creation.box((0.1, 0.08, 0.06)).export(mesh)
    before = mesh.read_bytes()
    items = tmp_path / "items.json"
    items.write_text(json.dumps({"items": [{"id": "brick", "source": "brick.stl"}]}))
    for option in ("--scene", "-o"):
        assert main(["plan", str(items), option, str(mesh), "--force", "--container", "small-mailer"]) == 2
        refusal = f"anyorder: error: output {str(mesh)!r} is also an input; choose another name\n"
        assert capsys.readouterr().err == refusal
    assert mesh.read_bytes() == before


def test_a_certificate_never_replaces_a_mesh_file_its_items_name(tmp_path, capsys) -> None:
    import trimesh

    mesh = tmp_path / "brick.stl"
    trimesh.creation.box((0.1, 0.08, 0.06)).export(mesh)
    before = mesh.read_bytes()
    items = tmp_path / "items.json"
    items.write_text(json.dumps({"items": [{"id": "brick", "source": "brick.stl", "count": 2}]}))
    assert main(["certify", str(items), "-o", str(mesh), "--force", "--container", "small-mailer"]) == 2
    assert capsys.readouterr().err == f"anyorder: error: output {str(mesh)!r} is also an input; choose another name\n"
    assert mesh.read_bytes() == before


def test_a_resolution_too_fine_for_one_box_of_the_catalogue_is_refused_before_any_box_is_tried(tmp_path, capsys):
    # 3 mm cells fit the small mailer (a few hundred thousand cells) but not the shipping box: an optimisation
    # that tried the small boxes first used to fail only when it reached the large one
    items = tmp_path / "items.json"
    items.write_text(json.dumps({"items": ["box:0.05,0.05,0.05"]}))
    from anyorder.oracle.catalogue import default_catalogue

    largest = max(default_catalogue(), key=lambda box: box.length * box.width)
    cell = (largest.length * largest.width / 4_000_000) ** 0.5 * 0.9
    assert main(["certify", str(items), "-o", str(tmp_path / "c.json"), "--resolution", f"{cell:.6f}"]) == 2
    line = capsys.readouterr().err
    assert line.startswith("anyorder: error: container ") and "past the limit" in line and line.count("\n") == 1
    assert not (tmp_path / "c.json").exists()


def test_pack_never_writes_a_scene_over_a_mesh_file_of_the_certificate(tmp_path, capsys) -> None:
    shipped = tmp_path / "parts" / "a.ply"
    shipped.parent.mkdir()
    shipped.write_bytes(b"ply\nthe certificate's mesh\n")
    cert = tmp_path / "cert.json"
    cert.write_text(json.dumps({"format": "anyorder-certificate/1",
                                "items": [{"id": "a", "mesh": {"file": "parts/a.ply", "sha256": "0" * 64}}]}))
    assert main(["pack", str(cert), "a", "--scene", str(shipped), "--force"]) == 2
    assert "is also an input" in capsys.readouterr().err
    assert shipped.read_bytes() == b"ply\nthe certificate's mesh\n"
