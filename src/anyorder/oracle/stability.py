"""Static equilibrium of a pile under gravity with Coulomb friction (active-set NNLS).

Every body of the pile is balanced at once.  Each contact force lies in a
polyhedral friction cone: ``f = sum_k lambda_k (n + mu (cos t_k u + sin t_k v))``
with ``lambda_k >= 0`` and ``_CONE_EDGES`` generators on the circle of the true
cone, an inner approximation (never more friction than Coulomb allows; with
``mu = 0`` the single generator is the normal).  A body-body contact pushes its
``a`` body with ``f`` and its ``b`` body with ``-f``; a contact with the floor,
a wall or a body named in ``fixed`` acts on ``a`` only.

The balance is solved as a least-squares problem with nonnegative generator
weights::

    minimise   |S (G lambda - w)|^2   subject to   lambda >= 0

where ``G lambda`` are the contact forces and torques on each body (torques
about its centre of mass), ``w`` cancels the weights and ``S`` scales body j's
force rows by ``1 / W_j`` (its weight, N) and its torque rows by
``1 / (W_j l_j)`` with ``l_j`` the largest side of its bounding box (m).  The
residual of body j is the larger of the norms of its scaled force and torque
imbalance, recomputed from the solver's weights, so a "stable" answer is
backed by forces that really balance.

**Solver.**  The residual vector of that least-squares problem is unique (the
projection of ``S w`` onto a convex cone), so the verdict is a property of the
pile, not of a solver.  The Lawson-Hanson active-set method
(``scipy.optimize.nnls``) finds it exactly, up to rounding, in a few
milliseconds at these sizes (6 rows per body, 8 generators per contact; up to
about 60 x 1,000).  osqp, an iterative first-order QP solver, needed 0.2-0.3 s
per problem at the tolerance the verdict needs and reached the same verdicts
(``benchmarks/equilibrium_solvers.py`` measures both, and HiGHS, on a corpus
recorded from real runs).  osqp remains the tool for a different question: the
*minimum-norm* force distribution (``forces="minimum-norm"``), a strictly
convex QP whose answer is unique, where NNLS returns one balancing vertex.

**Tolerance.**  The pile is stable iff every body's residual is at most
``RESIDUAL_TOLERANCE = 1e-3``: an unbalanced force below 0.1 % of the body's own
weight and an unbalanced torque below the torque of that weight at a lever of
0.1 % of the body's size (0.1 mm for a 10 cm item).  A body with no support has
residual 1 (its whole weight).  Being relative to each body's own weight, a
light item cannot hide in a heavy pile.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import nnls

from anyorder.errors import InputError
from anyorder.graphs import connected_components
from anyorder.limits import check_unique_positive
from anyorder.model import Container
from anyorder.oracle.base import PhysicsParams
from anyorder.oracle.bodies import GRAVITY, PlacedBody
from anyorder.oracle.contacts import ENVIRONMENT, Contact, find_contacts, tangent_basis

RESIDUAL_TOLERANCE = 1e-3
# A body must rest on something: at least one contact pushing it up with a normal at most
# about 84 degrees from vertical.  Without this rule a rigid model lets friction hold a body
# wedged between two walls, which an item lowered in from above, unloaded, never is.
SUPPORT_MIN_NZ = 0.1
_CONE_EDGES = 8
TILT_DIRECTIONS = 8
"""With a tilt margin, gravity is tilted towards this many horizontal directions, 45 degrees apart."""
_REGULARISER = 1e-9
FORCE_MODES = ("balance", "minimum-norm")


@dataclass(frozen=True)
class EquilibriumResult:
    """The answer of a pile equilibrium check.

    Attributes
    ----------
    stable : bool
        True iff every body's residual is at most the tolerance.
    residual : float
        The largest per-body residual (dimensionless, see the module docstring).
    forces : dict of int to (3,) float
        Index into the contacts given -> the contact force on its ``a`` body (N).
        Only contacts that acted (both sides present) appear.
    worst_body : str or None
        The body with the largest residual when unstable, else None.
    message : str
        One line stating the answer.
    residuals : dict of str to float
        Each body's residual.
    """

    stable: bool
    residual: float
    forces: dict[int, np.ndarray]
    worst_body: str | None
    message: str
    residuals: dict[str, float] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.stable


_CONE_ANGLES = 2.0 * np.pi * np.arange(_CONE_EDGES) / _CONE_EDGES
_CONE_COS, _CONE_SIN = np.cos(_CONE_ANGLES)[:, None], np.sin(_CONE_ANGLES)[:, None]
_CONES: OrderedDict[tuple[bytes, float], np.ndarray] = OrderedDict()
_CONE_CACHE_SIZE = 4096


def _cone_generators(normal: np.ndarray, mu: float) -> np.ndarray:
    """(k, 3) float, the edges of the inner polyhedral friction cone around ``normal`` (read-only).

    Kept per normal and ``mu``: the contacts of a pile are balanced again at every placement after them.
    """
    key = (normal.tobytes(), float(mu))
    cached = _CONES.get(key)
    if cached is not None:
        _CONES.move_to_end(key)
        return cached
    cached = _fresh_cone_generators(normal, mu)
    cached.flags.writeable = False
    _CONES[key] = cached
    while len(_CONES) > _CONE_CACHE_SIZE:
        _CONES.popitem(last=False)
    return cached


def _fresh_cone_generators(normal: np.ndarray, mu: float) -> np.ndarray:
    """:func:`_cone_generators` computed afresh."""
    if mu <= 0.0:
        return normal[None, :].copy()
    t1, t2 = tangent_basis(normal)
    return normal[None, :] + mu * (_CONE_COS * t1 + _CONE_SIN * t2)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of 3-vectors (broadcast along the last axis), the same floats (the same products and
    differences), without its per-call axis bookkeeping."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def pile_equilibrium(
    bodies: Sequence[PlacedBody],
    contacts: Iterable[Contact],
    params: PhysicsParams = PhysicsParams(),
    fixed: Iterable[str] = ENVIRONMENT,
    forces: str = "balance",
    tilt_degrees: float = 0.0,
) -> EquilibriumResult:
    """Can every body of the pile stand still under gravity and friction?

    Parameters
    ----------
    bodies : sequence of PlacedBody
        The pile.  Bodies whose id is in ``fixed`` are supports and need no balance.
    contacts : iterable of Contact
        Typically those of a larger pile; only contacts between bodies of
        ``bodies`` (or with something in ``fixed``) are used, so one contact
        computation serves every sub-pile.
    params : PhysicsParams
        ``mu`` is used.
    fixed : iterable of str
        Names that never move: by default the floor and the four walls.
    forces : {"balance", "minimum-norm"}
        The forces reported: those of the verdict's NNLS solution (one
        balancing vertex, few contacts carry load), or, for a stable pile, the
        minimum-norm distribution (osqp; slower, the same verdict).
    tilt_degrees : float
        A margin: the pile must also stand with gravity tilted this far from
        vertical towards each of ``TILT_DIRECTIONS`` horizontal directions (the
        container tilted, or a sideways push of ``sin(tilt)`` of every body's
        weight at its centre of mass).  0 (the default) checks gravity alone.

    Returns
    -------
    EquilibriumResult

    Raises
    ------
    InputError
        On a repeated body id or a mass that is not positive, or an unknown ``forces``.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Container
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> box.apply_translation((0.1, 0.1, 0.05))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> body = PlacedBody("b", box, 1.0, box.center_mass)
    >>> pile_equilibrium([body], find_contacts([body], Container("C", 0.3, 0.3, 0.3))).stable
    True
    >>> res = pile_equilibrium([body], [])
    >>> res.stable, round(res.residual, 6), res.worst_body
    (False, 1.0, 'b')
    """
    _check_bodies(bodies)
    if forces not in FORCE_MODES:
        raise InputError(f"unknown force mode {forces!r} (choose {' or '.join(FORCE_MODES)})")
    fixed_names = set(fixed)
    moving = [b for b in bodies if b.id not in fixed_names]
    if not moving:
        return EquilibriumResult(True, 0.0, {}, None, "stable: nothing to balance")
    present = {b.id for b in bodies}
    row_of = {b.id: 6 * k for k, b in enumerate(moving)}
    com = {b.id: np.asarray(b.com, dtype=np.float64) for b in moving}
    weight = {b.id: b.mass * GRAVITY for b in moving}
    size = {b.id: max(float(np.max(b.mesh.extents)), 1e-6) for b in moving}
    force_unit = float(np.mean(list(weight.values())))

    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    margin_entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # the tilt margin's matrix
    used: list[tuple[int, int, np.ndarray]] = []  # (contact index, first column, generators)
    supported: set[str] = set()
    n_cols = n_margin_cols = 0
    for index, c in enumerate(contacts):
        if c.a not in present or not (c.b in present or c.b in fixed_names):
            continue
        if c.a not in row_of and c.b not in row_of:
            continue
        normal = np.asarray(c.normal, dtype=np.float64)
        if c.a in row_of and normal[2] >= SUPPORT_MIN_NZ:
            supported.add(c.a)
        if c.b in row_of and -normal[2] >= SUPPORT_MIN_NZ:
            supported.add(c.b)
        gens = _cone_generators(normal, params.mu) * force_unit
        k = len(gens)
        col = np.arange(n_cols, n_cols + k)
        blocks_of = _contact_blocks(c, gens, row_of, com, weight, size)
        for r, block in blocks_of:
            rows.append(np.repeat(r[None, :], k, axis=0).ravel())
            cols.append(np.repeat(col, 6))
            vals.append(block.ravel())
        if tilt_degrees > 0.0:
            # a side contact (an item beside a wall or another) holds nothing by friction in the margin check:
            # nothing presses an item lowered in from above against its neighbour
            side = abs(float(normal[2])) < SUPPORT_MIN_NZ
            m_gens = normal[None, :] * force_unit if side else gens
            m_col = np.arange(n_margin_cols, n_margin_cols + len(m_gens))
            for r, block in (_contact_blocks(c, m_gens, row_of, com, weight, size) if side else blocks_of):
                margin_entries.append((np.repeat(r[None, :], len(m_gens), axis=0).ravel(), np.repeat(m_col, 6),
                                       block.ravel()))
            n_margin_cols += len(m_gens)
        used.append((index, n_cols, gens))
        n_cols += k

    n_rows = 6 * len(moving)
    g_mat = _matrix(rows, cols, vals, n_rows, n_cols)
    upright = _target(n_rows, 0.0, 0.0)
    lam, blocks = _balance(g_mat, upright)
    tilted_towards = None
    if tilt_degrees > 0.0 and float(blocks.max(initial=0.0)) <= RESIDUAL_TOLERANCE:
        m_rows, m_cols, m_vals = (list(x) for x in zip(*margin_entries)) if margin_entries else ([], [], [])
        m_mat = _matrix(m_rows, m_cols, m_vals, n_rows, n_margin_cols)
        for k in range(TILT_DIRECTIONS):
            angle = 2.0 * np.pi * k / TILT_DIRECTIONS
            _, tilted = _balance(m_mat, _target(n_rows, np.radians(tilt_degrees), angle))
            if float(tilted.max(initial=0.0)) > RESIDUAL_TOLERANCE:
                blocks, tilted_towards = tilted, float(np.degrees(angle))
                break
    residuals = {b.id: float(blocks[k]) for k, b in enumerate(moving)}
    for b in moving:
        if b.id not in supported:
            residuals[b.id] = max(residuals[b.id], 1.0)
    worst = max(residuals, key=residuals.__getitem__)
    residual = residuals[worst]
    stable = residual <= RESIDUAL_TOLERANCE
    if stable and forces == "minimum-norm" and n_cols:
        lam = _minimum_norm_weights(g_mat, upright)
    contact_forces = {index: lam[c0 : c0 + len(gens)] @ gens for index, c0, gens in used}
    if worst not in supported:
        message = f"unstable: body {worst!r} rests on nothing below it (side contacts only)"
        return EquilibriumResult(False, residual, contact_forces, worst, message, residuals)
    if stable:
        message = f"stable: largest residual {residual:.2e} (tolerance {RESIDUAL_TOLERANCE:.0e})"
        return EquilibriumResult(True, residual, contact_forces, None, message, residuals)
    message = f"unstable: body {worst!r} unbalanced, residual {residual:.3g} (tolerance {RESIDUAL_TOLERANCE:.0e})"
    if tilted_towards is not None:
        message += f" with gravity tilted {tilt_degrees:g} degrees towards {tilted_towards:g} degrees from +x"
    return EquilibriumResult(False, residual, contact_forces, worst, message, residuals)


def _contact_blocks(c: Contact, gens: np.ndarray, row_of: Mapping[str, int], com: Mapping[str, np.ndarray],
                    weight: Mapping[str, float], size: Mapping[str, float]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The scaled force and torque rows of a contact's generators on each moving body it acts on:
    (row indices (6,), block (k, 6)); ``b`` gets the opposite force."""
    out = []
    for body, sign in ((c.a, 1.0), (c.b, -1.0)):
        if body not in row_of:
            continue
        lever = np.asarray(c.point, dtype=np.float64) - com[body]
        block = np.hstack((gens / weight[body], _cross(lever, gens) / (weight[body] * size[body])))
        r0 = row_of[body]
        out.append((np.arange(r0, r0 + 6), sign * block))
    return out


