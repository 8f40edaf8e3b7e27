"""Record the equilibrium problems of real planner runs into a compact corpus (npz).

Each problem is the scaled balance matrix ``G`` (6 rows per moving body, one
column per friction-cone generator) and its target ``t`` exactly as
:func:`anyorder.oracle.stability.pile_equilibrium` builds them, captured while
NDOP container optimisation certifies sets of ``docs/scale/datasets`` as the
batch runs them (every placement check and the exact CDG of every plan, in
every container tried), each within a time limit.  Problems are
sampled evenly so the corpus stays a few hundred problems.

Usage::

    python benchmarks/equilibrium_corpus.py tests/data/equilibrium_corpus.npz --sets 5:4 10:3 --keep 400 --time-limit 20
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from anyorder.batch import BatchConfig, make_task, run_one
from anyorder.options import CertifyOptions
from anyorder.datasets import read_dataset
from anyorder.oracle import stability
from anyorder.oracle.equilibrium_problems import EquilibriumProblem, save_problems

DATASETS = Path(__file__).resolve().parent.parent / "docs" / "scale" / "datasets"


def record(sets: list[tuple[str, int]], time_limit: float) -> list[EquilibriumProblem]:
    """Run NDOP container optimisation on each set; every equilibrium problem met, tagged with its set id."""
    captured: list[EquilibriumProblem] = []
    original = stability._solve_nonnegative_least_squares
    current = [""]

    def spy(g_mat, target):
        captured.append(EquilibriumProblem(current[0], sp.csc_matrix(g_mat, copy=True), target.copy()))
        return original(g_mat, target)

    stability._solve_nonnegative_least_squares = spy
    config = BatchConfig(CertifyOptions(mode="ndop", time_limit=time_limit))
    try:
        for category, count in sets:
            for record in read_dataset(DATASETS / f"{category}.jsonl")[:count]:
                current[0] = record.id
                row = run_one(make_task(record, config))
                print(f"{record.id}: certified {row['certified']} in {row['seconds']:.1f} s, "
                      f"{sum(1 for c in captured if c.source == record.id)} problems", flush=True)
    finally:
        stability._solve_nonnegative_least_squares = original
    return captured


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--sets", nargs="+", default=["5:4", "10:3"], help="CATEGORY:COUNT, first sets of each")
    parser.add_argument("--keep", type=int, default=400, help="problems kept, sampled evenly per set")
    parser.add_argument("--time-limit", type=float, default=20.0, help="seconds per set")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)  # mesh repairs
    sets = [(s.split(":")[0], int(s.split(":")[1])) for s in args.sets]
    problems = record(sets, args.time_limit)
    ids = sorted({p.source for p in problems})
    kept = []
    share = max(1, args.keep // max(len(ids), 1))
    for set_id in ids:
        own = [p for p in problems if p.source == set_id]
        pick = np.unique(np.linspace(0, len(own) - 1, min(share, len(own))).round().astype(int))
        kept.extend(own[k] for k in pick)
    save_problems(args.out, kept)
    print(f"{len(kept)} of {len(problems)} problems -> {args.out} ({args.out.stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
