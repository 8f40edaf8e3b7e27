"""Coverage proofs leave anyorder as DIMACS and DRAT files, and the project's own checker reads them back."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from anyorder.certify.pipeline import certify_item_set
from anyorder.cli import main
from anyorder.encodings.instances import books_instance
from anyorder.instance import save_instance
from anyorder.model import Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.proofs.canonical import canonical_cnf
from anyorder.proofs.drup import check_drup, check_lrat
from anyorder.proofs.standard_formats import read_dimacs


@pytest.fixture(scope="module")
def certificate(tmp_path_factory) -> Path:
    items = [Item(f"m{k}", "box:0.1,0.1,0.1") for k in range(3)] + [Item("b", "box:0.2,0.1,0.1")]
    doc = certify_item_set(items, [Container("c", 1, 1, 1)], SyntheticOracle(0.4, seed=5),
                           CertifyOptions(mode="ndop", classes="none")).document
    assert doc["coverage_proof"]["kind"] == "drup" and len(doc["plans"]) >= 2
    path = tmp_path_factory.mktemp("cert") / "cert.json"
    path.write_text(json.dumps(doc))
    return path


def test_check_export_writes_files_the_checker_reads_back(certificate, tmp_path, capsys):
    out = tmp_path / "exported"
    assert main(["check", str(certificate), "--abstract", "--export", str(out)]) == 0
    assert "wrote" in capsys.readouterr().err
    num_vars, clauses = read_dimacs((out / "coverage.cnf").read_text())
    doc = json.loads(certificate.read_text())
    expected = canonical_cnf([i["id"] for i in doc["items"]], [p["cdg"] for p in doc["plans"]])
    assert num_vars == expected.num_vars and [tuple(c) for c in clauses] == list(expected.clauses)
    assert check_drup(clauses, (out / "coverage.drat").read_text()).valid
    assert check_lrat(clauses, (out / "coverage.lrat").read_text()).valid
    # A broken proof on disk is rejected when read back.
    assert not check_drup(clauses[:-1] if clauses[-1] else clauses[1:], ["0"]).valid


def test_export_never_overwrites_and_needs_a_drup_proof(certificate, tmp_path, capsys):
    out = tmp_path / "exported"
    out.mkdir()
    (out / "coverage.cnf").write_text("mine")
    assert main(["check", str(certificate), "--abstract", "--export", str(out)]) == 2
    assert (out / "coverage.cnf").read_text() == "mine" and "already exists" in capsys.readouterr().err
    doc = json.loads(certificate.read_text())
    doc["coverage_proof"] = {"kind": "search-tree", "tree": {}}
    other = tmp_path / "tree.json"
    other.write_text(json.dumps(doc))
    assert main(["check", str(other), "--export", str(tmp_path / "x")]) == 2
    assert "not DRUP" in capsys.readouterr().err


def test_check_time_limit_exits_3(certificate, capsys):
    assert main(["check", str(certificate), "--abstract", "--time-limit", "0.000001"]) == 3
    err = capsys.readouterr().err
    assert "time limit" in err and err.count("\n") == 1


def test_verify_writes_dimacs_and_a_plain_drup_proof(tmp_path, capsys):
    inst = books_instance(6)
    path = tmp_path / "books.json"
    save_instance(inst, path)
    proof, dimacs = tmp_path / "proof.json", tmp_path / "canonical.cnf"
    assert main(["verify", str(path), "--proof", str(proof), "--dimacs", str(dimacs)]) == 0
    assert json.loads(capsys.readouterr().out)["covered"]
    # The solver's own CNF and proof, beside the JSON.
    _, clauses = read_dimacs((tmp_path / "proof.cnf").read_text())
    assert check_drup(clauses, (tmp_path / "proof.drup").read_text()).valid
    assert json.loads(proof.read_text())["drup"] == (tmp_path / "proof.drup").read_text()
    num_vars, canonical = read_dimacs(dimacs.read_text())
    expected = canonical_cnf(inst.items, inst.cdgs)
    assert num_vars == expected.num_vars and [tuple(c) for c in canonical] == list(expected.clauses)
    # Nothing is overwritten without --force.
    assert main(["verify", str(path), "--proof", str(tmp_path / "other.json"), "--dimacs", str(dimacs)]) == 2
    assert "already exists" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [("1 0\n", "before the 'p cnf' header"), ("p cnf 1 1\n2 0\n", "exceeds"),
                                           ("p cnf 1 2\n1 0\n", "says 2 clauses"), ("p cnf 1 1\n1\n", "end with 0")])
def test_read_dimacs_refuses_malformed_text(text, message):
    from anyorder.errors import InputError

    with pytest.raises(InputError, match=message):
        read_dimacs(text)
