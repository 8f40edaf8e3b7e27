"""benchmarks/experiments.py under a CPU limit: every row held to it, the report in CPU seconds."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location(
    "experiments", Path(__file__).parents[2] / "benchmarks" / "experiments.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


def test_cpu_limit_reaches_every_row_and_the_report(tmp_path) -> None:
    out = tmp_path / "out"
    assert bench.main([str(out), "--sets", "2", "--categories", "2-5", "--steps", "ndop,qop", "--cpu-limit", "10",
                       "--workers", "1", "--oracle", "synthetic"]) == 0
    for name in ("ndop", "qop"):
        rows = [json.loads(line) for line in (out / f"{name}.jsonl").read_text().splitlines()]
        assert len(rows) == 2
        assert all(r["cpu_limit"] == 10.0 and r["time_limit"] is None and r["cpu_seconds"] is not None for r in rows)
    report = (out / "report" / "report.md").read_text()
    assert "| 2-5 | 2 | 100.0 |" in report and " CPU |" in report


def test_cpu_limit_is_refused_with_dask(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        bench.main([str(tmp_path / "out"), "--cpu-limit", "10", "--dask", "local"])
    assert stop.value.code == 2
    assert "--cpu-limit" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf"])
def test_a_bad_cpu_limit_is_refused_before_any_dataset_is_drawn(tmp_path, capsys, value) -> None:
    with pytest.raises(SystemExit) as stop:
        bench.main([str(tmp_path / "out"), "--cpu-limit", value, "--oracle", "synthetic"])
    assert stop.value.code == 2
    assert "--cpu-limit" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
