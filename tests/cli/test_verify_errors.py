"""`anyorder verify` on bad input: exit 2, one line naming the problem, no traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from anyorder.cli import main

BAD = {
    "cyclic.json": ({"items": ["a", "b", "c"], "cdgs": [[], [["a", "b"]], [["a", "b"], ["b", "c"], ["c", "a"]]]},
                    "cycle"),
    "unknown.json": ({"items": ["a", "b"], "cdgs": [[["a", "zz"]]]}, "unknown item 'zz' in CDG 0"),
    "duplicate.json": ({"items": ["a", "b", "a"], "cdgs": []}, "duplicate item 'a'"),
    "empty.json": ({"items": [], "cdgs": []}, "item list is empty"),
}


def _write(tmp_path: Path, name: str, data) -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_instances_exit_2_with_one_line(tmp_path, capsys, name):
    data, message = BAD[name]
    code = main(["verify", str(_write(tmp_path, name, data))])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_malformed_json_exits_2(tmp_path, capsys):
    code = main(["verify", str(_write(tmp_path, "m.json", '{"items": ["a",'))])
    err = capsys.readouterr().err
    assert code == 2 and "not valid JSON" in err and err.count("\n") == 1


def _status(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse usage errors
        return int(exc.code)


@pytest.mark.parametrize(
    "extra",
    [["--engine", "magic"], ["--buffer", "-1"], ["--buffer", "1.5"], ["--time-limit", "0"], ["--minimize", "all"]],
)
def test_bad_options_exit_2(tmp_path, capsys, extra):
    p = _write(tmp_path, "ok.json", {"items": ["a"], "cdgs": [[]]})
    assert _status(["verify", str(p), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_missing_file_exits_2(tmp_path, capsys):
    assert _status(["verify", str(tmp_path / "nope.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_console_script_has_no_traceback(tmp_path):
    p = _write(tmp_path, "cyc.json", BAD["cyclic.json"][0])
    proc = subprocess.run([sys.executable, "-m", "anyorder.cli", "verify", str(p)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("anyorder: error:") and "Traceback" not in proc.stderr
    assert "in CDG 2" in proc.stderr
