"""Container optimisation's offline checks, box by box, for two source trees side by side.

Container optimisation tries the boxes cheapest first, and each must first pack
offline; the first boxes are the tight ones.  For each set of a dataset this
runs the default catalogue in cost order until a box packs, in each tree in its
own Python process (its own ``PYTHONPATH``), and prints the CPU seconds of
loading the set's shapes (meshes, resting poses: ``$ANYORDER_CACHE`` applies)
and of each box's planner call.

Usage::

    python benchmarks/offline_boxes.py --old /tmp/old/src --new src --sets 10:0,4 [--reference TREE]
        [--dataset-dir docs/scale/datasets]

``--reference`` runs a third tree and says, for each box, whether the new tree's answer is the reference's (the
plan's order, poses to 1e-6 and CDG edges, or the refutation's text).  Each process keeps one planner for all its
sets and boxes, as a batch worker does.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import hashlib, json, sys, time, warnings
import numpy as np
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.items import items_from_json, load_shape
from anyorder.oracle.planner import HeightmapPlanner

dataset, ids = sys.argv[1], sys.argv[2].split(",")
records = {r["id"]: r for r in map(json.loads, open(dataset))}
planner = HeightmapPlanner()
boxes = sorted(default_catalogue(), key=lambda c: (c.cost, c.name))
planner.plan(items_from_json({"items": ["box:0.1,0.1,0.1"]}).items, boxes[-1])  # imports and first grids
for set_id in ids:
    items = items_from_json(records[set_id]["items"]).items
    start = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for item in items:
            load_shape(item)
    print(json.dumps({"id": set_id, "box": "(shapes)", "cpu": time.process_time() - start}), flush=True)
    for box in boxes:
        start = time.process_time()
        result = planner.plan(items, box)
        packed = not hasattr(result, "reason")
        if packed:  # order, every pose (to 1e-6), CDG edges
            answer = json.dumps([list(result.order), [[round(float(x), 6) for x in result.poses[v].translation]
                                 + [round(float(x), 6) for x in np.ravel(result.poses[v].rotation)]
                                 for v in result.order], sorted(map(list, result.cdg.edges))])
        else:
            answer = result.reason
        print(json.dumps({"id": set_id, "box": box.name, "cpu": time.process_time() - start, "packed": packed,
                          "answer": hashlib.sha256(answer.encode()).hexdigest()[:12]}), flush=True)
        if packed:
            break
"""


def run_side(tree: str, dataset: Path, ids: list[str]) -> dict[tuple[str, str], dict]:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    done = subprocess.run([sys.executable, "-c", _CHILD, str(dataset), ",".join(ids)], env=env, check=True,
                          capture_output=True, text=True)
    rows = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    return {(r["id"], r["box"]): r for r in rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", required=True, help="source tree (its src/) of the code before")
    parser.add_argument("--new", required=True, help="source tree of the code now")
    parser.add_argument("--reference", help="a third tree, run after the two, whose answers the new ones are "
                                            "compared with (a plan's order, poses to 1e-6 and CDG edges, or the "
                                            "refutation's text)")
    parser.add_argument("--sets", default="10:0,4", help="CATEGORY:I,J,... (dataset indices)")
    parser.add_argument("--dataset-dir", default="docs/scale/datasets", type=Path)
    args = parser.parse_args()
    category, _, indices = args.sets.partition(":")
    ids = [f"{category}-{int(k):04d}" for k in indices.split(",")]
    dataset = args.dataset_dir / f"{category}.jsonl"
    sides = [run_side(args.old, dataset, ids), run_side(args.new, dataset, ids)]
    if args.reference:
        sides.insert(1, run_side(args.reference, dataset, ids))
    old, new = sides[0], sides[-1]
    names = ["before", "reference", "now"] if args.reference else ["before", "now"]
    head = [f"{name}: CPU s" for name in names] + ["before / now"]
    if args.reference:
        head += ["reference / now", "same answer as reference"]
    print("| set | step | " + " | ".join(head) + " |")
    print("|---|---|" + "---:|" * (len(head) - (1 if args.reference else 0)) + ("---|" if args.reference else ""))
    keys = list(old) + [k for k in new if k not in old]  # each side lists its steps in the order it ran them
    totals = [0.0] * len(sides)
    for key in sorted(keys, key=lambda k: (k[0], keys.index(k))):
        rows = [side.get(key) for side in sides]
        cells = []
        for k, row in enumerate(rows):
            cells.append("-" if row is None else f"{row['cpu']:.2f}" + ("" if row.get("packed", True) else " (refuted)"))
            totals[k] += 0.0 if row is None or key[1] == "(shapes)" else row["cpu"]
        b = rows[-1]
        for a in [rows[0]] + ([rows[1]] if args.reference else []):
            cells.append(f"{a['cpu'] / b['cpu']:.2f}" if a and b and b["cpu"] > 0.05 else "-")
        if args.reference:
            ref = rows[1]
            same = "-" if key[1] == "(shapes)" else (
                "yes" if ref and b and ref.get("answer") == b.get("answer") else "**no**")
            cells.append(same)
        print(f"| {key[0]} | {key[1]} | " + " | ".join(cells) + " |")
    print("planner calls, CPU s in all: " + ", ".join(f"{n} {t:.2f}" for n, t in zip(names, totals)))


if __name__ == "__main__":
    main()
