"""The report reproduces its tables from a fixed results file, beside the paper's numbers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from anyorder.cli import main
from anyorder.errors import InputError
from anyorder.report import (
    FIGURES,
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    build_report,
    fig11_counts,
    group_rows,
    load_rows,
)

DATA = Path(__file__).parent.parent / "data" / "results_small.jsonl"


def _section(markdown: str, title: str) -> list[str]:
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## ") and title in line)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return [line for line in lines[start + 1:end] if line.startswith("|")]


@pytest.fixture(scope="module")
def markdown() -> str:
    return build_report([DATA]).markdown


def test_table_one(markdown: str) -> None:
    assert _section(markdown, "Table I")[2:] == [
        "| 2-5 | 4 | 75.0 | 3.00 / 6.00 | 2.00 / 4 | 1.33 / 2 | 99.3 | 73 / 1,813 | 1.3 / 9 |",
        "| 5 | 2 | 100.0 | 15.00 / 20.00 | 4.00 / 6 | 4.00 / 6 | 96.9 | 94.4 / 1,417 | 1.6 / 14 |",
        "| 10 | 2 | 50.0 | 200.00 / 300.00 | 10.00 / 15 | 5.00 / 5 | 64.0 | 1,048 / 33,300 | 5.2 / 118 |",
        "| 10-two-class | 2 | 100.0 | 2.00 / 3.00 | 2.00 / 3 | 2.00 / 3 | - | - | - |",
        "| 10-two-class (classes none) | 2 | 50.0 | 6.00 / 8.00 | 20.00 / 30 | 10.00 / 10 | - | - | - |",
    ]


def test_table_two(markdown: str) -> None:
    assert _section(markdown, "Table II")[2:] == [
        "| 5 in shipping-box | 2 | 50.0 | 10.00 / 15.00 | 6.00 / 9 | 3.00 / 3 | 97.0 | 65.1 / 5,800 | 2.1 / 46 |",
    ]


def test_fig15_and_fig16_tables(markdown: str) -> None:
    assert _section(markdown, "Fig. 15")[2:] == [
        "| Std | 2 | 50.0 | 20.00 / 30 | 10.00 / 10 | 6.00 / 8.00 | 14.45 / 239 |",
        "| Equiv | 2 | 100.0 | 2.00 / 3 | 2.00 / 3 | 2.00 / 3.00 | 1.65 / 7 |",
    ]
    assert _section(markdown, "Fig. 16")[2:] == [
        "| 10 | 0 | 2 | 50.0 | 10.00 / 15 | 5.00 / 5 | 200.00 / 300.00 |",
        "| 10 | 1 | 2 | 100.0 | 3.00 / 4 | 3.00 / 4 | 60.00 / 70.00 |",
        "| 10 | 2 | 3 | 66.7 | 0.67 / 1 | 1.00 / 1 | 20.00 / 40.00 |",
    ]


def test_fig11_counts_offline_versus_ndop() -> None:
    counts = fig11_counts(group_rows(load_rows([DATA])))
    names, offline, ndop = counts["2-5"]
    assert names == ["small-mailer", "mailer", "medium-box", "large-box", "shipping-box", "none", "timeout"]
    assert offline == [2, 1, 1, 0, 0, 0, 0]
    assert ndop == [1, 1, 1, 0, 0, 1, 0]
    assert counts["10"][2] == [0, 0, 0, 0, 1, 0, 1]  # the set that ran out of time is not a "none"


def test_all_groups_table_counts_errors_and_timeouts(markdown: str) -> None:
    rows = _section(markdown, "All groups")[2:]
    assert len(rows) == 8
    assert "| 10 | ndop | 0 | auto | optimise | 2 | 1 | 50.0 | 1 | 0 | 200.00 / 300.00 | 10.00 / 15 |" in rows
    assert "| 10 | ndop | 2 | auto | optimise | 3 | 2 | 66.7 | 0 | 1 | 20.00 / 40.00 | 0.67 / 1 |" in rows


def test_paper_numbers_are_the_papers() -> None:
    assert PAPER_TABLE_I["10"] == (64.0, 1048, 33300, 5.2, 118)
    assert PAPER_TABLE_II["10"] == (43.7, 2850, 85478, 45.8, 5363)


def test_rows_agree_with_a_direct_computation() -> None:
    rows = [json.loads(line) for line in DATA.read_text().splitlines()]
    for group in group_rows(load_rows([DATA])):
        mine = [r for r in rows if (r["category"], r["mode"], r["buffer"], r["classes"]) ==
                (group.key.category, group.key.mode, group.key.buffer, group.key.classes)]
        assert group.sets == len(mine)
        assert group.certified == sum(r["certified"] for r in mine)
        assert group.calls_max == max(r["oracle_calls"] for r in mine)
        assert group.time_mean == pytest.approx(sum(r["seconds"] for r in mine) / len(mine))
        plans = [r["plans"] for r in mine if r["certified"] and r["plans"] is not None]
        assert group.plans_max == (max(plans) if plans else None)
        assert group.plans_mean == (pytest.approx(sum(plans) / len(plans)) if plans else None)


def test_duplicate_rows_count_once(tmp_path) -> None:
    copy = tmp_path / "again.jsonl"
    copy.write_text(DATA.read_text())
    assert build_report([DATA, copy]).markdown.replace(str(copy), "").count("| 2-5 | 4 |") == 1


def test_writes_markdown_and_figures_and_never_overwrites(tmp_path, capsys) -> None:
    folder = tmp_path / "out"
    assert main(["report", str(DATA), "-o", str(folder)]) == 0
    printed = capsys.readouterr().out
    assert (folder / "report.md").read_text() == printed
    for name in FIGURES:
        assert (folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"({name})" in printed
    assert main(["report", str(DATA), "-o", str(folder)]) == 2
    assert main(["report", str(DATA), "-o", str(folder), "--force"]) == 0
    assert main(["report", str(tmp_path / "missing.jsonl")]) == 2
    with pytest.raises(InputError):
        build_report([])


def test_cpu_limited_rows_report_cpu_seconds(tmp_path) -> None:
    rows = [
        {"id": "5-a", "category": "5", "mode": "ndop", "certified": True, "seconds": 9.0, "cpu_seconds": 2.0,
         "cpu_limit": 120.0, "oracle_calls": 2, "plans": 1},
        {"id": "5-b", "category": "5", "mode": "ndop", "certified": True, "seconds": 11.0, "cpu_seconds": 4.0,
         "cpu_limit": 120.0, "oracle_calls": 2, "plans": 1},
        {"id": "10-a", "category": "10", "mode": "ndop", "certified": True, "seconds": 5.0, "cpu_seconds": 4.0,
         "cpu_limit": None, "oracle_calls": 2, "plans": 1},
        {"id": "10-b", "category": "10", "mode": "ndop", "certified": True, "seconds": 7.0, "cpu_seconds": 6.0,
         "cpu_limit": 60.0, "oracle_calls": 2, "plans": 1},
    ]
    path = tmp_path / "r.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    groups = {g.key.category: g for g in group_rows(load_rows([path]))}
    assert (groups["5"].clock, groups["5"].time_mean, groups["5"].time_max) == ("cpu", 3.0, 4.0)
    # a row without a CPU limit counts its wall seconds, even when its CPU seconds were recorded
    assert (groups["10"].clock, groups["10"].time_mean) == ("mixed", 5.5)
    table = _section(build_report([path]).markdown, "Table I")
    assert table[2].startswith("| 5 | 2 | 100.0 | 3.00 / 4.00 CPU |")
    assert table[3].startswith("| 10 | 2 | 100.0 | 5.50 / 6.00 CPU and wall |")
