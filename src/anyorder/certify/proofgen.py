"""Generate coverage proofs: DRUP refutations of the canonical CNF, and search trees.

Both kinds are checked by :mod:`anyorder.proofs.coverage_check`, which trusts
neither this module nor any engine.

* :func:`drup_proof_of_coverage` runs a proof-logging PySAT solver (CaDiCaL
  1.9.5 by default) on the canonical CNF of :mod:`anyorder.proofs.canonical`
  and returns its DRUP lines.  Plain coverage and k-buffers; classes have no
  canonical CNF.
* :func:`lrat_of_coverage_proof` elaborates such a proof into LRAT (each
  needed lemma with the clauses its unit propagation uses), checked in linear
  time.
* :func:`search_tree_proof` runs an exact search over arrival prefixes and
  records it in the ``anyorder-search-tree/1`` format of
  :mod:`anyorder.proofs.search_tree`: plain, buffered, classes, or both.
  Equal search states (the remaining arrivals and the set of plan states)
  share one node, so the tree is a DAG.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from anyorder.certify.recursive_classes import ClassMachine
from anyorder.certify.runner import PROOF_SOLVERS, SatRun
from anyorder.deadline import deadline_after, now
from anyorder.errors import Infeasible, InputError, TimeLimitReached
from anyorder.model import CDG, ItemId, validate_classes
from anyorder.proofs.canonical import canonical_cnf, normalise_cdgs
from anyorder.proofs.drup import elaborate_lrat
from anyorder.proofs.search_tree import TREE_FORMAT

State = tuple[int, int, int]  # (plan index, packed mask, buffer mask)


def lrat_of_coverage_proof(items: Sequence[ItemId], cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
                           lines: Sequence[str], buffer: int = 0) -> list[str]:
    """The LRAT elaboration of a DRUP coverage proof: the lemmas it needs, each with its unit-propagation hints.

    Made once here, it lets the checker verify the claim in time linear in the
    proof (:func:`anyorder.proofs.drup.check_lrat`) instead of redoing every
    unit propagation.

    Examples
    --------
    >>> items, cdgs = ["a", "b"], [[("a", "b")], [("b", "a")]]
    >>> lrat_of_coverage_proof(items, cdgs, drup_proof_of_coverage(items, cdgs)[1])
    ['4 0 1 2 0']
    """
    return elaborate_lrat(canonical_cnf(items, cdgs, buffer).clauses, lines)


def drup_proof_of_coverage(
    items: Sequence[ItemId],
    cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
    buffer: int = 0,
    *,
    solver: str = "cadical195",
    time_limit: float | None = None,
) -> tuple[str, list[str]]:
    """Refute the canonical CNF of the coverage claim with a proof-logging SAT solver.

    Parameters
    ----------
    items : sequence of str
        The item ids (their order fixes the CNF's numbering).
    cdgs : iterable of CDG or edge lists
        One per plan.
    buffer : int
        The k of a k-item buffer (0: plain coverage).
    solver : str
        A PySAT solver that logs proofs: ``cadical195``, ``cadical153``,
        ``glucose4``, ``glucose42`` or ``lingeling``.
    time_limit : float, optional
        Seconds before :class:`~anyorder.errors.TimeLimitReached`.

    Returns
    -------
    (str, list of str)
        The canonical CNF's name and the DRUP proof lines, ending with ``0``.

    Raises
    ------
    Infeasible
        If the CNF is satisfiable: some order is covered by no CDG (the
        order rides along as ``counterexample``).

    Examples
    --------
    >>> name, lines = drup_proof_of_coverage(["a", "b"], [[("a", "b")], [("b", "a")]])
    >>> name, lines[-1]
    ('pairwise-transitive/1', '0')
    """
    if solver not in PROOF_SOLVERS:
        raise InputError(f"SAT solver {solver!r} cannot log proofs (choose from {', '.join(PROOF_SOLVERS)})")
    cnf = canonical_cnf(items, cdgs, buffer)
    if any(not c for c in cnf.clauses):
        return cnf.name, ["0"]  # a CDG that accepts every order: the formula holds the empty clause
    deadline = deadline_after(time_limit)
    with SatRun(cnf.clauses, solver=solver, proof=True) as run:
        answer = run.solve(deadline=deadline)
        if answer is None:
            raise TimeLimitReached(time_limit or 0.0, run.stats())
        if answer:
            order = cnf.decode_order(run.model or [])
            raise Infeasible("not covered: some arrival order is compatible with no CDG", order)
        lines = run.proof()
    ends = [i for i, line in enumerate(lines) if line.strip() == "0"]
    if ends:
        del lines[ends[0] + 1 :]  # what a solver logs after the empty clause proves nothing more
    else:
        lines.append("0")  # the solver's final conflict is at level 0, so the empty clause is RUP
    return cnf.name, lines


class _TreeBuilder:
    """Exact search over arrival prefixes that writes every node it proves.

    The search moves are the class search's (:class:`~anyorder.certify.recursive_classes.ClassMachine`:
    arrival steps, cleaning, the success test, the singleton test); without
    classes every item is its own class.  What this adds is the record of each
    node and the memo that turns the tree into a DAG.
    """

    def __init__(
        self,
        items: tuple[ItemId, ...],
        cdgs: list[CDG],
        k: int,
        classes: Mapping[ItemId, str] | None,
        time_limit: float | None,
    ) -> None:
        self.items = items
        self.k = k
        self.machine = ClassMachine(items, cdgs, classes if classes is not None else {v: v for v in items}, k)
        self.symbols = list(self.machine.class_names)
        self.masks = list(self.machine.class_masks)
        self.with_classes = classes is not None
        self.nodes: list[dict[str, Any]] = []
        self.memo: dict[tuple[tuple[int, ...], frozenset[State]], int] = {}
        self.time_limit = time_limit
        self.deadline = deadline_after(time_limit)
        self.calls = 0

    def _names(self, mask: int) -> list[ItemId]:
        return [v for i, v in enumerate(self.items) if mask >> i & 1]

    def _skippable(self, states: Iterable[State], symbol: int) -> bool:
        # Every state has the class's unarrived items (as many as are left), so None means "not all singletons".
        return all(self.machine.free_class_item(state, symbol) is not None for state in states)

    def _leaf(self, plan: int, packed: int, buffer: int) -> dict[str, Any]:
        if not self.with_classes:
            return {"leaf": plan}
        return {"leaf": plan, "packed": self._names(packed), "buffered": self._names(buffer)}

    def build(self, counts: tuple[int, ...], states: frozenset[State], prefix: list[int]) -> int:
        """The index of a node proving every completion covered; Infeasible otherwise."""
        self.calls += 1
        if self.deadline is not None and self.calls % 256 == 0 and now() > self.deadline:
            raise TimeLimitReached(self.time_limit or 0.0, {"nodes": len(self.nodes)})
        first_key = (counts, states)
        if first_key in self.memo:
            return self.memo[first_key]
        for state in sorted(states):
            if self.machine.succeeds(state):
                self.nodes.append(self._leaf(*state))
                self.memo[first_key] = len(self.nodes) - 1
                return len(self.nodes) - 1
        if not states:
            shown = [self.symbols[s] for s in prefix]
            raise Infeasible("not covered: every completion of this arrival prefix is uncovered", shown)
        counts_list = list(counts)
        skip = []
        for s, left in enumerate(counts):
            if left and self._skippable(states, s):
                skip.append(s)
                counts_list[s] = 0
                states = frozenset((p, packed | (self.masks[s] & ~(packed | buf)), buf) for p, packed, buf in states)
        counts = tuple(counts_list)
        # Memoised on the state before the skips only: a node's skip list belongs to it.
        node: dict[str, Any] = {}
        if skip:
            node["skip"] = [self.symbols[s] for s in skip]
        self.nodes.append(node)
        here = len(self.nodes) - 1
        branch: dict[str, int] = {}
        for s, left in enumerate(counts):
            if not left:
                continue
            child = frozenset(t for state in states for t in self.machine.step(state, s))
            child_counts = counts[:s] + (left - 1,) + counts[s + 1 :]
            branch[self.symbols[s]] = self.build(child_counts, child, [*prefix, s])
        node["branch"] = branch
        self.memo[first_key] = here
        return here


def search_tree_proof(
    items: Sequence[ItemId],
    cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
    buffer: int = 0,
    classes: Mapping[ItemId, str] | None = None,
    *,
    time_limit: float | None = None,
) -> dict[str, Any]:
    """A search-tree proof (``anyorder-search-tree/1``) that the CDGs cover every arrival.

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : iterable of CDG or edge lists
        One per plan.
    buffer : int
        The k of a k-item buffer (0: none).
    classes : dict, optional
        Item id -> class name: arrivals are then classes, not items.
    time_limit : float, optional
        Seconds before :class:`~anyorder.errors.TimeLimitReached`.

    Returns
    -------
    dict
        The JSON-able proof, node 0 its root (see :mod:`anyorder.proofs.search_tree`).

    Raises
    ------
    Infeasible
        If some arrival sequence is covered by no CDG (the killing prefix
        rides along as ``counterexample``).

    Examples
    --------
    >>> tree = search_tree_proof(["a", "b"], [[("a", "b")], [("b", "a")]])
    >>> tree["nodes"]
    [{'branch': {'a': 1, 'b': 2}}, {'leaf': 0}, {'leaf': 1}]
    """
    items = tuple(items)
    graphs = normalise_cdgs(items, cdgs)
    if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
    if classes is not None:
        classes = validate_classes(items, classes)
    builder = _TreeBuilder(items, graphs, buffer, classes, time_limit)
    counts = tuple(m.bit_count() for m in builder.masks)
    start = frozenset((i, 0, 0) for i in range(len(graphs)))
    builder.build(counts, start, [])
    return {
        "format": TREE_FORMAT,
        "arrivals": "items" if classes is None else "classes",
        "buffer": buffer,
        "nodes": builder.nodes,
    }
