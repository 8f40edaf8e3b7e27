"""The SAT side's conventions: solver choice, CP-SAT workers, assignments back from counterexamples, python -m."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest
from pysat.formula import CNF

from anyorder.cli import main
from anyorder.certify.runner import SAT_SOLVERS
from anyorder.encodings.instances import random_3sat
from anyorder.encodings.threesat import ThreeSat, from_cnf, read_dimacs, to_cnf, to_dimacs


def _satisfiable(formula: ThreeSat) -> bool:
    return any(formula.satisfied_by(dict(enumerate(bits, start=1)))
               for bits in itertools.product((False, True), repeat=formula.num_vars))


@pytest.mark.parametrize("seed", range(6))
def test_every_solver_agrees_and_the_assignment_reads_back(tmp_path, capsys, seed):
    formula = random_3sat(5, 4.26, seed=seed)
    cnf_path, inst = tmp_path / "f.cnf", tmp_path / "inst.json"
    cnf_path.write_text(to_dimacs(formula))
    assert main(["reduce", str(cnf_path), "-o", str(inst)]) == 0
    answers = set()
    for solver in SAT_SOLVERS:
        capsys.readouterr()
        assert main(["verify", str(inst), "--solver", solver]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["stats"]["solver"] == solver
        answers.add(out["covered"])
        (tmp_path / f"{solver}.json").write_text(json.dumps(out))
    capsys.readouterr()
    assert main(["verify", str(inst), "--engine", "cpsat", "--workers", "2"]) == 0
    answers.add(json.loads(capsys.readouterr().out)["covered"])
    assert answers == {not _satisfiable(formula)}
    for solver in SAT_SOLVERS:
        assert main(["reduce", str(cnf_path), "--assignment", str(tmp_path / f"{solver}.json")]) == 0
        lines = capsys.readouterr().out.splitlines()
        if answers == {True}:
            assert lines == ["s UNSATISFIABLE"]
            continue
        assert lines[0] == "s SATISFIABLE"
        values = [int(v) for v in lines[1].split()[1:-1]]
        assert formula.satisfied_by({abs(v): v > 0 for v in values})


def test_a_forged_assignment_is_refused(tmp_path, capsys):
    cnf_path = tmp_path / "f.cnf"
    cnf_path.write_text("p cnf 2 2\n1 2 0\n-1 2 0\n")
    bad = tmp_path / "cx.json"
    bad.write_text(json.dumps({"order": ["not_x1", "not_x2", "x1", "x2"], "prefix": [], "precedences": []}))
    assert main(["reduce", str(cnf_path), "--width", "0", "--assignment", str(bad)]) == 2
    assert "does not encode a satisfying assignment" in capsys.readouterr().err


def test_solver_and_workers_need_their_engine(tmp_path, capsys):
    inst = tmp_path / "i.json"
    inst.write_text(json.dumps({"items": ["a", "b"], "cdgs": [[["a", "b"]]]}))
    assert main(["verify", str(inst), "--engine", "cpsat", "--solver", "glucose4"]) == 2
    assert "--solver needs the sat engine" in capsys.readouterr().err
    assert main(["verify", str(inst), "--workers", "2"]) == 2
    assert "--workers needs the cpsat engine" in capsys.readouterr().err
    assert main(["verify", str(inst), "--solver", "maplechrono", "--proof", str(tmp_path / "p.json")]) == 2
    assert "cannot log proofs" in capsys.readouterr().err


def test_narrow_clause_hints_at_width_zero(tmp_path, capsys):
    cnf_path = tmp_path / "f.cnf"
    cnf_path.write_text("p cnf 3 1\n1 -2 0\n")
    assert main(["reduce", str(cnf_path), "-o", str(tmp_path / "o.json")]) == 2
    assert "(--width 0 accepts clauses of any width)" in capsys.readouterr().err
    assert main(["reduce", str(cnf_path), "-o", str(tmp_path / "o.json"), "--width", "0"]) == 0


def test_dimacs_goes_through_pysat_cnf():
    formula = random_3sat(7, 4.0, seed=3)
    cnf = to_cnf(formula)
    assert isinstance(cnf, CNF) and from_cnf(cnf) == formula
    assert read_dimacs(to_dimacs(formula)) == formula
    assert from_cnf(CNF(from_string=to_dimacs(formula))) == formula


def test_python_dash_m(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "anyorder", "--version"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("anyorder ")
    proc = subprocess.run([sys.executable, "-m", "anyorder", "verify", str(tmp_path / "none.json")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
