"""Check a coverage proof against the claim, trusting neither the solvers nor the encodings.

A coverage proof is one of::

    {"kind": "drup", "cnf": NAME, "lines": [DRUP line, ...], "lrat": [LRAT line, ...]}   "lrat" optional
    {"kind": "search-tree", "tree": {...}}

For ``drup`` the checker derives the canonical CNF named ``NAME`` itself from
the items and CDGs (:mod:`anyorder.proofs.canonical`), refusing a name that is
unknown or does not fit the claim (a buffer, or classes, which have no
canonical CNF), and runs its own DRUP checker (:mod:`anyorder.proofs.drup`).
For ``search-tree`` it walks the tree (:mod:`anyorder.proofs.search_tree`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from anyorder.errors import InputError
from anyorder.model import CDG, ItemId
from anyorder.proofs.canonical import CNF_NAMES, canonical_cnf, canonical_cnf_name, normalise_cdgs
from anyorder.proofs.drup import check_drup, check_lrat
from anyorder.proofs.search_tree import check_search_tree

PROOF_KINDS = ("drup", "search-tree")


def check_coverage_proof(
    items: Sequence[ItemId],
    cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
    proof: Any,
    *,
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
    deadline: Callable[[], None] | None = None,
) -> list[str]:
    """Every reason why ``proof`` fails to show that the CDGs cover every arrival.

    Parameters
    ----------
    items : sequence of str
        The item ids, in the claim's order (it fixes the canonical CNF's numbering).
    cdgs : iterable of CDG or edge lists
        One per plan.
    proof : dict
        ``{"kind": "drup", "cnf": name, "lines": [...]}`` or
        ``{"kind": "search-tree", "tree": {...}}``.
    buffer : int
        The claim's k (0: no buffer).
    classes : dict, optional
        The claim's item id -> class name map.
    deadline : callable, optional
        Polled during a long DRUP check; it raises to stop it.

    Returns
    -------
    list of str
        Empty iff the proof is valid.

    Raises
    ------
    InputError
        If the claim itself is malformed (unknown item, cyclic CDG, bad buffer).

    Examples
    --------
    >>> items, cdgs = ["a", "b"], [[("a", "b")], [("b", "a")]]
    >>> check_coverage_proof(items, cdgs, {"kind": "drup", "cnf": "pairwise-transitive/1", "lines": ["0"]})
    []
    >>> check_coverage_proof(items, cdgs[:1], {"kind": "drup", "cnf": "pairwise-transitive/1", "lines": ["0"]})
    ['DRUP proof line 1: lemma 0 is not implied by unit propagation']
    """
    graphs = normalise_cdgs(items, cdgs)
    if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
    if not isinstance(proof, dict):
        return ["the coverage proof must be a JSON object"]
    kind = proof.get("kind")
    if kind == "search-tree":
        if "tree" not in proof:
            return ["the search-tree proof has no 'tree'"]
        return check_search_tree(items, graphs, proof["tree"], buffer=buffer, classes=classes)
    if kind != "drup":
        return [f"unknown coverage proof kind {kind!r} (known: {', '.join(PROOF_KINDS)})"]
    if classes is not None:
        return ["a claim with classes has no canonical CNF; its coverage proof must be a search tree"]
    lines = proof.get("lines")
    if not isinstance(lines, list) or not all(isinstance(x, str) for x in lines):
        return ["the DRUP proof's 'lines' must be a list of strings"]
    name = proof.get("cnf")
    if name not in CNF_NAMES:
        return [f"unknown canonical CNF {name!r} (known: {', '.join(CNF_NAMES)})"]
    expected = canonical_cnf_name(buffer)
    if name != expected:
        claim = "without a buffer" if buffer == 0 else f"with a {buffer}-item buffer"
        return [f"CNF {name!r} does not fit a claim {claim} (expected {expected!r})"]
    cnf = canonical_cnf(items, graphs, buffer)
    lrat = proof.get("lrat")
    if lrat is not None:  # the elaborated proof: checked in linear time, the DRUP lines are not needed
        if not isinstance(lrat, list) or not all(isinstance(x, str) for x in lrat):
            return ["the LRAT proof's 'lrat' must be a list of strings"]
        if deadline is not None:
            deadline()
        result, what = check_lrat(cnf.clauses, lrat), "LRAT proof"
    else:
        result, what = check_drup(cnf.clauses, lines, deadline=deadline), "DRUP proof"
    if result.valid:
        return []
    where = what if result.line is None else f"{what} line {result.line}"
    return [f"{where}: {result.reason}"]
