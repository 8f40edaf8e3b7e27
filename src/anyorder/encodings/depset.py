"""DEPSET-COMPAT as a CNF formula (PySAT) or a CP-SAT model, and back.

The CDGs fail to cover the items iff some linear order of the items reverses at
least one edge of every CDG.  The encoding searches for that order:

* one **order variable** ``("before", a, b)`` per pair of items that needs one
  (``a`` listed before ``b`` in the instance; the variable true means *a comes
  before b*, false means *b before a*);
* one **CDG clause** per distinct CDG: some edge ``(u, v)`` is reversed, that is
  ``v`` before ``u``;
* **transitivity** clauses that make the chosen orientation acyclic.

Which pairs get a variable and which triples get transitivity is the
``encoding``:

``"chordal"`` (default)
    Pairs of the *support graph* (items that share an edge of some CDG), plus
    the fill edges of a chordal completion found by min-degree elimination,
    and transitivity on the completion's triangles only (Bryant and Velev's
    sparse transitivity: an orientation of a chordal graph is acyclic iff each
    of its triangles is).  A matching support graph needs no triangle; a
    complete one needs them all.
``"full"``
    Every pair and every triple of items.
``"lazy"``
    Support pairs only, no transitivity; the caller cuts cycles of each model
    with :meth:`DepsetDecoder.cycle_cuts` and solves again.

The ``objective`` adds what a minimal counterexample needs: ``"pairs"`` gives
each reversed edge ``(u, v)`` a selector ``("pick", v, u)`` (the must-precede
pair ``v`` before ``u``) and counts the selected pairs; ``"prefix"`` also gives
each item a ``("head", v)`` flag, true when some selected pair starts at it,
and counts heads.  The fewest heads equals the shortest killing prefix.

Examples
--------
>>> from anyorder.model import CDG
>>> items = ("a", "b", "c")
>>> cdgs = (CDG(items, [("a", "b")]), CDG(items, [("b", "c")]))
>>> cnf, dec = encode_depset(items, cdgs)
>>> dec.pool.obj(1), len(cnf.clauses)
(('before', 'a', 'b'), 2)
>>> from pysat.solvers import Solver
>>> with Solver(name="cadical195", bootstrap_with=cnf.clauses) as s:
...     s.solve(), dec.counterexample(s.get_model()).precedences
(True, (('b', 'a'), ('c', 'b')))
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import TYPE_CHECKING, Any

from pysat.formula import CNF, IDPool

from anyorder.errors import InputError
from anyorder.graphs import shortest_cycle, topological_order
from anyorder.model import CDG, Counterexample, Edge, ItemId
from anyorder.orders import shortest_dead_prefix

if TYPE_CHECKING:
    from ortools.sat.python import cp_model

ENCODINGS = ("chordal", "full", "lazy")
OBJECTIVES = ("none", "pairs", "prefix")

IndexPair = tuple[int, int]


@dataclass(frozen=True)
class ChordalCompletion:
    """A chordal supergraph of an undirected graph on vertices ``0 .. n-1``.

    Attributes
    ----------
    elimination : tuple of int
        The perfect elimination order found (min-degree, ties by index).
    fill : tuple of (int, int)
        Edges added to make the graph chordal, ``(i, j)`` with ``i < j``.
    triangles : tuple of (int, int, int)
        Every triangle of the completed graph, each sorted, each once.
    """

    elimination: tuple[int, ...]
    fill: tuple[IndexPair, ...]
    triangles: tuple[tuple[int, int, int], ...]


def chordal_completion(n: int, pairs: Sequence[IndexPair]) -> ChordalCompletion:
    """Complete a graph to a chordal one by min-degree elimination.

    Eliminating a vertex joins its remaining neighbours into a clique; the
    triangles of the result are exactly the triangles formed by each vertex
    and two of its neighbours at the time it is eliminated.

    Parameters
    ----------
    n : int
        Number of vertices.
    pairs : sequence of (int, int)
        Undirected edges, ``i != j``.

    Examples
    --------
    >>> c = chordal_completion(4, [(0, 1), (1, 2), (2, 3), (0, 3)])  # a 4-cycle
    >>> len(c.fill), len(c.triangles)
    (1, 2)
    >>> chordal_completion(4, [(0, 1), (2, 3)]).triangles  # a matching
    ()
    """
    adj: list[set[int]] = [set() for _ in range(n)]
    for i, j in pairs:
        adj[i].add(j)
        adj[j].add(i)
    heap = [(len(adj[v]), v) for v in range(n)]
    heapq.heapify(heap)
    done = [False] * n
    elimination: list[int] = []
    fill: list[IndexPair] = []
    triangles: list[tuple[int, int, int]] = []
    while heap:
        degree, v = heapq.heappop(heap)
        if done[v] or degree != len(adj[v]):
            continue
        done[v] = True
        elimination.append(v)
        neighbours = sorted(adj[v])
        for a, b in combinations(neighbours, 2):
            if b not in adj[a]:
                adj[a].add(b)
                adj[b].add(a)
                fill.append((a, b))
            triangles.append(tuple(sorted((v, a, b))))  # type: ignore[arg-type]
        for a in neighbours:
            adj[a].discard(v)
            heapq.heappush(heap, (len(adj[a]), a))
        adj[v].clear()
    return ChordalCompletion(tuple(elimination), tuple(fill), tuple(triangles))


def support_pairs(items: Sequence[ItemId], cdgs: Sequence[CDG]) -> list[IndexPair]:
    """Index pairs ``(i, j)``, ``i < j``, of items joined by an edge of some CDG.

    Examples
    --------
    >>> items = ("a", "b", "c")
    >>> support_pairs(items, [CDG(items, [("c", "a")]), CDG(items, [("a", "c"), ("b", "c")])])
    [(0, 2), (1, 2)]
    """
    index = {v: i for i, v in enumerate(items)}
    out: set[IndexPair] = set()
    for g in cdgs:
        for u, v in g.edges:
            i, j = index[u], index[v]
            out.add((i, j) if i < j else (j, i))
    return sorted(out)


@dataclass
class DepsetDecoder:
    """Maps a model of :func:`encode_depset`'s formula back to items.

    A *model* is a list of signed variable ids as PySAT returns it (``model[k]``
    is ``k + 1`` or ``-(k + 1)``); variables beyond its end count as false.

    Attributes
    ----------
    items, cdgs
        The instance.
    pool : IDPool
        Variable ids <-> domain tuples (``("before", a, b)``, ``("pick", v, u)``,
        ``("head", v)``).
    encoding, objective : str
        How the formula was built.
    pairs : tuple of (int, int)
        Index pairs that carry an order variable.
    soft : tuple of int
        Literals whose number of true ones the objective minimises (empty for
        ``objective="none"``).
    sizes : dict
        ``support_pairs``, ``fill_edges``, ``triangles``, ``variables``, ``clauses``.
    """

    items: tuple[ItemId, ...]
    cdgs: tuple[CDG, ...]
    pool: IDPool
    encoding: str
    objective: str
    pairs: tuple[IndexPair, ...]
    soft: tuple[int, ...] = ()
    sizes: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._index = {v: i for i, v in enumerate(self.items)}
        # "a before b" for both orders of every pair with a variable: one lookup per literal
        self._literal: dict[Edge, int] = {}
        for i, j in self.pairs:
            a, b = self.items[i], self.items[j]
            var = self.pool.id(("before", a, b))
            self._literal[a, b] = var
            self._literal[b, a] = -var

    def before(self, a: ItemId, b: ItemId) -> int:
        """The literal "a comes before b" (the pair must carry a variable)."""
        literal = self._literal.get((a, b))
        if literal is not None:
            return literal
        if self._index[a] < self._index[b]:
            return self.pool.id(("before", a, b))
        return -self.pool.id(("before", b, a))

    def reversed_literal(self, edge: Edge) -> int:
        """The literal true when CDG edge ``(u, v)`` is violated (v before u)."""
        u, v = edge
        return self.before(v, u)

    @staticmethod
    def is_true(model: Sequence[int], literal: int) -> bool:
        """Whether ``literal`` holds in ``model``."""
        k = abs(literal) - 1
        value = model[k] > 0 if k < len(model) else False
        return value if literal > 0 else not value

    def orientation(self, model: Sequence[int]) -> list[Edge]:
        """Every pair with an order variable, as ``(before, after)`` in ``model``."""
        out = []
        items, literal, size = self.items, self._literal, len(model)
        for i, j in self.pairs:
            a, b = items[i], items[j]
            k = literal[a, b] - 1
            out.append((a, b) if k < size and model[k] > 0 else (b, a))
        return out

    def order(self, model: Sequence[int]) -> tuple[ItemId, ...]:
        """A full order extending the model's orientation (raises CycleError if cyclic)."""
        return tuple(topological_order(self.items, self.orientation(model)))

    def cycle_cuts(self, model: Sequence[int], limit: int = 64) -> list[list[int]]:
        """Clauses forbidding directed cycles of the model's orientation (lazy encoding).

        Each clause says "some edge of this cycle points the other way".  Up to
        ``limit`` cycles are cut, removing one edge of each before looking again.
        An empty list means the orientation is acyclic.
        """
        succ: dict[ItemId, set[ItemId]] = {v: set() for v in self.items}
        for a, b in self.orientation(model):
            succ[a].add(b)
        cuts: list[list[int]] = []
        while len(cuts) < limit:
            cycle = shortest_cycle(self.items, succ)
            if cycle is None:
                break
            cuts.append([-self.before(a, b) for a, b in zip(cycle, cycle[1:] + cycle[:1])])
            succ[cycle[0]].discard(cycle[1])
        return cuts

    def precedences(self, model: Sequence[int]) -> tuple[Edge, ...]:
        """The must-precede set R the model chose: one reversed edge per CDG.

        The candidates of a CDG are its reversed edges (``objective="none"``)
        or its selected pairs (with an objective).  CDGs with fewest candidates
        go first; each reuses a pair already taken (``"prefix"``: a pair whose
        head is already taken) when it can, otherwise takes the candidate
        shared by the most CDGs.  So R only uses selected pairs, and with an
        objective it costs at most the model's count of true soft literals.
        """
        if self.objective == "none":
            # "v before u" holds iff its literal is in the model (variables past its end are false)
            true = set(model) | {-k for k in range(len(model) + 1, self.pool.top + 1)}
            literal = self._literal

            def candidate(u: ItemId, v: ItemId) -> bool:
                return literal[v, u] in true
        else:
            def candidate(u: ItemId, v: ItemId) -> bool:
                return self.is_true(model, self.pool.id(("pick", v, u)))

        def key(pair: Edge) -> object:
            return pair[0] if self.objective == "prefix" else pair

        per_cdg = [[(v, u) for u, v in g.edges if candidate(u, v)] for g in self.cdgs]
        popularity: dict[object, int] = {}
        for pairs in per_cdg:
            for k in {key(p) for p in pairs}:
                popularity[k] = popularity.get(k, 0) + 1
        taken: set[object] = set()
        chosen: dict[Edge, None] = {}
        for pairs in sorted(per_cdg, key=len):
            hit = next((p for p in pairs if key(p) in taken), None)
            if hit is None:
                hit = max(pairs, key=lambda p: popularity[key(p)])
                taken.add(key(hit))
            chosen[hit] = None
        return tuple(chosen)

    def cost(self, model: Sequence[int]) -> int:
        """The objective value of the R read off ``model``: pairs, or distinct heads."""
        precedences = self.precedences(model)
        if self.objective == "prefix":
            return len({a for a, _ in precedences})
        return len(precedences)

    def counterexample(self, model: Sequence[int]) -> Counterexample:
        """The witness of a model: its R, a full order extending it, the shortest killing prefix.

        With ``objective="prefix"`` the order starts with the heads of R, in an
        order that extends the model's orientation, so the prefix is exactly
        those heads.
        """
        if not self.cdgs:
            return Counterexample(tuple(self.items), (), ())
        precedences = self.precedences(model)
        order = self.order(model)
        if self.objective == "prefix":
            heads = {a for a, _ in precedences}
            order = tuple(v for v in order if v in heads) + tuple(v for v in order if v not in heads)
        return Counterexample(order, shortest_dead_prefix(self.cdgs, order), precedences)


