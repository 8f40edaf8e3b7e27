"""Output paths are checked before any work: a missing folder, a folder named as a file, a file as a folder.

Each command is given an input file that no command can read (not JSON, not DIMACS): the answer names
the output, which proves the output was checked before any input was read.
"""

from __future__ import annotations

import pytest

from conftest import anyorder, refused

MISSING = "/nonexistent/anyorder-out"


CASES = {
    "certify missing folder": (["certify", "{input}", "-o", f"{MISSING}/o.json"], "does not exist"),
    "certify folder": (["certify", "{input}", "-o", "{folder}"], "is a folder"),
    "certify existing": (["certify", "{input}", "-o", "{file}"], "already exists"),
    "plan -o": (["plan", "{input}", "-o", f"{MISSING}/p.json"], "does not exist"),
    "plan --png folder": (["plan", "{input}", "--png", "{folder}"], "png"),
    "plan --png suffix": (["plan", "{input}", "--png", "{tmp}/p.xyz"], "*.png"),
    "plan --png missing": (["plan", "{input}", "--png", f"{MISSING}/p.png"], "does not exist"),
    "reduce": (["reduce", "{input}", "-o", f"{MISSING}/i.json"], "does not exist"),
    "verify --proof": (["verify", "{input}", "--proof", "{folder}"], "is a folder"),
    "dataset": (["dataset", "--category", "5", "--count", "1", "-o", f"{MISSING}/d.jsonl", "--containers",
                 "{input}"], "does not exist"),
    "batch -o": (["batch", "{input}", "-o", "{folder}"], "is a folder"),
    "batch -o missing": (["batch", "{input}", "-o", f"{MISSING}/r.jsonl"], "does not exist"),
    "batch --certificates": (["batch", "{input}", "-o", "{tmp}/r.jsonl", "--certificates", "{file}"],
                             "is a file, not a folder"),
    "report": (["report", "{input}", "-o", "{file}"], "is a file, not a folder"),
    "demo": (["demo", "--out", "{file}"], "is a file, not a folder"),
    "complexity": (["complexity", "--plot", "{folder}"], "is a folder"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_output_is_refused_first(tmp_path, name) -> None:
    (tmp_path / "a-folder").mkdir()
    (tmp_path / "a-file").write_text("mine\n")
    (tmp_path / "unreadable.json").write_text("not an input\n")
    names = {"folder": tmp_path / "a-folder", "file": tmp_path / "a-file", "tmp": tmp_path,
             "input": tmp_path / "unreadable.json"}
    argv, words = CASES[name]
    refused(anyorder(*(a.format(**names) for a in argv)), words)
    assert (tmp_path / "a-file").read_text() == "mine\n"


def _read_only_folder(tmp_path):
    """A folder no file can be made in: mode 0555 for an ordinary user; for root, which that does not stop,
    ``/proc`` (the kernel refuses new files there whoever asks)."""
    import os

    if os.geteuid() == 0:
        return "/proc"
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o555)
    return str(folder)


READ_ONLY_CASES = {
    "certify": (["certify", "{input}", "-o", "{ro}/o.json"], "not writable"),
    "reduce": (["reduce", "{cnf}", "-o", "{ro}/i.json"], "not writable"),
    "plan --png": (["plan", "{input}", "--png", "{ro}/p.png"], "not writable"),
    "batch --certificates": (["batch", "{input}", "-o", "{tmp}/r.jsonl", "--certificates", "{ro}/certs"],
                             "not writable"),
    "report": (["report", "{input}", "-o", "{ro}/report"], "not writable"),
}


@pytest.mark.parametrize("name", sorted(READ_ONLY_CASES))
def test_read_only_output_is_refused_before_the_work(tmp_path, name) -> None:
    cnf = tmp_path / "f.cnf"
    cnf.write_text("p cnf 3 1\n1 2 3 0\n")
    (tmp_path / "unreadable.json").write_text("not an input\n")
    names = {"ro": _read_only_folder(tmp_path), "tmp": tmp_path, "cnf": cnf, "input": tmp_path / "unreadable.json"}
    argv, words = READ_ONLY_CASES[name]
    refused(anyorder(*(a.format(**names) for a in argv)), words)
