"""The planner before and after, side by side in one run: offline plans with their exact CDG.

Each side runs in its own Python process with its own ``PYTHONPATH`` (a source
tree), on the same sets of ``docs/scale/datasets/10.jsonl`` (or ``5.jsonl``),
in the largest box of the default catalogue.  Item meshes and their rasterised
orientations are prepared before the clock starts (both sides cache them per
process), and so are numba's compiled loops where the tree has them; each
planner call is then timed in wall-clock and in process CPU seconds (CPU time
is what other programs on a shared machine do not inflate).

Usage::

    python benchmarks/planner_speed.py --old /tmp/old/src --new src --sets 10:0-9 [--profile OUT] [--reference TREE]

prints a table per set and the median speed-up; ``--profile`` also writes the
cProfile top entries of both sides (cumulative time) to OUT.  A plan's digest
covers its order, every pose (translation and rotation, to 1e-6) and its CDG
edges.  ``--reference`` runs a third tree after the two, whose plans the new
ones are compared with and whose CPU seconds are listed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

DATASETS = Path(__file__).resolve().parent.parent / "docs" / "scale" / "datasets"


def worker(category: str, ids: list[int], profile: str | None) -> None:
    """Plan each set (one JSON line per set on stdout); runs inside the tree under test."""
    import cProfile
    import hashlib
    import io
    import pstats
    import time
    import warnings

    from anyorder.datasets import read_dataset
    from anyorder.model import Item, Plan
    from anyorder.oracle.catalogue import default_catalogue
    from anyorder.oracle.items import load_shape
    from anyorder.oracle.planner import HeightmapPlanner

    warnings.simplefilter("ignore", UserWarning)
    box = max(default_catalogue(), key=lambda c: c.cost)
    records = read_dataset(DATASETS / f"{category}.jsonl")
    sets = [[Item(f"i{k}", s) for k, s in enumerate(records[i].items["items"])] for i in ids]
    warm = HeightmapPlanner()
    for items in sets:
        for item in items:
            warm._orientations(load_shape(item))
    try:  # numba's loops compiled or loaded from its disk cache before the clock, as a batch does
        from anyorder.oracle.triangle_grid import compile_kernels
    except ImportError:  # a tree from before the compiled loops
        pass
    else:
        compile_kernels()
    profiler = cProfile.Profile() if profile else None
    for index, items in zip(ids, sets):
        planner = HeightmapPlanner()
        cdg_cpu = [0.0]
        exact = planner._cdg

        def timed_cdg(pile, exact=exact, cdg_cpu=cdg_cpu):  # the whole CDG step in CPU seconds, on both sides
            began = time.process_time()
            try:
                return exact(pile)
            finally:
                cdg_cpu[0] += time.process_time() - began

        planner._cdg = timed_cdg
        wall, cpu = time.perf_counter(), time.process_time()
        if profiler:
            profiler.enable()
        result = planner.plan(items, box)
        if profiler:
            profiler.disable()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        cdg = planner.stats.get("cdg", {})
        digest = None
        if isinstance(result, Plan):
            text = json.dumps([list(result.order), [[round(x, 6) for x in result.poses[v].translation]
                                                    for v in result.order], sorted(result.cdg.edges)])
            text += json.dumps([[[round(x, 6) for x in row] for row in result.poses[v].rotation]
                                for v in result.order])  # the whole pose: rotations to 1e-6 too
            digest = hashlib.sha256(text.encode()).hexdigest()[:12]
        print(json.dumps({"set": records[index].id, "packed": isinstance(result, Plan), "wall": wall, "cpu": cpu,
                          "plan": digest, "cdg_cpu": cdg_cpu[0],
                          "reason": None if isinstance(result, Plan) else result.reason,
                          "cdg_seconds": cdg.get("seconds"), "solves": cdg.get("equilibrium_solves"),
                          "rejections": planner.stats.get("rejections"),
                          "edges": len(result.cdg.edges) if isinstance(result, Plan) else None}), flush=True)
    if profiler:
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("cumulative").print_stats(25)
        Path(profile).write_text(out.getvalue())


def _run(tree: str, category: str, ids: list[int], profile: str | None) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    cmd = [sys.executable, __file__, "--worker", category, ",".join(map(str, ids))]
    if profile:
        cmd += ["--profile", profile]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def main(argv: list[str] | None = None) -> int:
    if argv is None and len(sys.argv) > 1 and sys.argv[1] == "--worker":
        profile = sys.argv[sys.argv.index("--profile") + 1] if "--profile" in sys.argv else None
        worker(sys.argv[2], [int(i) for i in sys.argv[3].split(",")], profile)
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="source tree (its src/) of the code before")
    parser.add_argument("--new", required=True, help="source tree of the code now")
    parser.add_argument("--sets", default="10:0-9", help="CATEGORY:FIRST-LAST or CATEGORY:I,J,... (dataset indices)")
    parser.add_argument("--reference", help="a third source tree whose plans the new ones are compared with "
                                            "(when the placement rules changed since --old)")
    parser.add_argument("--profile", help="prefix of the cProfile outputs (PREFIX-old.txt, PREFIX-new.txt)")
    args = parser.parse_args(argv)
    category, span = args.sets.split(":")
    if "-" in span:
        first, last = (int(x) for x in span.split("-"))
        ids = list(range(first, last + 1))
    else:
        ids = [int(x) for x in span.split(",")]
    old = _run(args.old, category, ids, args.profile and f"{args.profile}-old.txt")
    new = _run(args.new, category, ids, args.profile and f"{args.profile}-new.txt")
    reference = _run(args.reference, category, ids, None) if args.reference else old
    extra = " CPU s reference |" if args.reference else ""
    print(f"| set | packed before / now | same plan as {'reference' if args.reference else 'before'} "
          f"| CPU s before |{extra} CPU s now | speed-up | CDG CPU s before | CDG CPU s now | CDG share now |")
    print("|---|---|---|---:|" + ("---:|" if args.reference else "") + "---:|---:|---:|---:|---:|")
    ratios = []
    for a, b, r in zip(old, new, reference):
        ratio = a["cpu"] / max(b["cpu"], 1e-9)
        ratios.append(ratio)
        same = "yes" if r["plan"] == b["plan"] else ("both fail" if not (r["packed"] or b["packed"]) else "no")
        ref = f" {r['cpu']:.2f} |" if args.reference else ""
        print(f"| {a['set']} | {a['packed']} / {b['packed']} | {same} | {a['cpu']:.2f} |{ref} {b['cpu']:.2f} | {ratio:.1f}x "
              f"| {a['cdg_cpu']:.2f} | {b['cdg_cpu']:.2f} | {100 * b['cdg_cpu'] / max(b['cpu'], 1e-9):.0f} % |")
    print(f"median speed-up (CPU) {statistics.median(ratios):.1f}x over {len(ratios)} sets; "
          f"packed before {sum(r['packed'] for r in old)}, now {sum(r['packed'] for r in new)}; "
          f"median CPU s before {statistics.median(r['cpu'] for r in old):.2f}, "
          f"now {statistics.median(r['cpu'] for r in new):.2f}; CDG share of planning CPU: before "
          f"{100 * sum(r['cdg_cpu'] for r in old) / sum(r['cpu'] for r in old):.0f} %, now "
          f"{100 * sum(r['cdg_cpu'] for r in new) / sum(r['cpu'] for r in new):.0f} % (all sets), "
          f"median per set now {statistics.median(100 * r['cdg_cpu'] / max(r['cpu'], 1e-9) for r in new):.0f} %")
    if args.reference:
        print(f"reference: packed {sum(r['packed'] for r in reference)}, median CPU s "
              f"{statistics.median(r['cpu'] for r in reference):.2f}, median speed-up of now over it "
              f"{statistics.median(r['cpu'] / max(b['cpu'], 1e-9) for r, b in zip(reference, new)):.1f}x")
    for b in new:
        if not b["packed"]:
            print(f"{b['set']} now: {b['reason']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