def encode_depset(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    encoding: str = "chordal",
    objective: str = "none",
) -> tuple[CNF, DepsetDecoder]:
    """The CNF whose models are the uncovered orders (and, with an objective, their R).

    Parameters
    ----------
    items : sequence of str
        The item ids.
    cdgs : sequence of CDG
        The dependency graphs, each over ``items``.
    encoding : {"chordal", "full", "lazy"}
        Which pairs and triples carry variables and transitivity (module docstring).
    objective : {"none", "pairs", "prefix"}
        Add selectors to count must-precede pairs or their heads.

    Returns
    -------
    (CNF, DepsetDecoder)
        Unsatisfiable iff the CDGs cover the items (for ``"lazy"``, once every
        cycle is cut).  An empty CDG list gives an empty, satisfiable CNF; a CDG
        without edges gives the empty clause.

    Examples
    --------
    >>> from anyorder.model import CDG
    >>> items = ("a", "b")
    >>> cnf, dec = encode_depset(items, [CDG(items, [("a", "b")]), CDG(items, [("b", "a")])])
    >>> cnf.clauses
    [[-1], [1]]
    """
    if encoding not in ENCODINGS:
        raise InputError(f"unknown encoding {encoding!r} (choose from {', '.join(ENCODINGS)})")
    if objective not in OBJECTIVES:
        raise InputError(f"unknown objective {objective!r} (choose from {', '.join(OBJECTIVES)})")
    items = tuple(items)
    cdgs = tuple(cdgs)
    n = len(items)
    support = support_pairs(items, cdgs)
    fill: tuple[IndexPair, ...] = ()
    if encoding == "chordal":
        completion = chordal_completion(n, support)
        fill = completion.fill
        pairs = tuple(sorted(set(support) | set(fill)))
        triangles: Sequence[tuple[int, int, int]] = completion.triangles
    elif encoding == "full":
        pairs = tuple(combinations(range(n), 2))
        triangles = tuple(combinations(range(n), 3))
    else:
        pairs = tuple(support)
        triangles = ()
    pool = IDPool()
    var = {}
    for i, j in pairs:
        var[i, j] = pool.id(("before", items[i], items[j]))
    clauses: list[list[int]] = []
    for a, b, c in triangles:
        ab, bc, ac = var[a, b], var[b, c], var[a, c]
        clauses.append([-ab, -bc, ac])
        clauses.append([ab, bc, -ac])
    decoder = DepsetDecoder(items, cdgs, pool, encoding, objective, pairs)
    first: dict[tuple[Edge, ...], tuple[Edge, ...]] = {}
    for g in cdgs:
        first.setdefault(g.edges, g.listed)  # equal CDGs give one clause, at the first one's place and edge order
    distinct = list(first.values())
    soft: list[int] = []
    if objective == "none":
        literal = decoder._literal  # every CDG edge's pair carries a variable
        for edges in distinct:
            clauses.append([literal[v, u] for u, v in edges])
    else:
        picks: dict[Edge, int] = {}
        heads: dict[ItemId, int] = {}
        for edges in distinct:
            clause = []
            for u, v in edges:
                if (v, u) not in picks:
                    pick = pool.id(("pick", v, u))
                    picks[v, u] = pick
                    clauses.append([-pick, decoder.before(v, u)])
                    if objective == "prefix":
                        if v not in heads:
                            heads[v] = pool.id(("head", v))
                        clauses.append([-pick, heads[v]])
                clause.append(picks[v, u])
            clauses.append(clause)
        soft = list(picks.values()) if objective == "pairs" else list(heads.values())
    decoder.soft = tuple(soft)
    decoder.sizes = {
        "items": n,
        "support_pairs": len(support),
        "fill_edges": len(fill),
        "triangles": len(triangles),
        "variables": pool.top,
        "clauses": len(clauses),
    }
    return CNF(from_clauses=clauses, by_ref=True), decoder


