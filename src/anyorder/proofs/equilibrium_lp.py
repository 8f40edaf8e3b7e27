"""Pile equilibrium as a linear program (HiGHS), independent of the planner's QP.

The physics model is the planner's, restated here so that the checker shares
no solver code with it.  Each contact force lies in the inner polyhedral
friction cone with ``CONE_EDGES`` generators ``n + mu (cos t_k u + sin t_k v)``
(the normal alone when ``mu = 0``) and a nonnegative weight per generator.  A
body-body contact pushes its ``a`` body with ``f`` and its ``b`` body with
``-f``; a contact with the floor or a wall acts on ``a`` only.  The force rows of
body j are scaled by ``1 / W_j`` (its weight) and its torque rows (about its
centre of mass) by ``1 / (W_j l_j)`` with ``l_j`` the largest side of its
axis-aligned bounding box, so a residual is relative to each body's own weight.

Where the planner minimises a sum of squares, the checker solves::

    minimise   t
    subject to -t <= S (G lambda - w) <= t,   lambda >= 0,  t >= 0

the largest absolute scaled residual component (an L-infinity norm, with one
extra variable), with ``scipy.optimize.linprog(method="highs")``.  The pile is
stable iff the residuals recomputed from the returned weights (clipped to be
nonnegative) are all at most ``RESIDUAL_TOLERANCE``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from anyorder.proofs.contact_points import ENVIRONMENT, ContactPoint, tangent_basis
from anyorder.proofs.shapes import GRAVITY, Body

RESIDUAL_TOLERANCE = 1e-3
CONE_EDGES = 8


@dataclass(frozen=True)
class LpEquilibrium:
    """The answer of one equilibrium LP.

    Attributes
    ----------
    stable : bool
        True iff every body's residual is at most the tolerance.
    residual : float
        The largest per-body residual (largest absolute scaled component).
    worst_body : str or None
        The body with that residual (None when nothing moves).
    residuals : dict of str to float
        Each body's residual.
    """

    stable: bool
    residual: float
    worst_body: str | None
    residuals: dict[str, float] = field(default_factory=dict)



# Every body must have a contact pushing it up with a normal at most ~84 degrees from vertical;
# a rigid model would otherwise let friction hold a body wedged between two walls.
SUPPORT_MIN_NZ = 0.1

def cone_generators(normal: np.ndarray, mu: float) -> np.ndarray:
    """(k, 3) float, the edges of the inner polyhedral friction cone around a unit ``normal``.

    Examples
    --------
    >>> cone_generators(np.array([0.0, 0.0, 1.0]), 0.5).shape
    (8, 3)
    >>> cone_generators(np.array([0.0, 0.0, 1.0]), 0.0).tolist()
    [[0.0, 0.0, 1.0]]
    """
    n = np.asarray(normal, dtype=np.float64)
    if mu <= 0.0:
        return n[None, :].copy()
    t1, t2 = tangent_basis(n)
    angles = 2.0 * np.pi * np.arange(CONE_EDGES) / CONE_EDGES
    return n[None, :] + mu * (np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2)


def solve_equilibrium(
    bodies: Sequence[Body],
    contacts: Iterable[ContactPoint],
    mu: float,
    tolerance: float = RESIDUAL_TOLERANCE,
    fixed: Iterable[str] = ENVIRONMENT,
) -> LpEquilibrium:
    """Can every body stand still under gravity and friction? One LP for the whole pile.

    Parameters
    ----------
    bodies : sequence of Body
        The pile (each mass positive).
    contacts : iterable of ContactPoint
        Contacts of a larger pile may be given: only those between bodies of
        ``bodies``, or with something in ``fixed``, act.
    mu : float
        Coulomb friction coefficient.
    tolerance : float
        Largest accepted per-body residual.
    fixed : iterable of str
        Names that never move.

    Returns
    -------
    LpEquilibrium

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> body = Body("b", box, 1.0)
    >>> up = np.array([0.0, 0.0, 1.0])
    >>> floor = [ContactPoint("b", "floor", np.array([x, y, 0.0]), up) for x in (0, 0.1) for y in (0, 0.1)]
    >>> solve_equilibrium([body], floor, 0.5).stable
    True
    >>> res = solve_equilibrium([body], [], 0.5)
    >>> res.stable, res.residual, res.worst_body
    (False, 1.0, 'b')
    """
    fixed_names = set(fixed)
    moving = [b for b in bodies if b.id not in fixed_names]
    if not moving:
        return LpEquilibrium(True, 0.0, None, {})
    present = {b.id for b in bodies}
    row_of = {b.id: 6 * k for k, b in enumerate(moving)}
    com = {b.id: np.asarray(b.com, dtype=np.float64) for b in moving}
    weight = {b.id: b.mass * GRAVITY for b in moving}
    size = {b.id: max(float(np.max(b.mesh.extents)), 1e-6) for b in moving}
    force_unit = float(np.mean(list(weight.values())))

    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    supported: set[str] = set()
    n_cols = 0
    for c in contacts:
        if c.a not in present or not (c.b in present or c.b in fixed_names):
            continue
        if c.a not in row_of and c.b not in row_of:
            continue
        if c.a in row_of and float(c.normal[2]) >= SUPPORT_MIN_NZ:
            supported.add(c.a)
        if c.b in row_of and -float(c.normal[2]) >= SUPPORT_MIN_NZ:
            supported.add(c.b)
        gens = cone_generators(c.normal, mu) * force_unit
        k = len(gens)
        col = np.arange(n_cols, n_cols + k)
        for body, sign in ((c.a, 1.0), (c.b, -1.0)):
            if body not in row_of:
                continue
            lever = np.asarray(c.point, dtype=np.float64) - com[body]
            block = np.hstack((gens / weight[body], np.cross(lever, gens) / (weight[body] * size[body])))
            r0 = row_of[body]
            rows.append(np.repeat(np.arange(r0, r0 + 6)[None, :], k, axis=0).ravel())
            cols.append(np.repeat(col, 6))
            vals.append(sign * block.ravel())
        n_cols += k

    n_rows = 6 * len(moving)
    target = np.zeros(n_rows)
    for b in moving:
        target[row_of[b.id] + 2] = 1.0  # the contacts must lift the whole weight
    if n_cols == 0:
        g_mat = sp.csr_matrix((n_rows, 0))
        lam = np.zeros(0)
    else:
        g_mat = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(n_rows, n_cols))
        lam = _minimax_weights(g_mat, target)
    scaled = g_mat @ lam - target
    residuals = {b.id: float(np.max(np.abs(scaled[row_of[b.id]: row_of[b.id] + 6]))) for b in moving}
    for b in moving:  # resting on something below is required, as in the planner's physics
        if b.id not in supported:
            residuals[b.id] = max(residuals[b.id], 1.0)
    worst = max(residuals, key=residuals.__getitem__)
    stable = residuals[worst] <= tolerance
    return LpEquilibrium(stable, residuals[worst], worst, residuals)


def _minimax_weights(g_mat: sp.csr_matrix, target: np.ndarray) -> np.ndarray:
    """argmin over lambda >= 0 of max |G lambda - target|, by HiGHS (zeros if it fails)."""
    n_rows, n_cols = g_mat.shape
    ones = sp.csr_matrix(np.ones((n_rows, 1)))
    a_ub = sp.vstack([sp.hstack([g_mat, -ones]), sp.hstack([-g_mat, -ones])]).tocsc()
    b_ub = np.concatenate([target, -target])
    cost = np.zeros(n_cols + 1)
    cost[-1] = 1.0
    result = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=(0, None), method="highs")
    if result.x is None or not np.all(np.isfinite(result.x)):
        return np.zeros(n_cols)
    return np.clip(result.x[:n_cols], 0.0, None)


class DownSetEquilibrium:
    """Equilibrium of the sub-piles of one plan, sharing its contacts and remembering answers.

    Bodies that touch no common body exchange no force, so a sub-pile splits
    into groups connected through body-body contacts; each group is one LP,
    solved once however many down-sets contain it.

    Parameters
    ----------
    bodies : mapping of str to Body
    contacts : sequence of ContactPoint
        The whole pile's contacts.
    mu : float
    tolerance : float

    Attributes
    ----------
    solved : int
        LPs solved so far.

    Examples
    --------
    >>> check = DownSetEquilibrium({}, [], 0.5)
    >>> check(frozenset()).stable, check.solved
    (True, 0)
    """

    def __init__(self, bodies: Mapping[str, Body], contacts: Sequence[ContactPoint], mu: float,
                 tolerance: float = RESIDUAL_TOLERANCE) -> None:
        self.bodies = dict(bodies)
        self.contacts = list(contacts)
        self.mu = mu
        self.tolerance = tolerance
        self.solved = 0
        self._memo: dict[frozenset[str], LpEquilibrium] = {}
        self._touching: dict[str, set[str]] = {v: set() for v in self.bodies}
        for c in self.contacts:
            if c.a in self._touching and c.b in self._touching:
                self._touching[c.a].add(c.b)
                self._touching[c.b].add(c.a)

    def _groups(self, ids: frozenset[str]) -> list[frozenset[str]]:
        left = set(ids)
        out = []
        while left:
            stack = [left.pop()]
            group = set(stack)
            while stack:
                for w in self._touching[stack.pop()]:
                    if w in left:
                        left.discard(w)
                        group.add(w)
                        stack.append(w)
            out.append(frozenset(group))
        return out

    def __call__(self, ids: frozenset[str]) -> LpEquilibrium:
        results = []
        for group in self._groups(frozenset(ids)):
            if group not in self._memo:
                self.solved += 1
                pile = [self.bodies[v] for v in self.bodies if v in group]
                mine = [c for c in self.contacts if c.a in group]
                self._memo[group] = solve_equilibrium(pile, mine, self.mu, self.tolerance)
            results.append(self._memo[group])
        if not results:
            return LpEquilibrium(True, 0.0, None, {})
        worst = max(results, key=lambda r: r.residual)
        residuals = {k: v for r in results for k, v in r.residuals.items()}
        return LpEquilibrium(all(r.stable for r in results), worst.residual, worst.worst_body, residuals)
