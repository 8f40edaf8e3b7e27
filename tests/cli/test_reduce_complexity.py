"""`anyorder reduce` and `anyorder complexity` on the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from anyorder.cli import main
from anyorder.complexity import disagreements, format_table, parse_ratio_range, plot_complexity, run_complexity
from anyorder.encodings.instances import random_3sat
from anyorder.encodings.threesat import reduce_to_depset, to_dimacs
from anyorder.errors import InputError
from anyorder.instance import load_instance

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _cnf(tmp_path: Path, text: str, name: str = "f.cnf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reduce_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    formula = random_3sat(6, 4.26, seed=2)
    src = _cnf(tmp_path, to_dimacs(formula))
    out = tmp_path / "inst.json"
    assert main(["reduce", str(src), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "12 items" in err and f"{len(formula.clauses)} clauses" in err
    loaded = load_instance(out)
    expected, _ = reduce_to_depset(formula)
    assert loaded.items == expected.items
    assert [set(g.edges) for g in loaded.cdgs] == [set(g.edges) for g in expected.cdgs]
    # And the verify command answers on the written instance.
    assert main(["verify", str(out), "--engine", "recursive"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["engine"] == "recursive" and isinstance(answer["covered"], bool)


def test_reduce_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _cnf(tmp_path, "p cnf 3 1\n1 2 3 0\n")
    out = tmp_path / "inst.json"
    out.write_text("keep me")
    assert main(["reduce", str(src), "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert out.read_text() == "keep me"
    assert main(["reduce", str(src), "-o", str(out), "--force"]) == 0
    assert load_instance(out).items == ("x1", "x2", "x3", "not_x1", "not_x2", "not_x3")
    # Never the input, even with --force.
    assert main(["reduce", str(src), "-o", str(src), "--force"]) == 2
    assert "also an input" in capsys.readouterr().err
    assert src.read_text() == "p cnf 3 1\n1 2 3 0\n"


def test_reduce_width_error_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _cnf(tmp_path, "p cnf 4 2\n1 2 3 0\n1 -2 3 4 0\n")
    out = tmp_path / "inst.json"
    assert main(["reduce", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "anyorder: error: line 3: clause has 4 literals, expected 3 (--width 0 accepts clauses of any width)\n"
    assert not out.exists()
    assert main(["reduce", str(src), "-o", str(out), "--width", "0"]) == 0
    assert len(load_instance(out).cdgs) == 2


def test_reduce_missing_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reduce", str(tmp_path / "no.cnf"), "-o", str(tmp_path / "o.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_reduce_exit_code_in_a_subprocess(tmp_path: Path) -> None:
    src = _cnf(tmp_path, "p cnf 4 1\n1 2 3 4 0\n")
    exe = Path(sys.executable).with_name("anyorder")
    proc = subprocess.run([str(exe), "reduce", str(src), "-o", str(tmp_path / "o.json")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("anyorder: error: line 2: clause has 4 literals, expected 3 "
                                   "(--width 0 accepts clauses of any width)")
    assert "Traceback" not in proc.stderr


def test_complexity_cli_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "c.png"
    code = main(["complexity", "--vars", "3,4", "--ratios", "2:4:1", "--size", "4", "--seeds", "2",
                 "--engines", "recursive", "--time-limit", "5", "--plot", str(png)])
    assert code == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert lines[0].split()[:4] == ["sweep", "engine", "vars", "ratio"]
    assert len(lines) == 1 + 2 + 3  # header, two sizes, three ratios
    assert all(line.split()[1] == "recursive" for line in lines[1:])
    assert "[10/10] ratio n=4 ratio=4 seed=1 recursive:" in captured.err
    assert png.read_bytes()[:8] == PNG_MAGIC
    # The plot is not overwritten without --force.
    assert main(["complexity", "--vars", "3", "--seeds", "1", "--engines", "recursive", "--plot", str(png)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_complexity_cli_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["complexity", "--engines", "magic", "--vars", "3", "--quiet"]) == 2
    assert "unknown engine 'magic'" in capsys.readouterr().err
    assert main(["complexity", "--vars", "none", "--quiet"]) == 2
    assert "nothing to run" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:  # an argparse usage error
        main(["complexity", "--vars", "2"])
    assert info.value.code == 2
    assert "at least 3 variables" in capsys.readouterr().err
    assert main(["complexity", "--vars", "3", "--ratios", "5:2:1"]) == 2
    assert "bad ratio range" in capsys.readouterr().err


def test_run_complexity_rows_and_satisfiability() -> None:
    rows = run_complexity((3,), ratios=(0.0, 9.0), size=3, seeds=3, engines=("recursive",), time_limit=None)
    assert len(rows) == 9
    by_ratio = {r["ratio"]: [x["satisfiable"] for x in rows if x["ratio"] == r["ratio"] and x["sweep"] == "ratio"]
                for r in rows}
    assert by_ratio[0.0] == [True, True, True]  # no clauses: always satisfiable, never covered
    # 27 clauses on 3 variables: each formula is checked against a direct enumeration of assignments.
    from itertools import product

    for x in rows:
        f = random_3sat(x["num_vars"], x["ratio"], x["seed"])
        truth = any(f.satisfied_by(dict(zip(range(1, 4), bits))) for bits in product((False, True), repeat=3))
        assert x["satisfiable"] == truth
        assert x["work_name"] == "calls" and x["work"] >= 1 and not x["timeout"]
    assert disagreements(rows) == []


def test_timeouts_are_counted_not_fatal() -> None:
    rows = run_complexity((7,), seeds=2, engines=("recursive",), ratio=4.26, time_limit=1e-4)
    table = format_table(rows)
    # The timeouts column of the single line counts every run that ran out of time.
    line = table.splitlines()[1].split()
    assert int(line[7]) == sum(r["timeout"] for r in rows)
    assert all(r["satisfiable"] is None for r in rows if r["timeout"])


def test_disagreements_and_plot_errors(tmp_path: Path) -> None:
    base = {"sweep": "size", "num_vars": 3, "ratio": 4.26, "clauses": 13, "seed": 0, "timeout": False,
            "seconds": 0.1, "work": 1, "work_name": "calls"}
    rows = [dict(base, engine="recursive", satisfiable=True), dict(base, engine="sat", satisfiable=False)]
    assert disagreements(rows) == [("size", 3, 4.26, 0)]
    assert "engines disagree" in format_table(rows)
    with pytest.raises(InputError, match="nothing to plot"):
        plot_complexity([], tmp_path / "x.png")


def test_parse_ratio_range() -> None:
    assert parse_ratio_range("2:7:0.5") == tuple(2 + 0.5 * i for i in range(11))
    assert parse_ratio_range("3,4.26") == (3.0, 4.26)
    for bad in ("2:7", "a:b:c", "2:7:0", "-1"):
        with pytest.raises(InputError):
            parse_ratio_range(bad)
