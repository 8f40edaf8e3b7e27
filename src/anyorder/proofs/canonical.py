"""The canonical CNF of "some arrival order is compatible with no CDG", defined once.

A coverage claim is proved by refuting this formula: it is unsatisfiable iff
the CDGs cover every arrival order.  Prover and checker both derive it from
the item list and the CDGs with :func:`canonical_cnf`, so a DRUP proof of its
unsatisfiability can be checked without trusting any fast encoding.  Every
choice below is deterministic; the numbering is part of the definition.

``pairwise-transitive/1`` (plain coverage, no buffer)
    Items ``x_0 .. x_{n-1}`` in the given list order.  For each pair ``i < j``
    a variable ``b(i, j)``, true iff ``x_i`` arrives before ``x_j``; pairs are
    numbered in lexicographic order from 1, so ``b(i, j)`` is
    ``i*n - i*(i+1)/2 + (j - i)`` (see :func:`pair_variable`), and
    ``before(x_j, x_i)`` is the literal ``-b(i, j)``.  Clauses, in this order:

    1. for each triple ``i < j < l`` (lexicographic), no 3-cycle either way:
       ``[-b(i,j), -b(j,l), b(i,l)]`` then ``[b(i,j), b(j,l), -b(i,l)]``;
    2. for each CDG in list order, "some edge reversed": the literals
       ``-before(u, v)`` of its edges, edges sorted by the item positions of
       ``(u, v)`` (a CDG without edges gives the empty clause).

    A tournament without 3-cycles is a total order, so the models are exactly
    the arrival orders compatible with no CDG.

``pairwise-buffer-seqcounter/1`` (a k-item buffer, ``k >= 1``)
    The same pair variables and transitivity clauses.  Then, for each CDG G in
    list order, with ``N`` its non-roots (items with a parent) in item order
    and ``K = k + 1``: if ``|N| < K`` no order overflows G's buffer and G
    contributes the empty clause.  Otherwise G gets the clause
    ``[s(G, x) for x in N]`` ("the buffer overflows right after some x
    arrives"; the waiting count only grows when a non-root arrives, so these
    times suffice), and for each ``x in N``, new variables numbered in this
    order: ``s(G, x)``; ``w(G, x, v)`` for ``v in N`` ("v has arrived and
    waits when x has just arrived"); the counter ``c(j, c)`` for
    ``j = 1 .. |N|`` and ``c = 1 .. min(j, K)`` ("at least c of the first j
    w's are true").  Clauses, in this order, for each ``x``:

    * for each ``v in N``: if ``v != x``, ``[-w, before(v, x)]``; then
      ``[-w] + [before(x, a) for a in ancestors(v) if a != x]`` (ancestors in
      item order): v has an ancestor still to come;
    * the sequential counter, for ``j = 1 .. |N|``, ``c = 1 .. min(j, K)``:
      ``[-c(j,c), c(j-1,c), w_j]`` and, if ``c >= 2``,
      ``[-c(j,c), c(j-1,c), c(j-1,c-1)]``, where ``c(j-1, c)`` is left out
      when ``c > j - 1``;
    * ``[-s(G, x), c(|N|, K)]``.

    The counter only bounds from below, which is all the formula needs: a
    model overflows every CDG at the chosen time, and every uncovered order
    extends to a model by setting each variable to what it describes.

With equivalence classes there is no canonical CNF: a class string is
compatible with a plan iff some assignment of items realises it, which is
already NP-complete for one plan, so an exact CNF would have to encode that
search per plan.  Class claims are proved by search trees
(:mod:`anyorder.proofs.search_tree`).

Examples
--------
>>> cnf = canonical_cnf(["a", "b", "c"], [[("a", "b")], [("b", "a")]])
>>> cnf.name, cnf.num_vars, cnf.clauses[-2:]
('pairwise-transitive/1', 3, ((-1,), (1,)))
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

from anyorder.errors import InputError
from anyorder.model import CDG, ItemId

PLAIN_CNF = "pairwise-transitive/1"
BUFFER_CNF = "pairwise-buffer-seqcounter/1"
CNF_NAMES = (PLAIN_CNF, BUFFER_CNF)

Clause = tuple[int, ...]


def pair_variable(n: int, i: int, j: int) -> int:
    """The number of ``b(i, j)``, ``0 <= i < j < n``: pairs in lexicographic order from 1.

    Examples
    --------
    >>> [pair_variable(4, i, j) for i, j in [(0, 1), (0, 3), (1, 2), (2, 3)]]
    [1, 3, 4, 6]
    """
    if not 0 <= i < j < n:
        raise InputError(f"no pair variable b({i}, {j}) among {n} items")
    return i * n - i * (i + 1) // 2 + (j - i)


def canonical_cnf_name(buffer: int = 0) -> str:
    """The name of the canonical CNF for a claim with this buffer size.

    Examples
    --------
    >>> canonical_cnf_name(0), canonical_cnf_name(2)
    ('pairwise-transitive/1', 'pairwise-buffer-seqcounter/1')
    """
    return PLAIN_CNF if buffer == 0 else BUFFER_CNF


@dataclass(frozen=True)
class CanonicalCnf:
    """A canonical CNF with what is needed to read its models back.

    Attributes
    ----------
    name : str
        One of ``CNF_NAMES``.
    items : tuple of str
        The item list that fixes the numbering.
    buffer : int
        The k of the claim (0 for ``pairwise-transitive/1``).
    num_vars : int
        Largest variable number.
    clauses : tuple of tuple of int
        DIMACS clauses, in the defined order.
    """

    name: str
    items: tuple[ItemId, ...]
    buffer: int
    num_vars: int
    clauses: tuple[Clause, ...]

    def before(self, u: ItemId, v: ItemId) -> int:
        """The literal "u arrives before v".

        Examples
        --------
        >>> cnf = canonical_cnf(["a", "b"], [])
        >>> cnf.before("a", "b"), cnf.before("b", "a")
        (1, -1)
        """
        index = {x: i for i, x in enumerate(self.items)}
        for w in (u, v):
            if w not in index:
                raise InputError(f"unknown item {w!r}")
        return _before(len(self.items), index[u], index[v])

    def decode_order(self, model: Iterable[int]) -> tuple[ItemId, ...]:
        """The arrival order a model describes (its pair variables form a total order).

        Examples
        --------
        >>> cnf = canonical_cnf(["a", "b", "c"], [[("a", "b")]])
        >>> cnf.decode_order([-1, 2, 3])
        ('b', 'a', 'c')
        """
        n = len(self.items)
        true = {lit for lit in model if lit > 0}
        wins = [0] * n  # how many items each one precedes
        for i, j in combinations(range(n), 2):
            if pair_variable(n, i, j) in true:
                wins[i] += 1
            else:
                wins[j] += 1
        if sorted(wins) != list(range(n)):
            raise InputError("the model's pair variables do not form a total order")
        return tuple(sorted(self.items, key=lambda x: -wins[self.items.index(x)]))

    def to_dimacs(self) -> str:
        """The formula in DIMACS text, with the name as a comment.

        Examples
        --------
        >>> print(canonical_cnf(["a", "b"], [[("a", "b")]]).to_dimacs())
        c pairwise-transitive/1
        p cnf 1 1
        -1 0
        """
        lines = [f"c {self.name}", f"p cnf {self.num_vars} {len(self.clauses)}"]
        lines += [" ".join(map(str, c + (0,))) for c in self.clauses]
        return "\n".join(lines)


def _before(n: int, i: int, j: int) -> int:
    return pair_variable(n, i, j) if i < j else -pair_variable(n, j, i)


def normalise_cdgs(items: Sequence[ItemId], cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]]) -> list[CDG]:
    """Each CDG rebuilt over exactly ``items`` (validated; errors name the CDG).

    Examples
    --------
    >>> [g.edges for g in normalise_cdgs(["a", "b"], [[("b", "a")], []])]
    [(('b', 'a'),), ()]
    """
    items = tuple(items)
    if not items:
        raise InputError("the item list is empty")
    out = []
    for number, g in enumerate(cdgs):
        edges = g.edges if isinstance(g, CDG) else g
        try:
            out.append(CDG(items, edges))
        except InputError as exc:
            raise InputError(f"{exc} in CDG {number}") from None
    return out


def _transitivity(n: int) -> list[Clause]:
    out: list[Clause] = []
    for i, j, l in combinations(range(n), 3):
        bij, bjl, bil = pair_variable(n, i, j), pair_variable(n, j, l), pair_variable(n, i, l)
        out.append((-bij, -bjl, bil))
        out.append((bij, bjl, -bil))
    return out


def _sorted_edges(index: dict[ItemId, int], g: CDG) -> list[tuple[int, int]]:
    return sorted((index[u], index[v]) for u, v in g.edges)


def _ancestor_lists(n: int, edges: list[tuple[int, int]]) -> list[list[int]]:
    """Ancestors of each item position, in increasing position order."""
    parents: list[list[int]] = [[] for _ in range(n)]
    for u, v in edges:
        parents[v].append(u)
    memo: dict[int, set[int]] = {}

    def ancestors(v: int) -> set[int]:
        stack = [v]
        while stack:
            top = stack[-1]
            if top in memo:
                stack.pop()
                continue
            missing = [p for p in parents[top] if p not in memo]
            if missing:
                stack.extend(missing)
                continue
            acc: set[int] = set()
            for p in parents[top]:
                acc.add(p)
                acc |= memo[p]
            memo[top] = acc
            stack.pop()
        return memo[v]

    return [sorted(ancestors(v)) for v in range(n)]


def _buffer_clauses(n: int, edges: list[tuple[int, int]], k: int, next_var: int) -> tuple[list[Clause], int]:
    """One CDG's overflow clauses; returns them (the selector clause first) and the next free variable."""
    need = k + 1
    anc = _ancestor_lists(n, edges)
    non_roots = [v for v in range(n) if anc[v]]
    if len(non_roots) < need:
        return [()], next_var
    selector_clause: list[int] = []
    body: list[Clause] = []
    r = len(non_roots)
    for x in non_roots:
        s = next_var
        w = {v: next_var + 1 + t for t, v in enumerate(non_roots)}
        next_var += 1 + r
        counter: dict[tuple[int, int], int] = {}
        for j in range(1, r + 1):
            for c in range(1, min(j, need) + 1):
                counter[(j, c)] = next_var
                next_var += 1
        selector_clause.append(s)
        for v in non_roots:
            if v != x:
                body.append((-w[v], _before(n, v, x)))
            body.append((-w[v], *(_before(n, x, a) for a in anc[v] if a != x)))
        for j in range(1, r + 1):
            wj = w[non_roots[j - 1]]
            for c in range(1, min(j, need) + 1):
                cur = counter[(j, c)]
                keep = (counter[(j - 1, c)],) if c <= j - 1 else ()
                body.append((-cur, *keep, wj))
                if c >= 2:
                    body.append((-cur, *keep, counter[(j - 1, c - 1)]))
        body.append((-s, counter[(r, need)]))
    return [tuple(selector_clause), *body], next_var


