"""A certificate's coverage proof in the formats standard checkers read: DIMACS CNF and DRAT text.

:func:`export_coverage_proof` writes, for a certificate whose coverage proof
is DRUP, the canonical CNF of its claim (``coverage.cnf``), the proof
(``coverage.drat``; DRUP is DRAT without RAT steps) and its LRAT elaboration
when the certificate carries one (``coverage.lrat``), so that drat-trim
(``drat-trim coverage.cnf coverage.drat``), an LRAT checker (``lrat-check
coverage.cnf coverage.lrat``, cake_lpr) or any other checker can recheck the
coverage claim without anyorder.  :func:`read_dimacs` reads a CNF
back (the project's own checker then reads the DRAT file with
:func:`~anyorder.proofs.drup.check_drup`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from anyorder.errors import InputError
from anyorder.proofs.canonical import CanonicalCnf, canonical_cnf_named

CNF_FILE = "coverage.cnf"
DRAT_FILE = "coverage.drat"
LRAT_FILE = "coverage.lrat"


def read_dimacs(text: str) -> tuple[int, list[list[int]]]:
    """``(number of variables, clauses)`` of a DIMACS CNF text; :class:`InputError` if malformed.

    Examples
    --------
    >>> read_dimacs("c hello\\np cnf 2 2\\n1 -2 0\\n2 0\\n")
    (2, [[1, -2], [2]])
    """
    header: tuple[int, int] | None = None
    numbers: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words or words[0] == "c":
            continue
        if words[0] == "p":
            if header is not None or len(words) != 4 or words[1] != "cnf":
                raise InputError(f"DIMACS line {number}: a bad or second 'p cnf' header")
            try:
                header = (int(words[2]), int(words[3]))
            except ValueError:
                raise InputError(f"DIMACS line {number}: the header needs two counts") from None
            continue
        if header is None:
            raise InputError(f"DIMACS line {number}: a clause before the 'p cnf' header")
        try:
            numbers.extend(int(w) for w in words)
        except ValueError:
            raise InputError(f"DIMACS line {number}: not a clause: {line.strip()!r}") from None
    if header is None:
        raise InputError("no 'p cnf' header")
    clauses: list[list[int]] = []
    current: list[int] = []
    for x in numbers:
        if x == 0:
            clauses.append(current)
            current = []
        elif abs(x) > header[0]:
            raise InputError(f"literal {x} exceeds the {header[0]} variables of the header")
        else:
            current.append(x)
    if current:
        raise InputError("the last clause does not end with 0")
    if len(clauses) != header[1]:
        raise InputError(f"the header says {header[1]} clauses, the file has {len(clauses)}")
    return header[0], clauses


def certificate_cnf(data: Mapping[str, Any]) -> CanonicalCnf:
    """The canonical CNF a certificate's DRUP coverage proof refutes (from its claim and plans).

    Raises
    ------
    InputError
        If the certificate has no DRUP coverage proof (a search tree, or a QOP policy), or a malformed claim.
    """
    proof = data.get("coverage_proof")
    if not isinstance(proof, Mapping) or proof.get("kind") != "drup":
        kind = proof.get("kind") if isinstance(proof, Mapping) else None
        raise InputError(f"the certificate's coverage proof is {kind or 'missing'!s}, not DRUP: there is no CNF "
                         "and DRAT proof to export")
    claim = data.get("claim") if isinstance(data.get("claim"), Mapping) else {}
    try:
        items = [str(entry["id"]) for entry in data["items"]]
        cdgs = [[tuple(edge) for edge in plan["cdg"]] for plan in data["plans"]]
    except (KeyError, TypeError) as exc:
        raise InputError(f"the certificate's items or plans cannot be read ({exc.__class__.__name__})") from None
    return canonical_cnf_named(str(proof.get("cnf")), items, cdgs, int(claim.get("buffer") or 0))


def export_coverage_proof(data: Mapping[str, Any], folder: str | Path) -> list[Path]:
    """Write ``coverage.cnf`` (DIMACS), ``coverage.drat`` and, if made, ``coverage.lrat`` into ``folder``.

    Returns the paths written.

    The folder is created if needed; existing files are never replaced.

    Examples
    --------
    >>> import tempfile
    >>> cert = {"claim": {"buffer": 0}, "items": [{"id": "a"}, {"id": "b"}],
    ...         "plans": [{"cdg": [["a", "b"]]}, {"cdg": [["b", "a"]]}],
    ...         "coverage_proof": {"kind": "drup", "cnf": "pairwise-transitive/1", "lines": ["0"]}}
    >>> with tempfile.TemporaryDirectory() as d:
    ...     paths = export_coverage_proof(cert, d)
    ...     [p.name for p in paths], read_dimacs(paths[0].read_text())
    (['coverage.cnf', 'coverage.drat'], (1, [[-1], [1]]))
    """
    cnf = certificate_cnf(data)
    lines = [str(line) for line in data["coverage_proof"].get("lines") or []]
    if not any(line.strip() == "0" for line in lines):
        lines.append("0")
    texts = {CNF_FILE: cnf.to_dimacs() + "\n", DRAT_FILE: "\n".join(lines) + "\n"}
    lrat = data["coverage_proof"].get("lrat")
    if isinstance(lrat, list):
        texts[LRAT_FILE] = "\n".join(map(str, lrat)) + "\n"
    target = Path(folder)
    paths = [target / name for name in texts]
    for path in paths:
        if path.exists():
            raise InputError(f"{str(path)!r} already exists; export into an empty folder")
    try:
        target.mkdir(parents=True, exist_ok=True)
        for path in paths:
            path.write_text(texts[path.name], encoding="ascii")
    except OSError as exc:
        raise InputError(f"cannot write into {str(target)!r}: {exc.strerror or exc}") from None
    return paths
