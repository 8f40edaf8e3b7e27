"""3-SAT and DEPSET-COMPAT, both ways (the proof of Theorem 2).

A formula on variables ``x1..xn`` becomes an instance on the 2n items
``x1..xn, not_x1..not_xn`` with one CDG per clause (tautological clauses are
dropped).  A positive literal ``x_k`` gives the edge ``(not_xk, xk)``: it is
violated exactly when ``xk`` arrives before ``not_xk``, read as *x_k is true*.
A negative literal ``-x_k`` gives ``(xk, not_xk)``, violated when ``not_xk``
comes first.  So an arrival order compatible with no CDG is an assignment that
makes every clause true: the instance is *not covered* iff the formula is
satisfiable.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pysat.formula import CNF

from anyorder.errors import InputError
from anyorder.limits import MAX_DIMACS_CLAUSES, MAX_DIMACS_PRODUCT, MAX_DIMACS_VARIABLES
from anyorder.model import CDG, Counterexample, CoverageInstance
from anyorder.orders import counterexample_from_order


class ClauseWidthError(InputError):
    """A clause whose width differs from the one required (``--width 0`` accepts any)."""


@dataclass(frozen=True)
class ThreeSat:
    """A CNF formula with DIMACS literals (``k`` is x_k, ``-k`` its negation).

    The name follows the reduction; clauses of any width are allowed here (the
    width is checked by :func:`read_dimacs`).

    Examples
    --------
    >>> f = ThreeSat(3, ((1, -2, 3), (-1, 2, -3)))
    >>> f.satisfied_by({1: True, 2: True, 3: False})
    True
    """

    num_vars: int
    clauses: tuple[tuple[int, ...], ...]

    def __post_init__(self) -> None:
        if isinstance(self.num_vars, bool) or not isinstance(self.num_vars, int) or self.num_vars < 0:
            raise InputError(f"the number of variables must be a non-negative integer, got {self.num_vars!r}")
        clauses = tuple(tuple(c) for c in self.clauses)
        for i, clause in enumerate(clauses):
            for lit in clause:
                if isinstance(lit, bool) or not isinstance(lit, int) or lit == 0 or abs(lit) > self.num_vars:
                    raise InputError(f"clause {i} has literal {lit!r} outside 1..{self.num_vars} and their negations")
        object.__setattr__(self, "clauses", clauses)

    def satisfied_by(self, assignment: Mapping[int, bool]) -> bool:
        """True iff every clause has a literal made true by ``assignment`` (variable -> bool)."""
        return all(any(assignment[abs(lit)] == (lit > 0) for lit in clause) for clause in self.clauses)


def _is_tautology(clause: tuple[int, ...]) -> bool:
    lits = set(clause)
    return any(-lit in lits for lit in lits)


_DIMACS_START = re.compile(r"^\s*(c|p|%|-?\d)")


def read_dimacs(text_or_path: str | Path, width: int | None = 3) -> ThreeSat:
    """Parse DIMACS CNF text or a ``.cnf`` file, strictly.

    Reading stays here rather than in ``pysat.formula.CNF``, which accepts a
    missing header, literals beyond the declared variables and a wrong clause
    count without a word; this reader names the line of each such fault.
    :func:`to_cnf` gives the result as PySAT's ``CNF``.

    Parameters
    ----------
    text_or_path : str or Path
        A :class:`~pathlib.Path`, a one-line string naming a file, or the DIMACS text itself.
    width : int or None
        Every clause must have exactly this many literals; ``None`` or 0 accepts any width.

    Raises
    ------
    InputError
        With a one-line message naming the line: a missing or bad ``p cnf``
        header, a token that is not an integer, a literal out of range, a clause
        of another width, an unterminated last clause, or a clause count that
        differs from the header.

    Examples
    --------
    >>> read_dimacs("p cnf 3 2\\n1 -2 3 0\\n-1 2 -3 0\\n").clauses
    ((1, -2, 3), (-1, 2, -3))
    >>> read_dimacs("p cnf 4 1\\n1 2 3 4 0\\n")
    Traceback (most recent call last):
    ...
    anyorder.encodings.threesat.ClauseWidthError: line 2: clause has 4 literals, expected 3
    """
    if width is not None and (isinstance(width, bool) or not isinstance(width, int) or width < 0):
        raise InputError(f"the clause width must be a non-negative integer, got {width!r}")
    if isinstance(text_or_path, Path) or ("\n" not in text_or_path and not _DIMACS_START.match(text_or_path)):
        from anyorder.limits import MAX_DIMACS_BYTES, read_capped

        path = Path(text_or_path)
        try:
            text = read_capped(path, "formula file", MAX_DIMACS_BYTES).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(f"cannot read formula file {str(path)!r}: {exc.__class__.__name__}") from None
    else:
        text = text_or_path
    return _parse_dimacs(text, width or None)


def _parse_dimacs(text: str, width: int | None) -> ThreeSat:
    num_vars = num_clauses = None
    clauses: list[tuple[int, ...]] = []
    current: list[int] = []
    start_line = 0
    header_line = 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("c"):
            continue
        if line.startswith("%"):
            break  # SATLIB's end marker
        if line.startswith("p"):
            if num_vars is not None:
                raise InputError(f"line {lineno}: a second 'p cnf' header")
            fields = line.split()
            if len(fields) != 4 or fields[1] != "cnf" or not all(f.isdigit() for f in fields[2:]):
                raise InputError(f"line {lineno}: bad header {line!r}, expected 'p cnf VARIABLES CLAUSES'")
            num_vars, num_clauses = int(fields[2]), int(fields[3])
            if (num_vars > MAX_DIMACS_VARIABLES or num_clauses > MAX_DIMACS_CLAUSES
                    or num_vars * num_clauses > MAX_DIMACS_PRODUCT):
                raise InputError(f"line {lineno}: {num_vars} variables and {num_clauses} clauses, past the limits "
                                 f"of {MAX_DIMACS_VARIABLES} variables, {MAX_DIMACS_CLAUSES} clauses and "
                                 f"{MAX_DIMACS_PRODUCT} for their product")
            header_line = lineno
            continue
        if num_vars is None:
            raise InputError(f"line {lineno}: clause before the 'p cnf' header")
        for token in line.split():
            try:
                lit = int(token)
            except ValueError:
                raise InputError(f"line {lineno}: {token!r} is not an integer literal") from None
            if lit == 0:
                if width is not None and len(current) != width:
                    raise ClauseWidthError(
                        f"line {start_line or lineno}: clause has {len(current)} literals, expected {width}")
                clauses.append(tuple(current))
                current = []
                start_line = 0
                continue
            if abs(lit) > num_vars:
                raise InputError(f"line {lineno}: literal {lit} is out of range for {num_vars} variables")
            if not current:
                start_line = lineno
            current.append(lit)
    if num_vars is None:
        raise InputError("no 'p cnf VARIABLES CLAUSES' header")
    if current:
        raise InputError(f"line {start_line}: the last clause is not terminated by 0")
    if len(clauses) != num_clauses:
        raise InputError(
            f"line {header_line}: the header declares {num_clauses} clauses but the formula has {len(clauses)}"
        )
    return ThreeSat(num_vars, tuple(clauses))


def dimacs_text(clauses: Sequence[Sequence[int]], num_vars: int, comments: Sequence[str] = ()) -> str:
    """A DIMACS CNF, with ``c`` comment lines first, written by PySAT's ``CNF.to_dimacs``.

    Examples
    --------
    >>> print(dimacs_text([[1, -2]], 2, ["var 1 x"]), end="")
    c var 1 x
    p cnf 2 1
    1 -2 0
    """
    cnf = CNF(from_clauses=[list(c) for c in clauses])
    cnf.comments = [f"c {c}" for c in comments]
    cnf.nv = max(cnf.nv, num_vars)
    return cnf.to_dimacs() + "\n"


def to_cnf(formula: ThreeSat) -> CNF:
    """The formula as PySAT's own :class:`pysat.formula.CNF` (variables declared even when unused).

    Examples
    --------
    >>> to_cnf(ThreeSat(4, ((1, -2),))).nv
    4
    """
    cnf = CNF(from_clauses=[list(c) for c in formula.clauses])
    cnf.nv = max(cnf.nv, formula.num_vars)
    return cnf


def from_cnf(cnf: CNF) -> ThreeSat:
    """A :class:`ThreeSat` from PySAT's :class:`~pysat.formula.CNF`.

    Examples
    --------
    >>> from_cnf(CNF(from_clauses=[[1, -2], [2]])).clauses
    ((1, -2), (2,))
    """
    return ThreeSat(int(cnf.nv), tuple(tuple(int(lit) for lit in c) for c in cnf.clauses))


def to_dimacs(formula: ThreeSat) -> str:
    """DIMACS CNF text of a formula (inverse of :func:`read_dimacs`), written by PySAT's ``CNF.to_dimacs``.

    Examples
    --------
    >>> print(to_dimacs(ThreeSat(3, ((1, -2, 3),))), end="")
    p cnf 3 1
    1 -2 3 0
    """
    return dimacs_text(formula.clauses, formula.num_vars)


def assignment_dimacs(assignment: Mapping[int, bool]) -> str:
    """A satisfying assignment in the SAT competition's ``v`` line format.

    Examples
    --------
    >>> assignment_dimacs({1: True, 2: False})
    'v 1 -2 0'
    """
    return "v " + " ".join(str(k if assignment[k] else -k) for k in sorted(assignment)) + " 0"


def literal_items(num_vars: int) -> tuple[str, ...]:
    """The items of the reduction: ``x1..xn`` then ``not_x1..not_xn``.

    Examples
    --------
    >>> literal_items(2)
    ('x1', 'x2', 'not_x1', 'not_x2')
    """
    return tuple(f"x{k}" for k in range(1, num_vars + 1)) + tuple(f"not_x{k}" for k in range(1, num_vars + 1))


def clause_edges(clause: tuple[int, ...]) -> list[tuple[str, str]]:
    """The CDG edges of one clause: ``(not_xk, xk)`` for ``x_k``, ``(xk, not_xk)`` for ``-x_k``.

    Examples
    --------
    >>> clause_edges((1, -2))
    [('not_x1', 'x1'), ('x2', 'not_x2')]
    """
    return [(f"not_x{lit}", f"x{lit}") if lit > 0 else (f"x{-lit}", f"not_x{-lit}") for lit in clause]


def reduce_to_depset(formula: ThreeSat) -> tuple[CoverageInstance, Callable[[Counterexample], dict[int, bool]]]:
    """The DEPSET-COMPAT instance of a formula, and a decoder of its counterexamples.

    Returns
    -------
    instance : CoverageInstance
        2n items, one CDG per non-tautological clause (in clause order).  It is
        not covered iff the formula is satisfiable.
    decoder : callable
        Maps a counterexample of the instance to a satisfying assignment
        ``{k: bool}``: x_k is true iff ``xk`` arrives before ``not_xk``.

    Raises
    ------
    InputError
        If the formula has no variables (an instance needs at least one item).

    Examples
    --------
    >>> from anyorder.certify.coverage import verify_instance
    >>> f = ThreeSat(2, ((1, 2), (-1, 2), (1, -2)))
    >>> inst, decode = reduce_to_depset(f)
    >>> result = verify_instance(inst, "recursive")
    >>> result.covered, decode(result.counterexample)
    (False, {1: True, 2: True})
    """
    if formula.num_vars == 0:
        raise InputError("the formula has no variables")
    items = literal_items(formula.num_vars)
    cdgs = [CDG(items, clause_edges(c)) for c in formula.clauses if not _is_tautology(c)]
    inst = CoverageInstance(items, tuple(cdgs))
    n = formula.num_vars

    def decode(cx: Counterexample) -> dict[int, bool]:
        pos = {v: i for i, v in enumerate(cx.order)}
        missing = [v for v in items if v not in pos]
        if missing:
            raise InputError(f"the counterexample's order misses item {missing[0]!r}")
        return {k: pos[f"x{k}"] < pos[f"not_x{k}"] for k in range(1, n + 1)}

    return inst, decode


def assignment_to_counterexample(formula: ThreeSat, assignment: Mapping[int, bool]) -> Counterexample:
    """The counterexample of a satisfying assignment (the converse direction of Theorem 2).

    The order lists, for k = 1..n, ``xk`` if x_k is true else ``not_xk``, then
    the other literal of each variable in the same variable order.

    Raises
    ------
    InputError
        If a variable is unassigned or the assignment falsifies a clause.

    Examples
    --------
    >>> f = ThreeSat(3, ((1, -2, 3),))
    >>> cx = assignment_to_counterexample(f, {1: False, 2: False, 3: False})
    >>> cx.order, cx.prefix, cx.precedences
    (('not_x1', 'not_x2', 'not_x3', 'x1', 'x2', 'x3'), ('not_x1', 'not_x2'), (('not_x2', 'x2'),))
    """
    n = formula.num_vars
    missing = [k for k in range(1, n + 1) if k not in assignment]
    if missing:
        raise InputError(f"the assignment leaves variable {missing[0]} unset")
    for i, clause in enumerate(formula.clauses):
        if not any(bool(assignment[abs(lit)]) == (lit > 0) for lit in clause):
            raise InputError(f"the assignment falsifies clause {i} {list(clause)}")
    inst, _ = reduce_to_depset(formula)
    first = [f"x{k}" if assignment[k] else f"not_x{k}" for k in range(1, n + 1)]
    second = [f"not_x{k}" if assignment[k] else f"x{k}" for k in range(1, n + 1)]
    return counterexample_from_order(inst.items, inst.cdgs, first + second)