def canonical_cnf(
    items: Sequence[ItemId], cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]], buffer: int = 0
) -> CanonicalCnf:
    """The canonical CNF of the claim "these CDGs cover every arrival order" (module docstring).

    Parameters
    ----------
    items : sequence of str
        The item ids; their order fixes the variable numbering.
    cdgs : iterable of CDG or edge lists
        One per plan; edge ``(u, v)`` means u before v.
    buffer : int
        The k of a k-item buffer (0: plain coverage).

    Returns
    -------
    CanonicalCnf
        Unsatisfiable iff every order is (buffer-)compatible with some CDG.

    Examples
    --------
    >>> cnf = canonical_cnf(["a", "b", "c"], [[("a", "b"), ("a", "c")]], buffer=1)
    >>> cnf.name, cnf.clauses[2]  # the buffer overflows when b or c arrives
    ('pairwise-buffer-seqcounter/1', (4, 10))
    """
    items = tuple(items)
    graphs = normalise_cdgs(items, cdgs)
    if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
        raise InputError(f"the buffer must be a non-negative integer, got {buffer!r}")
    n = len(items)
    index = {v: i for i, v in enumerate(items)}
    clauses = _transitivity(n)
    num_vars = n * (n - 1) // 2
    if buffer == 0:
        for g in graphs:
            clauses.append(tuple(-_before(n, u, v) for u, v in _sorted_edges(index, g)))
        return CanonicalCnf(PLAIN_CNF, items, 0, num_vars, tuple(clauses))
    next_var = num_vars + 1
    for g in graphs:
        extra, next_var = _buffer_clauses(n, _sorted_edges(index, g), buffer, next_var)
        clauses.extend(extra)
    return CanonicalCnf(BUFFER_CNF, items, buffer, next_var - 1, tuple(clauses))


def canonical_cnf_named(
    name: str,
    items: Sequence[ItemId],
    cdgs: Iterable[CDG | Iterable[Sequence[ItemId]]],
    buffer: int = 0,
) -> CanonicalCnf:
    """The canonical CNF a proof names, refusing a name that does not fit the claim.

    Raises
    ------
    InputError
        On an unknown name, or a name for another kind of claim (plain vs buffered).

    Examples
    --------
    >>> canonical_cnf_named("pairwise-transitive/1", ["a"], []).clauses
    ()
    >>> canonical_cnf_named("pairwise-transitive/1", ["a"], [], buffer=1)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    anyorder.errors.InputError: CNF 'pairwise-transitive/1' does not fit a claim with a 1-item buffer ...
    """
    if name not in CNF_NAMES:
        raise InputError(f"unknown canonical CNF {name!r} (known: {', '.join(CNF_NAMES)})")
    expected = canonical_cnf_name(buffer)
    if name != expected:
        claim = "without a buffer" if buffer == 0 else f"with a {buffer}-item buffer"
        raise InputError(f"CNF {name!r} does not fit a claim {claim} (expected {expected!r})")
    return canonical_cnf(items, cdgs, buffer)
