"""NDOP-Solve with and without smallest counterexamples: rounds, planner calls, seconds.

Runs :func:`anyorder.certify.ndop.certify_ndop` on the item sets of
``docs/scale/datasets`` (each in its offline box) once per ``--minimize``
setting, side by side in one process, and prints per setting the sets
certified, the sums of rounds and planner calls over the sets every setting
finished, and the verification and planning seconds.  The synthetic oracle is
seeded per set exactly as ``anyorder batch`` seeds it, so every setting meets
the same oracle; with ``--oracle heightmap`` the real planner packs (slow: use
few sets).

Usage::

    python benchmarks/minimize_ndop.py --category 5 --sets 20
    python benchmarks/minimize_ndop.py --category 10 --sets 20 --buffer 1
    python benchmarks/minimize_ndop.py --category 5 --sets 3 --oracle heightmap --time-limit 60
    python benchmarks/minimize_ndop.py --calls 10 --keep 0.1 --plans 5,15,30

``--calls N`` measures one minimiser call instead: NDOP (no minimisation,
synthetic oracle) certifies N abstract items, then each setting answers once
on the first k of its plans, and the table shows the counterexample size
(pairs of R / prefix length) and the seconds of that call.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from anyorder.batch import task_seed
from anyorder.certify.ndop import certify_ndop
from anyorder.datasets import read_dataset
from anyorder.errors import TimeLimitReached
from anyorder.options import CertifyOptions
from anyorder.oracle.catalogue import default_catalogue, find_container
from anyorder.oracle.items import items_from_json

DATASETS = Path(__file__).resolve().parent.parent / "docs" / "scale" / "datasets"
SETTINGS = ("none", "reversed-edges", "pairs", "prefix")


def run(record, minimize: str, args: argparse.Namespace) -> dict:
    """One NDOP run; a row of counts (``done`` False on a time limit)."""
    items = items_from_json(record.items, str(DATASETS)).items
    box = find_container(default_catalogue(), record.offline_container)
    if args.oracle == "synthetic":
        from anyorder.oracle.synthetic import SyntheticOracle

        oracle = SyntheticOracle(args.keep, seed=task_seed(args.seed, record.id))
    else:
        from anyorder.oracle.planner import HeightmapPlanner

        oracle = HeightmapPlanner()
    classes = None
    if args.classes:
        from anyorder.certify.pipeline import resolve_classes

        classes = resolve_classes(items, "auto")
    start = time.perf_counter()
    try:
        options = CertifyOptions(engine=args.engine, buffer=args.buffer, time_limit=args.time_limit,
                                 max_plans=None, minimize=minimize)
        r = certify_ndop(items, box, oracle, options, classes=classes)
    except TimeLimitReached as exc:
        return {"done": False, "certified": False, **{k: exc.stats.get(k, 0) for k in
                ("rounds", "oracle_calls", "verify_seconds", "oracle_seconds")},
                "seconds": time.perf_counter() - start}
    s = r.stats
    return {"done": True, "certified": r.certified, "rounds": s["rounds"], "oracle_calls": s["oracle_calls"],
            "verify_seconds": s["verify_seconds"], "oracle_seconds": s["oracle_seconds"], "seconds": s["seconds"]}


def single_calls(args: argparse.Namespace, settings: list[str]) -> None:
    """Seconds and counterexample size of one verification per setting, on growing plan sets."""
    from anyorder.certify.coverage import verify_instance
    from anyorder.model import Container, CoverageInstance, Item
    from anyorder.oracle.synthetic import SyntheticOracle

    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(args.calls)]
    counts = [int(x) for x in args.plans.split(",")]
    r = certify_ndop(items, Container("abstract", 1, 1, 1), SyntheticOracle(args.keep, seed=args.seed),
                     CertifyOptions(max_plans=max(counts) + 1))
    ids = tuple(i.id for i in items)
    print(f"{args.calls} items, synthetic oracle keep {args.keep} seed {args.seed}: "
          f"{len(r.plans)} plans{' to certify' if r.certified else ' (capped)'}; "
          "cells: |R| / prefix length / seconds of one call")
    print("| plans | " + " | ".join(settings) + " |")
    print("|---|" + "---|" * len(settings))
    for k in counts:
        if k >= len(r.plans):
            continue
        inst = CoverageInstance(ids, tuple(p.cdg for p in r.plans[:k]))
        cells = []
        for m in settings:
            t0 = time.perf_counter()
            try:
                cx = verify_instance(inst, args.engine, minimize=m, time_limit=args.time_limit).counterexample
            except TimeLimitReached:
                cells.append(f"> {args.time_limit:g} s")
                continue
            cells.append(f"{len(cx.precedences)} / {len(cx.prefix)} / {time.perf_counter() - t0:.2f}")
        print(f"| {k} | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--category", default="5", help="dataset: 5, 10, 2-5, 10-two-class")
    parser.add_argument("--sets", type=int, default=20)
    parser.add_argument("--ids", default="", help="comma-separated set ids instead of the first --sets")
    parser.add_argument("--oracle", choices=("synthetic", "heightmap"), default="synthetic")
    parser.add_argument("--keep", type=float, default=0.5, help="synthetic oracle keep probability")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engine", default="sat")
    parser.add_argument("--buffer", type=int, default=0)
    parser.add_argument("--classes", action="store_true", help="identical items as classes ('auto')")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--settings", default=",".join(SETTINGS))
    parser.add_argument("--calls", type=int, default=0, metavar="N", help="time single calls on N items instead")
    parser.add_argument("--plans", default="5,15,30,45", help="with --calls: plan counts to time")
    args = parser.parse_args(argv)
    settings = args.settings.split(",")
    if args.calls:
        single_calls(args, settings)
        return 0
    if args.buffer or args.classes:
        settings = [m for m in settings if m in ("none", "prefix")]
    records = read_dataset(DATASETS / f"{args.category}.jsonl")
    wanted = [x for x in args.ids.split(",") if x]
    records = [r for r in records if r.id in wanted] if wanted else records[: args.sets]
    rows = {m: [] for m in settings}
    for i, record in enumerate(records):
        # rotate the settings: the first run of a set warms up mesh loading and caches
        for m in settings[i % len(settings):] + settings[: i % len(settings)]:
            rows[m].append({**run(record, m, args), "index": i})
            row = rows[m][-1]
            print(f"{record.id} {m}: done {row['done']} certified {row['certified']} rounds {row['rounds']} "
                  f"calls {row['oracle_calls']} seconds {row['seconds']:.2f}", file=sys.stderr, flush=True)
    rows = {m: sorted(rows[m], key=lambda r: r["index"]) for m in settings}
    finished = [i for i in range(len(records)) if all(rows[m][i]["done"] for m in settings)]
    print(f"category {args.category}, {len(records)} sets" + (f" ({args.ids})" if wanted else "")
          + f", oracle {args.oracle}"
          + (f" (keep {args.keep})" if args.oracle == "synthetic" else "")
          + f", engine {args.engine}, buffer {args.buffer}, classes {args.classes}, "
          f"limit {args.time_limit:g} s; sums over the {len(finished)} sets every setting finished")
    print("| --minimize | certified | timed out | rounds | planner calls | verify s | planner s | total s |")
    print("|---|---|---|---|---|---|---|---|")
    base = None
    for m in settings:
        done = [rows[m][i] for i in finished]
        rounds = sum(r["rounds"] for r in done)
        calls = sum(r["oracle_calls"] for r in done)
        base = base or (rounds, calls)
        print(f"| {m} | {sum(r['certified'] for r in rows[m])} | {sum(not r['done'] for r in rows[m])} | "
              f"{rounds} ({rounds / max(base[0], 1):.2f}) | {calls} ({calls / max(base[1], 1):.2f}) | "
              f"{sum(r['verify_seconds'] for r in done):.2f} | {sum(r['oracle_seconds'] for r in done):.2f} | "
              f"{sum(r['seconds'] for r in done):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
