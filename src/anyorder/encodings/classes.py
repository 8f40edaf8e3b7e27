"""The outer formulas of the solver-backed class route: class strings as models.

An outer model proposes one class string, i.e. one multiset permutation of the
items' classes: Boolean ``("cls", j, c)`` says position j holds class c, with
exactly one class per position and exactly ``count(c)`` positions per class.
The caller checks the proposal against every plan and, when some plan covers
every string that starts with ``s[:t]``, blocks that whole prefix with the
clause ``OR_{j < t} not cls(j, s[j])`` (:func:`block_prefix_clause`).  Only
covered strings are ever blocked, so the loop is exact: the formula becomes
unsatisfiable iff every class string is covered.

Two translations of the same question, a CNF (:func:`class_string_cnf`) and a
CP-SAT model (:func:`class_string_cpsat`); the loop that solves them is
:mod:`anyorder.certify.class_strings`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pysat.card import CardEnc, EncType
from pysat.formula import CNF, IDPool


def class_string_cnf(counts: Sequence[int]) -> tuple[CNF, IDPool]:
    """The CNF whose models are the strings with ``counts[c]`` letters of class c.

    Examples
    --------
    >>> cnf, pool = class_string_cnf([2, 1])
    >>> from pysat.solvers import Solver
    >>> with Solver(name="g4", bootstrap_with=cnf.clauses) as s:
    ...     sum(1 for _ in s.enum_models())
    3
    """
    n = sum(counts)
    pool = IDPool()
    cnf = CNF()
    for j in range(n):
        lits = [pool.id(("cls", j, c)) for c in range(len(counts))]
        cnf.extend(CardEnc.equals(lits, 1, vpool=pool, encoding=EncType.seqcounter).clauses)
    for c, count in enumerate(counts):
        lits = [pool.id(("cls", j, c)) for j in range(n)]
        cnf.extend(CardEnc.equals(lits, count, vpool=pool, encoding=EncType.seqcounter).clauses)
    return cnf, pool


def decode_class_string(true: set[int], pool: IDPool, counts: Sequence[int]) -> tuple[int, ...]:
    """The class string of a model of :func:`class_string_cnf`, given its true variables.

    Examples
    --------
    >>> cnf, pool = class_string_cnf([1, 1])
    >>> decode_class_string({pool.id(("cls", 0, 1)), pool.id(("cls", 1, 0))}, pool, [1, 1])
    (1, 0)
    """
    return tuple(next(c for c in range(len(counts)) if pool.id(("cls", j, c)) in true) for j in range(sum(counts)))


def block_prefix_clause(pool: IDPool, prefix: Sequence[int]) -> list[int]:
    """The clause excluding every string that starts with ``prefix``.

    Examples
    --------
    >>> cnf, pool = class_string_cnf([1, 1])
    >>> block_prefix_clause(pool, [1]) == [-pool.id(("cls", 0, 1))]
    True
    """
    return [-pool.id(("cls", j, c)) for j, c in enumerate(prefix)]


def class_string_cpsat(counts: Sequence[int]) -> tuple[Any, dict[tuple[int, int], Any]]:
    """The CP-SAT model of the same strings: one-hot Booleans, ``AddExactlyOne``, linear counts.

    Returns the model and its Booleans ``x[j, c]`` (position j holds class c).

    Examples
    --------
    >>> model, x = class_string_cpsat([2, 1])
    >>> len(x), len(model.Proto().constraints)
    (6, 5)
    """
    from ortools.sat.python import cp_model

    n = sum(counts)
    model = cp_model.CpModel()
    x = {(j, c): model.NewBoolVar(f"cls[{j},{c}]") for j in range(n) for c in range(len(counts))}
    for j in range(n):
        model.AddExactlyOne(x[j, c] for c in range(len(counts)))
    for c, count in enumerate(counts):
        model.Add(sum(x[j, c] for j in range(n)) == count)
    return model, x
