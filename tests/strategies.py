"""Hypothesis strategies shared by the test files (importable: pytest puts tests/ on the path via conftest)."""

from __future__ import annotations

from hypothesis import strategies as st

from anyorder.model import CDG

NAMES = "abcdefg"


@st.composite
def plan_sets(draw, max_n: int = 6, max_m: int = 4):
    """Items ``a, b, ...`` and up to ``max_m`` random CDGs (random subsets of a random full order)."""
    n = draw(st.one_of(st.integers(1, max_n), st.just(max_n)))
    items = tuple(NAMES[:n])
    cdgs = []
    for _ in range(draw(st.integers(0, max_m))):
        perm = draw(st.permutations(items))
        pairs = [(perm[i], perm[j]) for i in range(n) for j in range(i + 1, n)]
        mask = draw(st.integers(0, 2 ** len(pairs) - 1))
        cdgs.append(CDG(items, [p for b, p in enumerate(pairs) if mask >> b & 1]))
    return items, cdgs
