"""`anyorder certify` end to end with the synthetic oracle (fast): options, outputs, refusals."""

from __future__ import annotations

import json

import pytest

from anyorder.cli import main
from anyorder.proofs.certificate import load_certificate
from anyorder.proofs.check import check_certificate


@pytest.fixture
def items_file(tmp_path):
    p = tmp_path / "items.json"
    p.write_text(json.dumps({"items": [{"id": f"i{k}", "source": "box:0.05,0.05,0.05"} for k in range(4)]}))
    return p


def _status(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def test_parallel_counterexamples_make_a_valid_certificate(items_file, tmp_path, capsys):
    out = tmp_path / "cert.json"
    code = main(["certify", str(items_file), "-o", str(out), "--oracle", "synthetic", "--keep-probability", "1",
                 "--container", "shipping-box", "--counterexamples", "3", "--workers", "2", "--quiet", "--json",
                 "--classes", "none"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["certified"] and summary["container"] == "shipping-box"
    report = check_certificate(load_certificate(out), tmp_path, abstract=True)
    assert report.valid and report.abstract, report.reasons
    assert len(load_certificate(out)["plans"]) >= 24  # p = 1: one order per plan


def test_refuses_to_overwrite_and_bad_counts(items_file, tmp_path, capsys):
    out = tmp_path / "cert.json"
    out.write_text("mine")
    assert _status(["certify", str(items_file), "-o", str(out), "--oracle", "synthetic"]) == 2
    assert out.read_text() == "mine" and "already exists" in capsys.readouterr().err
    assert _status(["certify", str(items_file), "-o", str(tmp_path / "x.json"), "--workers", "0"]) == 2
    assert _status(["certify", str(items_file), "-o", str(items_file), "--force", "--oracle", "synthetic"]) == 2
    assert "also an input" in capsys.readouterr().err


@pytest.mark.parametrize("extra", [[], ["--buffer", "1"], ["--engine", "cpsat"], ["--engine", "recursive"]])
def test_certificate_of_an_incremental_run_passes_check(items_file, tmp_path, capsys, extra):
    """NDOP-Solve grows its plans in a coverage session; the proof is still of the canonical CNF."""
    out = tmp_path / "cert.json"
    code = main(["certify", str(items_file), "-o", str(out), "--oracle", "synthetic", "--keep-probability", "0.5",
                 "--container", "shipping-box", "--max-plans", "500", "--quiet", "--classes", "none", *extra])
    assert code == 0
    cert = load_certificate(out)
    assert len(cert["plans"]) > 1  # several rounds, so the session answered more than once
    report = check_certificate(cert, tmp_path, abstract=True)  # synthetic plans: abstract
    assert report.valid and report.abstract, report.reasons
    assert main(["check", str(out), "--abstract"]) == 0


def test_bad_dask_address_is_one_line_and_status_2(items_file, tmp_path, capsys):
    status = _status(["certify", str(items_file), "-o", str(tmp_path / "c.json"), "--oracle", "synthetic",
                      "--dask", "nowhere"])
    assert status == 2
    err = capsys.readouterr().err
    assert "--dask takes" in err and "Traceback" not in err


@pytest.mark.parametrize("cap", [["--mode", "ndop", "--max-plans", "2"], ["--mode", "qop", "--max-nodes", "3"]])
def test_a_cap_is_reported_as_a_cap_not_a_refutation(items_file, tmp_path, capsys, cap):
    out = tmp_path / "attempt.json"
    # p = 1: every plan covers one order, so 24 orders need more than the cap allows.
    assert main(["certify", str(items_file), "-o", str(out), "--oracle", "synthetic", "--keep-probability", "1",
                 "--container", "shipping-box", "--quiet", "--classes", "none", *cap]) == 0
    printed = capsys.readouterr().out
    assert "shipping-box: capped" in printed and "stopped at a cap" in printed and "refuted" not in printed
    document = json.loads(out.read_text())
    assert document["capped"] == ["shipping-box"] and document["attempts"][0]["outcome"] == "capped"
    assert "stopped at a cap, not refuted: shipping-box (" in document["reason"]

