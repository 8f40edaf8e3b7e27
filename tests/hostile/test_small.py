"""The small ones: help, one stderr line for a catalogue nothing fits."""

from __future__ import annotations

import json

from conftest import anyorder, refused


def test_no_arguments_prints_help_on_stderr() -> None:
    run = anyorder()
    assert run.code == 2 and run.out == ""
    assert run.err.startswith("usage: anyorder")


def test_a_catalogue_nothing_fits_is_one_line(tmp_path) -> None:
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps([{"name": "tiny", "length": 0.01, "width": 0.01, "height": 0.01}]))
    refused(anyorder("dataset", "--category", "5", "--count", "1", "-o", tmp_path / "d.jsonl", "--containers", tiny,
                     "--quiet"), "no YCB object fits")
    assert not (tmp_path / "d.jsonl").exists()


def test_an_unknown_command_is_one_line() -> None:
    refused(anyorder("nope"), "invalid choice")


def test_refusing_a_file_that_is_no_certificate_loads_no_geometry_library(tmp_path) -> None:
    # The refusal comes before the checker is imported: a user who gave the wrong file waits for nothing.
    import subprocess
    import sys

    bad = tmp_path / "not-a-certificate.json"
    bad.write_text('{"format": "something else"}')
    probe = ("import sys; from anyorder.cli import main\n"
             f"for command in ('check', 'pack'): assert main([command, {str(bad)!r}]) == 2\n"
             "print(sorted(m for m in ('trimesh', 'fcl', 'pybullet') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"
    assert run.stderr.count("is not an anyorder certificate") == 2
