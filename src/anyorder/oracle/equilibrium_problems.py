"""Recorded equilibrium problems and an exact LP bound on their verdicts.

A problem is what :func:`~anyorder.oracle.stability.pile_equilibrium` hands its
solver: the scaled balance matrix ``G`` (6 rows per moving body: force over
weight, torque over weight x size; one column per friction-cone generator) and
the target ``t`` (1 in each body's vertical force row).  The verdict is
"stable" iff the least-squares balance ``min |G x - t|, x >= 0`` leaves every
body's residual (the larger of its force and torque block norms) within
:data:`~anyorder.oracle.stability.RESIDUAL_TOLERANCE`.

:func:`lp_verdict` decides the same question by a different route, an LP
(HiGHS): ``s = min over x >= 0 of |G x - t|_inf``.

* ``s > tol``: every ``x`` leaves some row, hence some body, above the
  tolerance: **unstable** whatever the solver.
* ``sqrt(rows) * s <= tol``: some ``x`` has ``|G x - t|_2 <= tol``; the
  least-squares residual is no larger, so every block is within it: **stable**.
* in between the LP alone does not decide (``None``).

Problems are stored as one compressed npz (the matrices in COO form).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from anyorder.errors import InputError


@dataclass(frozen=True)
class EquilibriumProblem:
    """One recorded problem: where it came from, ``G`` (sparse) and ``t``."""

    source: str
    matrix: sp.csc_matrix
    target: np.ndarray


def save_problems(path: str | os.PathLike[str], problems: Sequence[EquilibriumProblem]) -> None:
    """Write problems to one compressed npz (float64: the verdicts sit near a tolerance).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = EquilibriumProblem("demo", sp.csc_matrix(np.eye(6)), np.eye(6)[2])
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "p.npz"
    >>> save_problems(out, [p]); load_problems(out)[0].matrix.shape
    (6, 6)
    """
    coo = [p.matrix.tocoo() for p in problems]
    np.savez_compressed(
        path,
        source=np.array([p.source for p in problems]),
        shape=np.array([p.matrix.shape for p in problems], dtype=np.int64).reshape(-1, 2),
        nnz=np.array([c.nnz for c in coo], dtype=np.int64),
        row=np.concatenate([c.row for c in coo] + [np.zeros(0)]).astype(np.int32),
        col=np.concatenate([c.col for c in coo] + [np.zeros(0)]).astype(np.int32),
        val=np.concatenate([c.data for c in coo] + [np.zeros(0)]),
        target=np.concatenate([p.target for p in problems] + [np.zeros(0)]),
    )


def load_problems(path: str | os.PathLike[str]) -> list[EquilibriumProblem]:
    """Read what :func:`save_problems` wrote.

    Raises
    ------
    InputError
        If the file is not such a corpus.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            source, shape, nnz = data["source"], data["shape"], data["nnz"]
            row, col, val, target = data["row"], data["col"], data["val"], data["target"]
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: not an equilibrium corpus ({exc})") from None
    out = []
    start = np.concatenate([[0], np.cumsum(nnz)])
    t_start = np.concatenate([[0], np.cumsum(shape[:, 0])])
    for k, (rows, cols) in enumerate(shape):
        part = slice(start[k], start[k + 1])
        matrix = sp.csc_matrix((val[part], (row[part], col[part])), shape=(int(rows), int(cols)))
        out.append(EquilibriumProblem(str(source[k]), matrix, target[t_start[k] : t_start[k + 1]].copy()))
    return out


def min_max_residual(matrix: sp.spmatrix, target: np.ndarray) -> float:
    """``min over x >= 0 of |G x - t|_inf``, an LP solved by HiGHS.

    Examples
    --------
    >>> g = sp.csc_matrix(np.array([[1.0, -1.0], [0.0, 1.0]]))
    >>> round(min_max_residual(g, np.array([1.0, 1.0])), 9), round(min_max_residual(g, np.array([-1.0, 0.0])), 9)
    (0.0, 0.5)
    """
    n_rows, n_cols = matrix.shape
    if n_cols == 0:
        return float(np.max(np.abs(target), initial=0.0))
    ones = sp.csc_matrix(np.ones((n_rows, 1)))
    g = sp.csc_matrix(matrix)
    # variables (x, s): G x - s <= t and -G x - s <= -t
    a_ub = sp.vstack([sp.hstack([g, -ones]), sp.hstack([-g, -ones])]).tocsc()
    b_ub = np.concatenate([target, -target])
    cost = np.zeros(n_cols + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=(0, None), method="highs")
    if res.status != 0:
        raise RuntimeError(f"HiGHS failed on an always-feasible LP: {res.message}")
    return float(res.x[-1])


def lp_verdict(matrix: sp.spmatrix, target: np.ndarray, tolerance: float) -> bool | None:
    """True (stable), False (unstable) or None (the LP bound does not decide), see the module docstring.

    Examples
    --------
    >>> g = sp.csc_matrix(np.eye(6))
    >>> lp_verdict(g, np.eye(6)[2], 1e-3), lp_verdict(-g, np.eye(6)[2], 1e-3)
    (True, False)
    """
    s = min_max_residual(matrix, target)
    if s > tolerance:
        return False
    if np.sqrt(matrix.shape[0]) * s <= tolerance:
        return True
    return None
