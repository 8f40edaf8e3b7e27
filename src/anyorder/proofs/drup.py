"""A small forward DRUP checker of its own (no solver, no external tool).

A DRUP proof is a list of lines, each a clause in DIMACS literals ending in
``0``: a *lemma* to add, or, with a ``d`` prefix, a clause to delete.  Lines
starting with ``c`` and blank lines are ignored.  This is the text PySAT's
proof-logging solvers return from ``get_proof()``.

The checker keeps the clause database (the formula, then every accepted
lemma, minus deletions) and, for each lemma in turn, checks *reverse unit
propagation*: assigning every literal of the lemma false and propagating the
database must reach a conflict.  The proof is valid once unit propagation on
the database alone reaches a conflict (normally because the empty clause was
added); lines after that point are not read.

Propagation uses two watched literals per clause.  The literals implied by
the database alone (level 0) are kept between lemmas, and stay implied when a
clause that implied them is deleted later: deletions remove clauses, never
level-0 literals.  This is drat-trim's default ("ignoring deletion of unit
clauses"), and it is sound because every level-0 literal follows from the
formula; solvers such as Glucose delete satisfied reason clauses and still rely
on the units they implied.  A deletion of a clause that is not in the database
is ignored (deleting only weakens the database) and counted.

Examples
--------
>>> formula = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
>>> check_drup(formula, ["2 0", "0"]).valid
True
>>> r = check_drup(formula, ["d -1 2 0", "2 0", "0"])
>>> r.valid, r.line, r.reason
(False, 2, 'lemma 2 0 is not implied by unit propagation')
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from anyorder.proofs.bounds import MAX_LITERAL

_SLICE = 4096  # proof lines per compiled call (the deadline is polled between two)


@dataclass(frozen=True)
class DrupResult:
    """The verdict of :func:`check_drup`.

    Attributes
    ----------
    valid : bool
        True iff every lemma up to the conflict is RUP and a conflict was reached.
    reason : str
        Why the proof fails (empty when valid).
    line : int or None
        1-based number of the first failing proof line (None when valid, or when
        every line passed but no conflict was reached).
    lemmas : int
        Lemmas checked.
    deletions : int
        Deletion lines applied.
    missing_deletions : int
        Deletion lines naming a clause not in the database (ignored).
    """

    valid: bool
    reason: str = ""
    line: int | None = None
    lemmas: int = 0
    deletions: int = 0
    missing_deletions: int = 0

    def __bool__(self) -> bool:
        return self.valid


class _MalformedLine(ValueError):
    pass


def parse_drup_line(text: str) -> tuple[bool, list[int]] | None:
    """``(is_deletion, literals)`` of one proof line; None for a comment or blank line.

    Raises
    ------
    ValueError
        If the line is not a clause ending in ``0``.

    Examples
    --------
    >>> parse_drup_line("d 1 -2 0"), parse_drup_line("c hello"), parse_drup_line("0")
    ((True, [1, -2]), None, (False, []))
    """
    words = text.split()
    if not words or words[0].startswith("c"):
        return None
    deletion = words[0] == "d"
    if deletion:
        words = words[1:]
    try:
        numbers = [int(w) for w in words]
    except ValueError:
        raise _MalformedLine(f"not a clause: {text.strip()!r}") from None
    if not numbers or numbers[-1] != 0 or 0 in numbers[:-1]:
        raise _MalformedLine(f"a clause line must end with a single 0: {text.strip()!r}")
    if max(map(abs, numbers)) > MAX_LITERAL:  # literals size the checker's arrays: bound them first
        raise _MalformedLine(f"a literal is past the limit of {MAX_LITERAL}: {text.strip()[:60]!r}")
    return deletion, numbers[:-1]


def _proof_lines(proof: Iterable[str] | str) -> Iterator[str]:
    if isinstance(proof, str):
        yield from proof.splitlines()
        return
    for entry in proof:
        # A solver may hand back one line per entry, or a block of lines.
        if "\n" in entry:
            yield from entry.splitlines()
        else:
            yield entry


def _key(lits: Iterable[int]) -> tuple[int, ...]:
    return tuple(sorted(set(lits)))


_DELETED = [-1, -1]  # no literal is coded -1, so a deleted clause never matches a watch


class _Database:
    """Clauses with two watched literals; literal ``l`` is stored as ``2|l| + (l < 0)``."""

    def __init__(self) -> None:
        self.size = 2  # number of literal slots (2 * (max variable + 1))
        self.value = bytearray(self.size)  # value[x] = 1 iff literal x is true
        self.watches: list[list[int]] = [[] for _ in range(self.size)]
        self.clauses: list[list[int]] = []
        self.by_key: dict[tuple[int, ...], list[int]] = {}
        self.trail: list[int] = []
        self.head = 0
        self.level0 = 0  # trail length of the level-0 assignments
        self.conflict = False  # level 0 propagation reached a conflict

    def grow(self, lits: Iterable[int]) -> None:
        top = max((abs(x) for x in lits), default=0)
        need = 2 * (top + 1)
        if need > self.size:
            self.value.extend(bytes(need - self.size))
            self.watches.extend([] for _ in range(need - self.size))
            self.size = need

    @staticmethod
    def code(lit: int) -> int:
        return 2 * lit if lit > 0 else -2 * lit + 1

    def assign(self, x: int) -> None:
        self.value[x] = 1
        self.trail.append(x)

    def propagate(self) -> bool:
        """Unit propagation from ``head``; True on conflict."""
        value, watches, clauses, trail = self.value, self.watches, self.clauses, self.trail
        head = self.head
        while head < len(trail):
            false_lit = trail[head] ^ 1
            head += 1
            ws = watches[false_lit]
            i = j = 0
            end = len(ws)
            while i < end:
                cid = ws[i]
                i += 1
                c = clauses[cid]
                if c[1] != false_lit:
                    if c[0] != false_lit:
                        continue  # a deleted clause (its literals were replaced): drop the entry
                    c[0] = c[1]
                    c[1] = false_lit
                other = c[0]
                if value[other]:
                    ws[j] = cid
                    j += 1
                    continue
                for t in range(2, len(c)):
                    cand = c[t]
                    if not value[cand ^ 1]:
                        c[1] = cand
                        c[t] = false_lit
                        watches[cand].append(cid)
                        break
                else:
                    ws[j] = cid
                    j += 1
                    if value[other ^ 1]:
                        while i < end:
                            ws[j] = ws[i]
                            i += 1
                            j += 1
                        del ws[j:]
                        self.head = head
                        return True
                    value[other] = 1
                    trail.append(other)
            del ws[j:]
        self.head = head
        return False

    def add(self, lits: Sequence[int]) -> None:
        """Add a clause to the database and propagate it at level 0."""
        key = _key(lits)
        if any(-x in key for x in key if x > 0):
            return  # a tautology constrains nothing; deleting it later is a missing deletion
        self.grow(key)
        coded = [self.code(x) for x in key]
        cid = len(self.clauses)
        self.clauses.append(coded)
        self.by_key.setdefault(key, []).append(cid)
        if len(coded) == 0:
            self.conflict = True
        if self.conflict:
            return
        # Non-false literals first so that the watches obey the invariant at level 0.
        coded.sort(key=lambda x: self.value[x ^ 1])
        if len(coded) >= 2:
            self.watches[coded[0]].append(cid)
            self.watches[coded[1]].append(cid)
        first = coded[0]
        if self.value[first ^ 1]:
            self.conflict = True
        elif not self.value[first] and (len(coded) == 1 or self.value[coded[1] ^ 1]):
            self.assign(first)
            self.conflict = self.propagate()
            self.level0 = len(self.trail)

    def delete(self, lits: Sequence[int]) -> bool:
        """Delete one copy of a clause; False if it is not in the database."""
        key = _key(lits)
        ids = self.by_key.get(key)
        if not ids:
            return False
        cid = ids.pop()
        if not ids:
            del self.by_key[key]
        self.clauses[cid] = _DELETED  # dropped from its watch lists lazily, by propagate
        return True

    def implied(self, lits: Sequence[int]) -> bool:
        """Reverse unit propagation: does falsifying ``lits`` propagate to a conflict?"""
        self.grow(lits)
        conflict = False
        for lit in lits:
            x = self.code(lit)
            if self.value[x]:
                conflict = True  # the lemma is already satisfied at level 0 (or is a tautology)
                break
            if not self.value[x ^ 1]:
                self.assign(x ^ 1)
        if not conflict:
            conflict = self.propagate()
        for x in self.trail[self.level0 :]:
            self.value[x] = 0
        del self.trail[self.level0 :]
        self.head = self.level0
        return conflict


def _show(lits: Sequence[int]) -> str:
    return " ".join(map(str, [*lits, 0]))


def check_drup(clauses: Iterable[Sequence[int]], proof: Iterable[str] | str, *,
               deadline: Callable[[], None] | None = None) -> DrupResult:
    """Check a DRUP refutation of ``clauses`` by forward reverse unit propagation (compiled inner loop).

    Parameters
    ----------
    clauses : iterable of sequence of int
        The formula, DIMACS literals (no trailing 0).
    proof : iterable of str, or str
        The proof lines (``"1 -2 0"``, ``"d 3 0"``, comments ``"c ..."``), or
        the whole proof as one text.
    deadline : callable, optional
        Called every few thousand proof lines; it raises to stop the check
        (``TimeLimitReached`` for a time limit).

    Returns
    -------
    DrupResult
        ``valid``; otherwise ``line`` and ``reason`` of the first failure.

    Examples
    --------
    >>> check_drup([[1], [-1, 2], [-2]], []).valid  # unit propagation refutes it already
    True
    >>> r = check_drup([[1, 2], [-1, 2]], ["2 0", "0"])
    >>> r.valid, r.line, r.reason
    (False, 2, 'lemma 0 is not implied by unit propagation')
    """
    return _Run(clauses, proof, deadline, record=False).result


def elaborate_lrat(clauses: Iterable[Sequence[int]], proof: Iterable[str] | str, *,
                   deadline: Callable[[], None] | None = None) -> list[str]:
    """Turn a valid DRUP refutation into LRAT: each needed lemma with the clauses its RUP check uses.

    Clause ids are 1-based: the formula's clauses in order, then each lemma at
    ``number of formula clauses + its position among the lemmas``; only the
    lemmas the refutation rests on are kept (backwards from the empty clause),
    and the last line adds the empty clause.  No deletions are written.

    Raises
    ------
    ValueError
        If the DRUP proof is not valid (the reason of :func:`check_drup`).

    Examples
    --------
    >>> elaborate_lrat([[1, 2], [-1, 2], [1, -2], [-1, -2]], ["2 0", "0"])
    ['5 2 0 2 1 0', '7 0 5 4 3 0']
    """
    run = _Run(clauses, proof, deadline, record=True)
    if not run.result.valid:
        raise ValueError(f"not a valid DRUP refutation: {run.result.reason}")
    return run.lrat_lines()


def check_lrat(clauses: Iterable[Sequence[int]], proof: Iterable[str] | str) -> DrupResult:
    """Check an LRAT refutation of ``clauses``: every hint must be unit in turn, one per step; linear time.

    Only additions are read (``id literals 0 hints 0``, hints positive, in
    order); the last addition must be the empty clause.  ``lemmas`` counts the
    additions checked.

    Examples
    --------
    >>> formula = [[1, 2], [-1, 2], [1, -2], [-1, -2]]
    >>> check_lrat(formula, ["5 2 0 2 1 0", "7 0 5 4 3 0"]).valid
    True
    >>> r = check_lrat(formula, ["5 2 0 1 0", "7 0 5 4 3 0"])
    >>> r.valid, r.line, r.reason
    (False, 1, 'LRAT step 5: the hints end before a clause is falsified')
    """
    from anyorder.proofs import drup_kernel as kernel

    keys = [_key(c) for c in clauses]
    content: list[str] = []
    line_of: list[int] = []
    for number, text in enumerate(_proof_lines(proof), start=1):
        words = text.split()
        if words and not words[0].startswith("c"):
            content.append(text)
            line_of.append(number)
    if not content:
        return DrupResult(False, "the LRAT proof is empty")
    counts = np.array([len(t.split()) for t in content], dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        numbers = np.fromstring(" ".join(content), dtype=np.int64, sep=" ")
    ends = np.cumsum(counts)
    begins = ends - counts
    zeros = np.flatnonzero(numbers == 0) if len(numbers) == ends[-1] else np.zeros(0, dtype=np.int64)
    per_line = np.bincount(np.searchsorted(ends, zeros, side="right"), minlength=len(content))[:len(content)]
    bad = (per_line != 2) | (numbers[np.minimum(ends, len(numbers)) - 1] != 0) if len(zeros) else None
    if bad is None or bad.any():
        k = int(np.argmax(bad)) if bad is not None else next(
            (k for k, t in enumerate(content) if not all(w.lstrip("-").isdigit() for w in t.split())), 0)
        return DrupResult(False, f"LRAT line {line_of[k]} is not 'id literals 0 hints 0': {content[k].strip()!r}",
                          line_of[k])
    too_big = np.flatnonzero(np.abs(numbers) > MAX_LITERAL)  # ids and literals size arrays: bound them first
    if len(too_big):
        k = int(np.searchsorted(ends, too_big[0], side="right"))
        return DrupResult(False, f"LRAT line {line_of[k]}: a number is past the limit of {MAX_LITERAL}", line_of[k])
    middle = zeros[0::2]
    ids = numbers[begins]
    negative_hint = np.flatnonzero(numbers < 0)
    negative_hint = negative_hint[negative_hint > middle[np.searchsorted(ends, negative_hint, side="right")]]
    if (ids <= 0).any() or len(negative_hint):
        k = int(np.argmax(ids <= 0)) if (ids <= 0).any() else int(np.searchsorted(ends, negative_hint[0], "right"))
        return DrupResult(False, f"LRAT line {line_of[k]}: clause ids and hints must be positive", line_of[k])
    if middle[-1] != begins[-1] + 1:
        return DrupResult(False, "the LRAT proof does not end with the empty clause", None, len(content))
    lemma_lengths = middle - begins - 1
    lemma_lits = numbers[_ranges(begins + 1, middle)]
    hint_counts = ends - 1 - (middle + 1)
    hints = numbers[_ranges(middle + 1, ends - 1)]
    lengths = np.concatenate([np.array([len(k) for k in keys], dtype=np.int64), lemma_lengths])
    flat = np.concatenate([np.fromiter((x for k in keys for x in k), dtype=np.int64), lemma_lits])
    lits = np.where(flat > 0, 2 * flat, -2 * flat + 1)
    start = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
    slot = np.full(max(len(keys), int(ids.max())) + 1, -1, dtype=np.int64)
    slot[1:len(keys) + 1] = np.arange(len(keys))
    hint_end = np.cumsum(hint_counts).astype(np.int64)
    hint_start = hint_end - hint_counts
    variables = int(np.abs(flat).max(initial=0)) + 1
    value = np.zeros(2 * variables, dtype=np.uint8)
    trail = np.zeros(variables + 1, dtype=np.int64)
    step, code = kernel.check_lrat_steps(lits, start, lengths, slot, ids, hint_start, hint_end, hints, value, trail)
    if code == 0:
        return DrupResult(True, "", None, len(content))
    why = {1: "its id is not larger than every earlier clause id", 2: "a hint names no clause",
           3: "a hint is neither unit nor falsified", 4: "the hints end before a clause is falsified"}[code]
    return DrupResult(False, f"LRAT step {int(ids[step])}: {why}", line_of[step], int(step))


def _ranges(first: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """The concatenation of ``arange(first[k], stop[k])`` over k."""
    sizes = stop - first
    if sizes.sum() == 0:
        return np.zeros(0, dtype=np.int64)
    return np.repeat(first - np.concatenate(([0], np.cumsum(sizes)[:-1])), sizes) + np.arange(sizes.sum())


class _Run:
    """One pass of the compiled checker over a DRUP proof, optionally recording LRAT hints."""

    def __init__(self, clauses: Iterable[Sequence[int]], proof: Iterable[str] | str,
                 deadline: Callable[[], None] | None, record: bool) -> None:
        from anyorder.proofs import drup_kernel as kernel

        keys = [_key(c) for c in clauses]
        self.formula_count = formula_count = len(keys)
        by_key: dict[tuple[int, ...], list[int]] = {}
        for cid, key in enumerate(keys):
            by_key.setdefault(key, []).append(cid)
        kind: list[int] = []
        target: list[int] = []
        lines: list[int] = []
        self.originals = originals = []  # each lemma as written
        malformed: tuple[int, str] | None = None
        for number, text in enumerate(_proof_lines(proof), start=1):
            try:
                parsed = parse_drup_line(text)
            except _MalformedLine as exc:
                malformed = (number, str(exc))
                break
            if parsed is None:
                continue
            deletion, lits = parsed
            key = _key(lits)
            if deletion:
                ids = by_key.get(key)
                target.append(ids.pop() if ids else -1)
                kind.append(1)
            else:
                target.append(len(keys))
                by_key.setdefault(key, []).append(len(keys))
                keys.append(key)
                originals.append(lits)
                kind.append(0)
            lines.append(number)
        top = max((abs(x) for key in keys for x in key[-1:] + key[:1]), default=0)
        lengths = np.array([-1 if _tautology(k) else len(k) for k in keys], dtype=np.int64)
        flat = np.fromiter((x for k, n in zip(keys, lengths) if n > 0 for x in k), dtype=np.int64)
        lits = np.where(flat > 0, 2 * flat, -2 * flat + 1)
        start = np.concatenate(([0], np.cumsum(np.maximum(lengths, 0))[:-1])).astype(np.int64)
        arrays = kernel.new_state(2 * (top + 1), len(keys), len(lits))
        args = (lits, start, lengths, arrays["deleted"], arrays["value"], arrays["trail"], arrays["whead"],
                arrays["wnext"], arrays["state"], arrays["reason"])
        kinds = np.array(kind, dtype=np.int64)
        targets = np.array(target, dtype=np.int64)
        self.kinds, self.targets = kinds, targets
        self.hints = np.zeros(max(1024, 64 * len(kinds)) if record else 0, dtype=np.int64)
        self.hint_end = np.zeros(len(kinds), dtype=np.int64)
        self.used = 0
        self.final: np.ndarray | None = None
        kernel.add_formula(formula_count, *args)
        state = arrays["state"]
        if state[kernel.CONFLICT]:
            self.result = DrupResult(True, lemmas=0)
            if record:
                room = np.zeros(len(keys) + 1, dtype=np.int64)
                end = kernel.explain_final(state[kernel.CONFLICT_CLAUSE], *args[:3], arrays["trail"], state,
                                           arrays["reason"], arrays["seen"], arrays["stack"], arrays["order"], room)
                self.final = room[:end]
            return
        extra = (arrays["seen"], arrays["stack"], arrays["order"])
        op, code, first = 0, 0, 0
        while first < len(kinds):
            if deadline is not None:
                deadline()
            last = min(first + _SLICE, len(kinds))
            op, code, self.used = kernel.run_ops(first, last, kinds, targets, *args, *extra, self.hints,
                                                 self.hint_end, self.used)
            if code == 3:
                raise MemoryError("no room for the LRAT hints")  # 64 per proof line is far more than needed
            if code:
                break
            first = last
        if code == 1 and record:
            self.final = self.hints[self.hint_end[op]:self.used]
        self.stop = op
        done = op + 1 if code == 1 else op
        lemmas = int(np.count_nonzero(kinds[:done] == 0))
        deleted = kinds[:op] == 1
        deletions = int(np.count_nonzero(deleted & (targets[:op] >= 0)))
        missing = int(np.count_nonzero(deleted & (targets[:op] < 0)))
        if code == 1:
            self.result = DrupResult(True, "", None, lemmas, deletions, missing)
        elif code == 2:
            reason = f"lemma {_show(originals[targets[op] - formula_count])} is not implied by unit propagation"
            self.result = DrupResult(False, reason, lines[op], lemmas, deletions, missing)
        elif malformed is not None:
            self.result = DrupResult(False, malformed[1], malformed[0], lemmas, deletions, missing)
        else:
            reason = "the proof ends without a conflict (no empty clause derived)"
            self.result = DrupResult(False, reason, None, lemmas, deletions, missing)

    def lrat_lines(self) -> list[str]:
        """The needed lemmas with their hints, backwards from the empty clause, as LRAT text lines."""
        assert self.final is not None
        needed = np.zeros(self.formula_count + len(self.originals) + 1, dtype=bool)
        needed[self.final] = True
        stop = getattr(self, "stop", -1)
        chosen: list[int] = []
        for op in range(stop, -1, -1):
            if self.kinds[op] != 0 or not needed[self.targets[op]]:
                continue
            begin = self.hint_end[op - 1] if op > 0 else 0
            needed[self.hints[begin:self.hint_end[op]]] = True
            chosen.append(op)
        out = []
        for op in reversed(chosen):
            cid = int(self.targets[op])
            begin = self.hint_end[op - 1] if op > 0 else 0
            lemma = " ".join(map(str, _key(self.originals[cid - self.formula_count])))
            hints = " ".join(map(str, (self.hints[begin:self.hint_end[op]] + 1).tolist()))
            out.append(f"{cid + 1} {lemma} 0 {hints} 0".replace("  ", " "))
        final = " ".join(map(str, (np.asarray(self.final) + 1).tolist()))
        out.append(f"{self.formula_count + len(self.originals) + 1} 0 {final} 0")
        return out


def _tautology(key: tuple[int, ...]) -> bool:
    return any(-x in key for x in key if x > 0)


def check_drup_reference(clauses: Iterable[Sequence[int]], proof: Iterable[str] | str) -> DrupResult:
    """The same check as :func:`check_drup`, in plain Python (the reference the compiled checker is tested against).

    Parameters
    ----------
    clauses : iterable of sequence of int
        The formula, DIMACS literals (no trailing 0).
    proof : iterable of str, or str
        The proof lines (``"1 -2 0"``, ``"d 3 0"``, comments ``"c ..."``), or
        the whole proof as one text.

    Returns
    -------
    DrupResult
        ``valid``; otherwise ``line`` and ``reason`` of the first failure.

    Examples
    --------
    >>> check_drup_reference([[1], [-1, 2], [-2]], []).valid  # unit propagation refutes it already
    True
    >>> r = check_drup([[1, 2], [-1, 2]], ["2 0", "0"])
    >>> r.valid, r.line, r.reason
    (False, 2, 'lemma 0 is not implied by unit propagation')
    """
    db = _Database()
    for c in clauses:
        db.add(list(c))
    lemmas = deletions = missing = 0
    if db.conflict:
        return DrupResult(True, lemmas=0)
    for number, text in enumerate(_proof_lines(proof), start=1):
        try:
            parsed = parse_drup_line(text)
        except _MalformedLine as exc:
            return DrupResult(False, str(exc), number, lemmas, deletions, missing)
        if parsed is None:
            continue
        deletion, lits = parsed
        if deletion:
            if db.delete(lits):
                deletions += 1
            else:
                missing += 1
            continue
        if not db.implied(lits):
            reason = f"lemma {_show(lits)} is not implied by unit propagation"
            return DrupResult(False, reason, number, lemmas, deletions, missing)
        lemmas += 1
        db.add(lits)
        if db.conflict:
            return DrupResult(True, "", None, lemmas, deletions, missing)
    reason = "the proof ends without a conflict (no empty clause derived)"
    return DrupResult(False, reason, None, lemmas, deletions, missing)