def _matrix(rows: list, cols: list, vals: list, n_rows: int, n_cols: int) -> sp.csc_matrix:
    if not n_cols:
        return sp.csc_matrix((n_rows, 0))
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, n_cols))


def _target(n_rows: int, tilt: float, towards: float) -> np.ndarray:
    """What the contacts must supply on each body, in its scaled rows: minus its weight, gravity tilted ``tilt``
    radians from vertical towards the horizontal direction ``towards`` (radians from +x); no torque."""
    target = np.zeros(n_rows)
    target[0::6] = -np.sin(tilt) * np.cos(towards)
    target[1::6] = -np.sin(tilt) * np.sin(towards)
    target[2::6] = np.cos(tilt)  # the contacts must lift the whole weight
    return target


def _balance(g_mat: sp.csc_matrix, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The NNLS generator weights and each body's residual."""
    lam = _solve_nonnegative_least_squares(g_mat, target) if g_mat.shape[1] else np.zeros(0)
    return lam, body_residuals(g_mat @ lam - target)


def body_residuals(scaled: np.ndarray) -> np.ndarray:
    """Each body's residual from the scaled imbalance ``S (G lambda - w)`` (6 rows per body).

    Examples
    --------
    >>> body_residuals(np.array([0.0, 0.0, 0.3, 0.0, 0.4, 0.0, 0, 0, 0, 0, 0, 0])).tolist()
    [0.4, 0.0]
    """
    blocks = np.asarray(scaled, dtype=np.float64).reshape(-1, 2, 3)
    return np.linalg.norm(blocks, axis=2).max(axis=1, initial=0.0)


def _check_bodies(bodies: Sequence[PlacedBody]) -> None:
    """Reject repeated ids and non-positive masses (the residuals are relative to each weight)."""
    check_unique_positive(((b.id, b.mass) for b in bodies), "body {id!r} appears twice in the pile",
                          "body {id!r} has mass {mass}, not a positive number")


def _solve_nonnegative_least_squares(g_mat: sp.spmatrix, target: np.ndarray) -> np.ndarray:
    """argmin |G x - t|^2 over x >= 0: Lawson-Hanson active set on the dense matrix (exact at these sizes)."""
    dense = g_mat.toarray() if sp.issparse(g_mat) else np.asarray(g_mat, dtype=np.float64)
    try:
        x, _ = nnls(dense, target, maxiter=max(50 * dense.shape[1], 100))
    except RuntimeError:  # the iteration cap: never met on recorded problems; fall back on the QP
        x = _minimum_norm_weights(sp.csc_matrix(dense), target)
    return x


def _minimum_norm_weights(g_mat: sp.csc_matrix, target: np.ndarray) -> np.ndarray:
    """argmin |G x - t|^2 + eps |x|^2 over x >= 0, by osqp with residual variables (unique x)."""
    n_rows, n_cols = g_mat.shape
    p_mat = sp.diags(np.concatenate([np.full(n_cols, 2.0 * _REGULARISER), np.full(n_rows, 2.0)])).tocsc()
    a_mat = sp.vstack(
        [
            sp.hstack([g_mat, -sp.identity(n_rows)]),
            sp.hstack([sp.identity(n_cols), sp.csc_matrix((n_cols, n_rows))]),
        ]
    ).tocsc()
    lower = np.concatenate([target, np.zeros(n_cols)])
    upper = np.concatenate([target, np.full(n_cols, np.inf)])
    solver = osqp.OSQP()
    solver.setup(
        p_mat,
        np.zeros(n_cols + n_rows),
        a_mat,
        lower,
        upper,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=20000,
        polishing=True,
    )
    result = solver.solve(raise_error=False)
    x = result.x
    if x is None or not np.all(np.isfinite(x[:n_cols])):
        return np.zeros(n_cols)
    return np.clip(x[:n_cols], 0.0, None)


def is_stable(
    bodies: Sequence[PlacedBody], container: Container, params: PhysicsParams = PhysicsParams()
) -> bool:
    """Find the pile's contacts (within ``params.contact_margin``) and check its equilibrium.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.model import Container
    >>> box = trimesh.creation.box((0.1, 0.1, 0.1))
    >>> box.apply_translation((0.1, 0.1, 0.2))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> is_stable([PlacedBody("floating", box, 1.0, box.center_mass)], Container("C", 0.3, 0.3, 0.3))
    False
    """
    return pile_equilibrium(bodies, find_contacts(bodies, container, params.contact_margin), params).stable


class PileCheck:
    """Equilibrium of sub-piles of one pile, sharing its contacts and remembering answers.

    Calling it with a set of ids checks the pile of those bodies.  Bodies that
    touch no common body exchange no force, so the pile splits into connected
    groups (through body-body contacts) that are solved separately and
    remembered by group: the many down-sets of a plan share few groups.

    Parameters
    ----------
    bodies : mapping of str to PlacedBody
        The whole pile by id.
    contacts : sequence of Contact
        The whole pile's contacts.
    params : PhysicsParams
    tilt_degrees : float
        Each group must also stand with gravity tilted this far (see :func:`pile_equilibrium`).
    touching : sequence of Contact, optional
        A second set of the whole pile's contacts (the planner's: those with the floor and walls within
        ``TOUCH_TOLERANCE``, the rest as found): each group must also balance upright on these alone.

    Attributes
    ----------
    solved : int
        How many equilibrium problems (one per group) were solved so far.

    Examples
    --------
    >>> check = PileCheck({}, [], PhysicsParams())
    >>> check(frozenset()).stable, check.solved
    (True, 0)
    """

    def __init__(self, bodies: Mapping[str, PlacedBody], contacts: Sequence[Contact], params: PhysicsParams,
                 tilt_degrees: float = 0.0, touching: Sequence[Contact] | None = None) -> None:
        self.bodies = dict(bodies)
        self.contacts = list(contacts)
        self.params = params
        self.tilt_degrees = float(tilt_degrees)
        self.touching_contacts = None if touching is None else list(touching)
        self.solved = 0
        self._groups: dict[frozenset[str], EquilibriumResult] = {}
        self._touching: dict[str, set[str]] = {v: set() for v in self.bodies}
        for c in self.contacts:
            if c.a in self._touching and c.b in self._touching:
                self._touching[c.a].add(c.b)
                self._touching[c.b].add(c.a)

    @property
    def touching(self) -> Mapping[str, set[str]]:
        """Which bodies touch which (body-body contacts only): the groups of a pile are its components."""
        return self._touching

    def _split(self, ids: frozenset[str]) -> list[frozenset[str]]:
        """The connected groups of the pile ``ids``."""
        return connected_components(ids, self._touching)

    def _group(self, group: frozenset[str]) -> EquilibriumResult:
        if group not in self._groups:
            self.solved += 1
            pile = [self.bodies[i] for i in self.bodies if i in group]
            result = pile_equilibrium(pile, self.contacts, self.params, tilt_degrees=self.tilt_degrees)
            if result.stable and self.touching_contacts is not None:
                # the touching contacts' groups are finer; each still stands iff the whole group does
                result = pile_equilibrium(pile, self.touching_contacts, self.params)
            self._groups[group] = result
        return self._groups[group]

    def __call__(self, ids: frozenset[str]) -> EquilibriumResult:
        unknown = set(ids) - set(self.bodies)
        if unknown:
            raise InputError(f"no placed body for item {sorted(unknown)[0]!r}")
        results = [self._group(g) for g in self._split(frozenset(ids))]
        if not results:
            return EquilibriumResult(True, 0.0, {}, None, "stable: nothing to balance")
        if len(results) == 1:
            return results[0]
        worst = max(results, key=lambda r: r.residual)
        forces = {k: f for r in results for k, f in r.forces.items()}
        residuals = {k: v for r in results for k, v in r.residuals.items()}
        return EquilibriumResult(worst.stable, worst.residual, forces, worst.worst_body, worst.message, residuals)
