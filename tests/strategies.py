"""Hypothesis strategies, literal reference rules and hand-built scene pieces shared by the test files.

Importable from any test: pytest puts ``tests/`` on the path for its ``conftest.py``.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import trimesh
from hypothesis import strategies as st

from anyorder.model import CDG
from anyorder.oracle.bodies import PlacedBody

NAMES = "abcdefg"
UP = np.array([0.0, 0.0, 1.0])


def box_body(name: str, extents, centre, mass: float = 1.0, yaw: float = 0.0) -> PlacedBody:
    """A box of ``extents`` turned ``yaw`` radians about the vertical, centred at ``centre``."""
    mesh = trimesh.creation.box(extents)
    if yaw:
        mesh.apply_transform(trimesh.transformations.rotation_matrix(yaw, UP))
    mesh.apply_translation(centre)
    return PlacedBody(name, mesh, mass, np.asarray(centre, dtype=float))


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


@st.composite
def sparse_plan_sets(draw, max_n: int = 6, max_m: int = 4, max_edges: int = 4):
    """Items ``a, b, ...`` and up to ``max_m`` CDGs of at most ``max_edges`` pairs each, each pair ordered as in a
    random full order (so every CDG is acyclic)."""
    n = draw(st.integers(1, max_n))
    items = tuple(NAMES[:n])
    cdgs = []
    for _ in range(draw(st.integers(0, max_m))):
        perm = draw(st.permutations(items))
        pairs = [(perm[i], perm[j]) for i, j in combinations(range(n), 2)]
        chosen = draw(st.lists(st.sampled_from(pairs), max_size=max_edges, unique=True)) if pairs else []
        cdgs.append(CDG(items, chosen))
    return items, cdgs


def ancestors(cdg: CDG) -> dict[str, set[str]]:
    """Every item's ancestors, by fixed-point iteration (deliberately naive)."""
    anc: dict[str, set[str]] = {v: set() for v in cdg.items}
    changed = True
    while changed:
        changed = False
        for u, v in cdg.edges:
            grown = anc[v] | {u} | anc[u]
            if grown != anc[v]:
                anc[v], changed = grown, True
    return anc


def accepts(order, cdg: CDG, k: int) -> bool:
    """The rule of docs/design.md, literally: at every t at most k arrived items have an ancestor still to come."""
    anc = ancestors(cdg)
    for t in range(1, len(order) + 1):
        arrived = set(order[:t])
        if sum(1 for v in arrived if not anc[v] <= arrived) > k:
            return False
    return True
