"""Equilibrium solvers side by side on the recorded corpus: time per problem and verdicts.

Every problem of ``tests/data/equilibrium_corpus.npz`` (recorded from NDOP runs on
5- and 10-item sets by ``benchmarks/equilibrium_corpus.py``) is solved by

* ``osqp (before)``: the QP of the planner before, eps 1e-9, up to 20,000 iterations, polished;
* ``osqp tuned``: the same QP with tolerances scaled to the verdict (1e-6) and polished;
* ``nnls``: scipy's Lawson-Hanson active set (the planner's solver now);
* ``highs LP``: ``min |G x - t|_inf`` by HiGHS, the exact bound of
  :func:`anyorder.oracle.equilibrium_problems.lp_verdict`.

Each verdict is compared with the LP reference (problems the LP bound does not
decide are counted apart).  Usage::

    python benchmarks/equilibrium_solvers.py [CORPUS]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import osqp
import scipy.sparse as sp

from anyorder.oracle.equilibrium_problems import load_problems, lp_verdict, min_max_residual
from anyorder.oracle.stability import RESIDUAL_TOLERANCE, _minimum_norm_weights, _solve_nonnegative_least_squares, body_residuals

CORPUS = Path(__file__).resolve().parent.parent / "tests" / "data" / "equilibrium_corpus.npz"


def _osqp(eps: float):
    def solve(g: sp.csc_matrix, t: np.ndarray) -> np.ndarray:
        n_rows, n_cols = g.shape
        p = sp.diags(np.concatenate([np.full(n_cols, 2e-9), np.full(n_rows, 2.0)])).tocsc()
        a = sp.vstack([sp.hstack([g, -sp.identity(n_rows)]),
                       sp.hstack([sp.identity(n_cols), sp.csc_matrix((n_cols, n_rows))])]).tocsc()
        solver = osqp.OSQP()
        solver.setup(p, np.zeros(n_cols + n_rows), a, np.concatenate([t, np.zeros(n_cols)]),
                     np.concatenate([t, np.full(n_cols, np.inf)]), verbose=False, eps_abs=eps, eps_rel=eps,
                     max_iter=20000, polishing=True)
        x = solver.solve(raise_error=False).x
        return np.zeros(n_cols) if x is None else np.clip(x[:n_cols], 0.0, None)
    return solve


def _verdict_of(solve):
    def verdict(g, t) -> bool:
        return bool(body_residuals(g @ solve(g, t) - t).max(initial=0.0) <= RESIDUAL_TOLERANCE)
    return verdict


def _lp(g, t) -> bool:
    return min_max_residual(g, t) <= RESIDUAL_TOLERANCE


METHODS = {
    "osqp (before)": _verdict_of(_minimum_norm_weights),
    "osqp tuned 1e-6": _verdict_of(_osqp(1e-6)),
    "nnls (now)": _verdict_of(_solve_nonnegative_least_squares),
    "highs LP (inf-norm)": _lp,
}


def main(argv: list[str]) -> int:
    problems = load_problems(argv[0] if argv else CORPUS)
    reference = [lp_verdict(p.matrix, p.target, RESIDUAL_TOLERANCE) for p in problems]
    decided = sum(r is not None for r in reference)
    sizes = np.array([p.matrix.shape for p in problems])
    print(f"{len(problems)} problems from {len({p.source for p in problems})} runs; rows {sizes[:, 0].min()}-"
          f"{sizes[:, 0].max()}, columns {sizes[:, 1].min()}-{sizes[:, 1].max()}; "
          f"{sum(r is True for r in reference)} stable, {sum(r is False for r in reference)} unstable, "
          f"{len(problems) - decided} undecided by the LP bound")
    print(f"| method | median ms | mean ms | max ms | total s | verdicts = LP reference |")
    print("|---|---:|---:|---:|---:|---:|")
    base_total = None
    for name, verdict in METHODS.items():
        times, agree = [], 0
        for p, ref in zip(problems, reference):
            start = time.perf_counter()
            answer = verdict(p.matrix, p.target)
            times.append(time.perf_counter() - start)
            agree += ref is None or answer == ref
        ms = 1000 * np.array(times)
        total = float(np.sum(times))
        base_total = base_total or total
        print(f"| {name} | {np.median(ms):.2f} | {ms.mean():.2f} | {ms.max():.1f} | {total:.2f} "
              f"| {agree}/{len(problems)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
