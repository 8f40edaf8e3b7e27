"""Plain coverage as a table of every arrival order: one bit per permutation (loops in order_table_kernel).

Up to :data:`TABLE_ITEMS` items, the n! arrival orders fit in memory as bits
(12 items: 479,001,600 orders, 57 MiB), indexed by their lexicographic rank
over the session's item list.  Adding a CDG sets the bit of each of its linear
extensions; the next counterexample is the first order whose bit is clear.
Both are exact, so the table answers as the SAT formula does, at a cost that
does not grow with the plan count: a CDG costs its linear extensions, and the
search for a clear bit moves forward through the table once over a whole run
(bits are only ever set, except those of temporary CDGs).

Extensions are enumerated depth first over the items that may come next (all
their predecessors placed).  Once no edge is left among the unplaced items,
every completion of the prefix is an extension, and those are one contiguous
block of ranks, set a word at a time: an edgeless CDG costs n! / 64 word
writes, not n! leaves.

Examples
--------
>>> table = OrderTable(3)
>>> table.add(np.array([0, 0, 0b001], dtype=np.int64))  # item 0 before item 2: 3 of the 6 orders
3
>>> table.first_clear()
3
>>> table.unrank(3)
[1, 2, 0]
"""

from __future__ import annotations

import math

import numpy as np

TABLE_ITEMS = 12
"""The most items a table is built for (13 would take 742 MiB)."""

class OrderTable:
    """One bit per arrival order of ``n`` items, set for the orders some added CDG allows.

    Parameters
    ----------
    n : int
        The item count, at most :data:`TABLE_ITEMS`.

    Examples
    --------
    >>> table = OrderTable(2)
    >>> table.add(np.array([0, 0], dtype=np.int64)), table.first_clear()
    (2, None)
    """

    def __init__(self, n: int) -> None:
        if not 1 <= n <= TABLE_ITEMS:
            raise ValueError(f"an order table holds 1 to {TABLE_ITEMS} items, not {n}")
        from anyorder.certify import order_table_kernel

        self._kernel = order_table_kernel  # numba is loaded by the first table, not by importing this module
        self.n = n
        self.total = math.factorial(n)
        self.fact = np.array([math.factorial(k) for k in range(n + 1)], dtype=np.int64)
        words = (self.total + 63) // 64
        self.bits = np.zeros(words, dtype=np.uint64)
        self.extra = np.zeros(0, dtype=np.uint64)  # the temporary CDGs' orders, allocated when first needed
        self.covered = 0
        self._start = 0  # every word before it is full in ``bits``
        self._order = np.zeros(n, dtype=np.int64)  # first_clear_order's output

    @property
    def scan_start(self) -> int:
        """The word of ``bits`` the search for a clear order starts from: every word before it is full.

        It only moves forward.  :meth:`first_clear` and :meth:`first_clear_order` move it, and
        :meth:`add` enters no prefix below it; the compact NDOP rounds
        (:mod:`anyorder.certify.compact`) run the kernels from it on the table's arrays and set it to
        the word they stopped at.

        Raises
        ------
        ValueError
            On setting a word before the current one or past the last word.

        Examples
        --------
        >>> table = OrderTable(7)  # 5,040 orders in 79 words
        >>> table.add(np.array([0, 0b1, 0, 0, 0, 0, 0], dtype=np.int64))  # item 0 before item 1
        2520
        >>> table.first_clear(), table.scan_start  # ranks 0-719 (item 0 first) fill words 0-10
        (720, 11)
        """
        return self._start

    @scan_start.setter
    def scan_start(self, word: int) -> None:
        if not self._start <= word <= self.bits.shape[0]:
            raise ValueError(f"the scan start moves forward within {self.bits.shape[0]} words: {self._start} to {word}")
        self._start = word

    def add(self, pred: np.ndarray, *, temporary: bool = False) -> int:
        """Set the orders allowed by a DAG (``pred[i]``: bitmask of the items before item i); return how many were new."""
        if temporary:
            if self.extra.shape[0] == 0:
                self.extra = np.zeros_like(self.bits)
            return int(self._kernel.mark_extensions(pred, self.n, self.fact, self.extra, 0))
        # every order below the first word with a clear bit is set already: its prefixes are not entered
        new = int(self._kernel.mark_extensions(pred, self.n, self.fact, self.bits, self._start << 6))
        self.covered += new
        return new

    def clear_temporary(self) -> None:
        """Forget the temporary CDGs' orders."""
        self.extra = np.zeros(0, dtype=np.uint64)

    def first_clear(self) -> int | None:
        """The lexicographically first order no CDG allows, as its rank; None when every order is allowed."""
        self._start = int(self._kernel.first_unfilled(self.bits, self._start))
        r = int(self._kernel.first_clear(self.bits, self.extra, self._start, self.total))
        return None if r < 0 else r

    def unrank(self, r: int) -> list[int]:
        """The order (item indices) of lexicographic rank ``r``."""
        return [int(v) for v in self._kernel.unrank(r, self.n, self.fact)]

    def first_clear_order(self) -> list[int] | None:
        """:meth:`unrank` of :meth:`first_clear` in one compiled call: the first order no CDG allows, or None.

        Examples
        --------
        >>> table = OrderTable(3)
        >>> table.add(np.array([0, 0, 0b001], dtype=np.int64))  # item 0 before item 2
        3
        >>> table.first_clear_order(), table.unrank(table.first_clear())
        ([1, 2, 0], [1, 2, 0])
        """
        out = self._order
        start, found = self._kernel.first_clear_order(self.bits, self.extra, self._start, self.total, self.n,
                                                      self.fact, out)
        self._start = int(start)
        return out.tolist() if found else None