@dataclass
class CpsatFormula:
    """A CP-SAT model of a CNF, one Boolean per PySAT variable.

    Attributes
    ----------
    model : cp_model.CpModel
        Clauses as ``AddBoolOr``; with soft literals, ``Minimize`` their sum.
    variables : list of cp_model.IntVar
        ``variables[k]`` stands for PySAT variable ``k + 1``.
    """

    model: cp_model.CpModel
    variables: list[Any]

    @classmethod
    def from_clauses(cls, clauses: Sequence[Sequence[int]], pool: IDPool, soft: Sequence[int] = ()) -> CpsatFormula:
        """The CP-SAT model of ``clauses`` over ``pool``'s variables; minimising the true ``soft`` literals, if any.

        Examples
        --------
        >>> from ortools.sat.python import cp_model
        >>> pool = IDPool()
        >>> a, b = pool.id("a"), pool.id("b")
        >>> formula = CpsatFormula.from_clauses([[a, b], [-a, b]], pool, soft=[b])
        >>> solver = cp_model.CpSolver()
        >>> solver.Solve(formula.model) == cp_model.OPTIMAL, formula.signed_model(solver)[1]
        (True, 2)
        """
        from ortools.sat.python import cp_model

        model = cp_model.CpModel()
        variables = [model.NewBoolVar(str(pool.obj(k + 1))) for k in range(pool.top)]

        def lit(x: int) -> Any:
            return variables[x - 1] if x > 0 else variables[-x - 1].Not()

        for clause in clauses:
            model.AddBoolOr([lit(x) for x in clause])
        if soft:
            model.Minimize(sum(lit(x) for x in soft))
        return cls(model, variables)

    def signed_model(self, solver: cp_model.CpSolver) -> list[int]:
        """The solver's assignment in PySAT form (a list of signed ids)."""
        return [k + 1 if solver.BooleanValue(x) else -(k + 1) for k, x in enumerate(self.variables)]


def encode_depset_cpsat(
    items: Sequence[ItemId],
    cdgs: Sequence[CDG],
    *,
    encoding: str = "chordal",
    objective: str = "none",
) -> tuple[CpsatFormula, DepsetDecoder]:
    """:func:`encode_depset` as a CP-SAT model; the objective becomes ``Minimize``.

    ``encoding="lazy"`` is refused: CP-SAT has no cut loop here.

    Examples
    --------
    >>> from ortools.sat.python import cp_model
    >>> from anyorder.model import CDG
    >>> items = ("a", "b", "c")
    >>> formula, dec = encode_depset_cpsat(items, [CDG(items, [("a", "b")])], objective="prefix")
    >>> solver = cp_model.CpSolver()
    >>> solver.Solve(formula.model) == cp_model.OPTIMAL
    True
    >>> dec.counterexample(formula.signed_model(solver)).prefix
    ('b',)
    """
    if encoding == "lazy":
        raise InputError("the lazy encoding needs a SAT solver loop; use 'chordal' or 'full' with CP-SAT")
    cnf, decoder = encode_depset(items, cdgs, encoding=encoding, objective=objective)
    return CpsatFormula.from_clauses(cnf.clauses, decoder.pool, decoder.soft), decoder
