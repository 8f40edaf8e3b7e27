"""The paper's experiments at scale (Sec. IX): datasets, NDOP / QOP batches, buffers, classes, the report.

Steps, each resumable (rerun the same command after an interruption: finished
sets are neither lost nor repeated):

1. datasets ``OUTDIR/datasets/{2-5,5,10,10-two-class}.jsonl`` of ``--sets`` item
   sets each, every set packable offline in some container of the catalogue;
2. ``ndop.jsonl``: NDOP container optimisation on 2-5, 5 and 10 items (Table I, Fig. 11);
3. ``qop.jsonl``: QOP in the largest container on 2-5, 5 and 10 items (Table II);
4. ``two-class-equiv.jsonl`` / ``two-class-std.jsonl``: NDOP on the two-class
   sets with and without equivalence classes (Fig. 15);
5. ``buffer-1.jsonl`` .. ``buffer-3.jsonl``: NDOP with a k-buffer on the 5- and
   10-item sets (Fig. 16 b and c; k = 0 is ``ndop.jsonl``);
6. ``OUTDIR/report/``: ``report.md`` and the PNGs (``anyorder report``).

It prints one line per step with its wall time and the wall time per set.

Steps and categories can be run separately into the same OUTDIR, each with
its own ``--time-limit`` or ``--cpu-limit`` (results files accumulate; the report covers them all).

Usage::

    python benchmarks/experiments.py out --sets 5 --time-limit 60 --workers 2
    python benchmarks/experiments.py docs/scale --sets 100 --categories 10 --steps qop --cpu-limit 30 --workers 2
    python benchmarks/experiments.py out --sets 100 --time-limit 3600 --dask tcp://scheduler:8786 --workers 32
    python benchmarks/experiments.py out-syn --sets 20 --time-limit 30 --oracle synthetic
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from anyorder.batch import BatchConfig, ResultsWriter, read_results, run_batch
from anyorder.cli import positive_float as positive_seconds  # the CLI's own check: finite and above zero
from anyorder.datasets import CATEGORIES, DatasetRecord, draw_one, prepare_draw
from anyorder.options import CertifyOptions, OracleOptions
from anyorder.oracle.catalogue import default_catalogue
from anyorder.progress import ProgressLine
from anyorder.report import build_report

TABLE_CATEGORIES = ("2-5", "5", "10")


def _oracle(name: str):
    if name == "synthetic":
        from anyorder.oracle.synthetic import SyntheticOracle

        return SyntheticOracle(seed=0)
    from anyorder.oracle.planner import HeightmapPlanner

    return HeightmapPlanner()


def _draw(job: tuple[str, int, int, list[str], str]) -> dict:
    category, index, seed, pool, oracle_name = job
    warnings.simplefilter("ignore", UserWarning)  # mesh repairs, reported once by the planner's own runs
    record, _ = draw_one(category, index, seed, pool, default_catalogue(), _oracle(oracle_name))
    return record.to_json()


def make_datasets(folder: Path, sets: int, seed: int, oracle_name: str, workers: int,
                  categories: tuple[str, ...] = CATEGORIES) -> dict[str, list[DatasetRecord]]:
    """Draw (or complete) the datasets; sets already on disk are kept."""
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, list[DatasetRecord]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, pool = prepare_draw("5", sets, None, _oracle("synthetic"), None, oracle_name != "synthetic")
    for category in categories:
        path = folder / f"{category}.jsonl"
        have = {row["id"]: row for row in read_results(path)}
        missing = [i for i in range(sets) if f"{category}-{i:04d}" not in have]
        start = time.monotonic()
        if missing:
            show = ProgressLine()
            jobs = [(category, i, seed, pool, oracle_name) for i in missing]
            with ResultsWriter(path) as writer:
                if workers <= 1:
                    results = map(_draw, jobs)
                    pool_ex = None
                else:
                    pool_ex = ProcessPoolExecutor(max_workers=workers)
                    results = pool_ex.map(_draw, jobs)
                try:
                    for row in results:
                        writer.write(row)
                        have[row["id"]] = row
                        show({"dataset": category, "drawn": f"{len(have)}/{sets}"})
                finally:
                    if pool_ex is not None:
                        pool_ex.shutdown(cancel_futures=True)
            show.close()
        seconds = time.monotonic() - start
        records = [DatasetRecord.from_json(have[f"{category}-{i:04d}"]) for i in range(sets)]
        out[category] = records
        per = seconds / len(missing) if missing else 0.0
        print(f"dataset {category:13s} {len(records):4d} sets, {len(missing):4d} drawn now in {seconds:8.1f} s "
              f"({per:.1f} s per set)", flush=True)
    return out


def run_step(name: str, records: list[DatasetRecord], results: Path, config: BatchConfig, workers: int,
             dask: str | None) -> None:
    """One batch, with its wall time per set."""
    show = ProgressLine()
    try:
        summary = run_batch(records, results, config, workers=workers, dask=dask, progress=show)
    finally:
        show.close()
    per = summary.seconds / summary.done if summary.done else 0.0
    print(f"{name:22s} {summary.total:4d} sets, {summary.done:4d} run now in {summary.seconds:8.1f} s wall "
          f"({per:.1f} s per set), {summary.certified} certified, {summary.errors} errors", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--sets", type=int, default=10, help="item sets per category (paper: 1000)")
    parser.add_argument("--time-limit", type=positive_seconds, default=600.0, help="seconds per item set and run")
    parser.add_argument("--cpu-limit", type=positive_seconds, default=None,
                        help="CPU seconds of the working process per item set, in place of --time-limit (the same "
                             "numbers on a busy machine; not with --dask)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--dask", default=None, metavar="local|tcp://HOST:PORT")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--oracle", choices=("heightmap", "synthetic"), default="heightmap")
    parser.add_argument("--buffers", default="1,2,3", help="buffer sizes of the Fig. 16 runs (k = 0 is the NDOP run)")
    parser.add_argument("--buffer-categories", default="5,10",
                        help="datasets of the Fig. 16 runs (comma list of 5, 10)")
    parser.add_argument("--steps", default="ndop,qop,classes,buffers",
                        help="which batches to run (comma list of ndop, qop, classes, buffers)")
    parser.add_argument("--categories", default=",".join(CATEGORIES),
                        help=f"datasets to draw (comma list of {', '.join(CATEGORIES)})")
    args = parser.parse_args(argv)
    if args.cpu_limit is not None and args.dask is not None:
        parser.error("--cpu-limit runs on the local process pool, not with --dask")
    steps = {s.strip() for s in args.steps.split(",") if s.strip()}
    categories = tuple(c.strip() for c in args.categories.split(",") if c.strip())
    buffer_categories = tuple(c.strip() for c in args.buffer_categories.split(",") if c.strip())
    unknown = sorted((set(categories) | set(buffer_categories)) - set(CATEGORIES))
    if unknown:
        parser.error(f"unknown category {unknown[0]!r}")
    needed = set(categories)
    if "classes" in steps:
        needed.add("10-two-class")
    if "buffers" in steps:
        needed.update(buffer_categories)
    wall = time.monotonic()
    data = make_datasets(args.outdir / "datasets", args.sets, args.seed, args.oracle, args.workers,
                         tuple(c for c in CATEGORIES if c in needed))
    table_sets = [r for c in TABLE_CATEGORIES if c in categories for r in data[c]]
    largest = max(default_catalogue(), key=lambda c: c.cost).name
    base = CertifyOptions(time_limit=None if args.cpu_limit is not None else args.time_limit,
                          oracle=OracleOptions(args.oracle, seed=args.seed))
    results: list[Path] = []

    def config(options: CertifyOptions, **kwargs) -> BatchConfig:
        return BatchConfig(options, cpu_limit=args.cpu_limit, **kwargs)

    def step(name: str, records: list[DatasetRecord], config: BatchConfig) -> None:
        path = args.outdir / f"{name}.jsonl"
        run_step(name, records, path, config, args.workers, args.dask)
        results.append(path)

    if "ndop" in steps:
        step("ndop", table_sets, config(base))
    if "qop" in steps:
        step("qop", table_sets, config(base.replace(mode="qop"), container=largest))
    if "classes" in steps:
        step("two-class-equiv", data["10-two-class"], config(base.replace(classes="auto")))
        step("two-class-std", data["10-two-class"], config(base.replace(classes="none")))
    if "buffers" in steps:
        for k in (int(x) for x in args.buffers.split(",") if x.strip()):
            step(f"buffer-{k}", [r for c in buffer_categories for r in data[c]],
                 config(base.replace(buffer=k)))
    report = build_report([p for p in results if p.exists()], args.outdir / "report", force=True)
    print(f"report: {args.outdir / 'report' / 'report.md'} ({', '.join(report.figures)}); "
          f"total wall time {time.monotonic() - wall:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
