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
