"""The equilibrium solver's verdicts on problems recorded from real runs equal an exact LP's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from anyorder.errors import InputError
from anyorder.oracle.equilibrium_problems import EquilibriumProblem, load_problems, lp_verdict, save_problems
from anyorder.oracle.stability import RESIDUAL_TOLERANCE, _solve_nonnegative_least_squares, body_residuals

CORPUS = Path(__file__).resolve().parent.parent / "data" / "equilibrium_corpus.npz"


@pytest.fixture(scope="module")
def problems() -> list[EquilibriumProblem]:
    return load_problems(CORPUS)


def solver_verdict(problem: EquilibriumProblem) -> bool:
    weights = _solve_nonnegative_least_squares(problem.matrix, problem.target)
    assert np.all(weights >= 0)
    return bool(body_residuals(problem.matrix @ weights - problem.target).max() <= RESIDUAL_TOLERANCE)


def test_corpus_covers_both_verdicts_and_both_set_sizes(problems):
    assert len(problems) >= 200
    assert {p.source.split("-")[0] for p in problems} == {"5", "10"}
    assert max(p.matrix.shape[0] for p in problems) >= 30  # piles of five bodies and more


def test_every_recorded_verdict_equals_the_exact_lp_reference(problems):
    disagreements, undecided, stable = [], 0, 0
    for k, problem in enumerate(problems):
        reference = lp_verdict(problem.matrix, problem.target, RESIDUAL_TOLERANCE)
        if reference is None:
            undecided += 1
            continue
        stable += reference
        if solver_verdict(problem) != reference:
            disagreements.append((k, problem.source, reference))
    assert disagreements == []
    assert undecided == 0  # the corpus holds no pile within rounding of the tolerance
    assert 0 < stable < len(problems)


def test_lp_bound_decides_constructed_cases():
    one = sp.csc_matrix(np.eye(6))
    target = np.eye(6)[2]
    assert lp_verdict(one, target, 1e-3) is True
    assert lp_verdict(one, -target, 1e-3) is False  # only upward pushes, the weight must be pulled up
    # residual 2e-3 in one row: above the tolerance
    assert lp_verdict(sp.csc_matrix(np.eye(6)[:, :2]), target * 0 + np.eye(6)[2] * 2e-3, 1e-3) is False
    # residual 6e-4 in one row: not above the tolerance, not below tol / sqrt(6) either
    assert lp_verdict(sp.csc_matrix(np.eye(6)[:, :2]), np.eye(6)[2] * 6e-4, 1e-3) is None


def test_corpus_round_trip_and_bad_file(tmp_path):
    problem = EquilibriumProblem("x-1", sp.csc_matrix(np.arange(12.0).reshape(6, 2)), np.arange(6.0))
    save_problems(tmp_path / "c.npz", [problem, problem])
    back = load_problems(tmp_path / "c.npz")
    assert [p.source for p in back] == ["x-1", "x-1"]
    assert (back[1].matrix != problem.matrix).nnz == 0 and np.array_equal(back[1].target, problem.target)
    (tmp_path / "bad.npz").write_bytes(b"not a corpus")
    with pytest.raises(InputError):
        load_problems(tmp_path / "bad.npz")
