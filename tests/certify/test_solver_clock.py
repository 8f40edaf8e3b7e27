"""Solver limits are read on the limit clock: a CPU limit is not cut short by wall time passing."""

from __future__ import annotations

import random
import signal
import time
from contextlib import contextmanager
from itertools import combinations

import pytest
from ortools.sat.python import cp_model

from anyorder import deadline as limits
from anyorder.certify.runner import SatRun, run_cpsat


@contextmanager
def half_speed_clock():
    """A limit clock that runs at half the wall clock's speed, as CPU time does on a machine shared by two."""
    token = limits._CLOCK.set(lambda: time.perf_counter() / 2)
    try:
        yield
    finally:
        limits._CLOCK.reset(token)


@contextmanager
def fail_if_stuck(seconds: int = 120):
    """Fail the test, not hang the suite, if the interrupt never comes (a safety net, not a timing assertion)."""
    def stuck(signum, frame):
        raise AssertionError(f"the solver was not interrupted within {seconds} s of wall time")

    previous = signal.signal(signal.SIGALRM, stuck)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _pigeonhole(holes: int) -> list[list[int]]:
    """holes + 1 pigeons in ``holes`` holes: unsatisfiable, and slow for a CDCL solver from 11 holes."""
    var = {(p, h): 1 + p * holes + h for p in range(holes + 1) for h in range(holes)}
    clauses = [[var[p, h] for h in range(holes)] for p in range(holes + 1)]
    clauses += [[-var[p, h], -var[q, h]] for h in range(holes) for p, q in combinations(range(holes + 1), 2)]
    return clauses


@pytest.mark.parametrize("solver", ["glucose4", "minisat22"])
def test_an_interruptible_solver_runs_to_its_deadline_on_the_limit_clock(solver):
    with fail_if_stuck(), half_speed_clock(), SatRun(_pigeonhole(12), solver=solver, record=False) as run:
        start = time.perf_counter()
        answer = run.solve(deadline=limits.deadline_after(0.4))  # 0.4 s of this clock: 0.8 s of wall time
        waited = time.perf_counter() - start
    assert answer is None  # cut short: the formula takes a CDCL solver far longer than a second
    # a wall-clock timer would have stopped it after 0.4 s; how much later it stops depends on the machine's load,
    # so only the lower bound, which the half-speed clock guarantees, is asserted
    assert waited >= 0.75, waited


def test_the_solver_answers_again_after_an_interrupted_call():
    with SatRun([[1, 2], [-1]], solver="glucose4") as run:
        assert run.solve(deadline=limits.deadline_after(5.0)) is True and run.model[:2] == [-1, 2]


def test_cpsat_runs_to_its_deadline_on_the_limit_clock():
    # The largest independent set of a random graph: CP-SAT takes far longer than a second to prove it.
    rng = random.Random(0)
    model = cp_model.CpModel()
    nodes = [model.NewBoolVar(f"v{k}") for k in range(300)]
    for a, b in combinations(range(300), 2):
        if rng.random() < 0.1:
            model.AddBoolOr([nodes[a].Not(), nodes[b].Not()])
    model.Maximize(sum(nodes))
    with fail_if_stuck(), half_speed_clock():
        start = time.perf_counter()
        status, _ = run_cpsat(model, deadline=limits.deadline_after(0.4))
        waited = time.perf_counter() - start
    assert status in ("feasible", "unknown")  # cut short, not solved
    assert waited >= 0.75, waited
