"""Container optimisation's offline checks, box by box, for two source trees side by side.

Container optimisation tries the boxes cheapest first, and each must first pack
offline; the first boxes are the tight ones.  For each set of a dataset this
runs the default catalogue in cost order until a box packs, in each tree in its
own Python process (its own ``PYTHONPATH``), and prints the CPU seconds of
loading the set's shapes (meshes, resting poses: ``$ANYORDER_CACHE`` applies)
and of each box's planner call.

Usage::

    python benchmarks/offline_boxes.py --old /tmp/old/src --new src --sets 10:0,4 [--dataset-dir docs/scale/datasets]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import json, sys, time, warnings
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
        print(json.dumps({"id": set_id, "box": box.name, "cpu": time.process_time() - start, "packed": packed}),
              flush=True)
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
    parser.add_argument("--sets", default="10:0,4", help="CATEGORY:I,J,... (dataset indices)")
    parser.add_argument("--dataset-dir", default="docs/scale/datasets", type=Path)
    args = parser.parse_args()
    category, _, indices = args.sets.partition(":")
    ids = [f"{category}-{int(k):04d}" for k in indices.split(",")]
    dataset = args.dataset_dir / f"{category}.jsonl"
    old, new = run_side(args.old, dataset, ids), run_side(args.new, dataset, ids)
    print("| set | step | before: CPU s | now: CPU s | before / now |")
    print("|---|---|---:|---:|---:|")
    keys = list(old) + [k for k in new if k not in old]  # each side lists its steps in the order it ran them
    for key in sorted(keys, key=lambda k: (k[0], keys.index(k))):
        a, b = old.get(key), new.get(key)
        cells = []
        for side in (a, b):
            cells.append("-" if side is None else f"{side['cpu']:.2f}" + ("" if side.get("packed", True) else " (refuted)"))
        ratio = f"{a['cpu'] / b['cpu']:.2f}" if a and b and b["cpu"] > 0.05 else "-"
        print(f"| {key[0]} | {key[1]} | {cells[0]} | {cells[1]} | {ratio} |")


if __name__ == "__main__":
    main()
