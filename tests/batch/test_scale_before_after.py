"""benchmarks/scale_before_after.py: two runs group by group, and a missing file answered in one line."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

spec = importlib.util.spec_from_file_location(
    "scale_before_after", Path(__file__).parents[2] / "benchmarks" / "scale_before_after.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


def _write(path: Path, rows: list[dict]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_groups_side_by_side_on_each_rows_clock(tmp_path, capsys) -> None:
    row = {"category": "10", "mode": "ndop", "oracle_calls": 3, "plans": 2}
    before = _write(tmp_path / "before.jsonl", [dict(row, id="a", certified=True, seconds=40.0),
                                                dict(row, id="b", certified=False, seconds=45.0, timed_out=True)])
    after = _write(tmp_path / "after.jsonl", [dict(row, id="a", certified=False, seconds=9.0, cpu_seconds=8.0,
                                                   cpu_limit=45.0),
                                              dict(row, id="b", certified=True, seconds=21.0, cpu_seconds=20.0,
                                                   cpu_limit=45.0)])
    assert bench.main(["--before", str(before), "--after", str(after)]) == 0
    line = capsys.readouterr().out.splitlines()[2]
    assert line == ("| 10 | ndop | 0 | auto | optimise | 2 | 50.0 -> 50.0 | 64.0 | 1 / 1 | 1 -> 0 | "
                    "42.50 s -> 14.00 CPU s | 3.00 -> 3.00 | 2.00 -> 2.00 |")


def test_a_missing_results_file_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    assert bench.main(["--before", str(tmp_path / "none.jsonl"), "--after", str(tmp_path / "none.jsonl")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results file not found" in err
