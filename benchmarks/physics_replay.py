"""Physics replay of planned packings: how many placed items move in pybullet?

Two steps, so that plans from an older planner (another source tree) can be
replayed by the same simulator:

``plan``   plan each item set of a dataset (``anyorder dataset`` lines) offline
           with the planner on ``PYTHONPATH``, in the set's offline container or
           the next larger ones of the default catalogue; one plan line per set.
``replay`` replay each plan line with :func:`anyorder.simulate.simulate_placements`
           (defaults: friction 0.5, 1 ms steps, 1.5 s settling per placement) and
           write one result line per plan; ``--table`` prints a summary of result files.

Usage::

    PYTHONPATH=/tmp/old/src python benchmarks/physics_replay.py plan docs/scale/datasets/5.jsonl --count 30 -o old5.plans
    python benchmarks/physics_replay.py replay old5.plans -o old5.replay
    python benchmarks/physics_replay.py table old5.replay new5.replay

Each step appends and skips the sets already done, so it can be resumed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path


def _done(path: Path) -> set[str]:
    if not path.exists():
        return set()
    return {json.loads(line)["id"] for line in path.read_text().splitlines() if line.strip()}


def plan_sets(dataset: Path, count: int, out: Path) -> None:
    from anyorder.model import Plan
    from anyorder.oracle.catalogue import default_catalogue
    from anyorder.oracle.items import items_from_json, load_shape
    from anyorder.oracle.planner import HeightmapPlanner

    done = _done(out)
    boxes = sorted(default_catalogue(), key=lambda c: (c.cost, c.name))
    lines = [json.loads(line) for line in dataset.read_text().splitlines() if line.strip()][:count]
    for entry in lines:
        if entry["id"] in done:
            continue
        items = items_from_json(entry["items"]).items
        first = next(i for i, c in enumerate(boxes) if c.name == entry["offline_container"])
        row = {"id": entry["id"], "offline_container": entry["offline_container"], "packed": False, "tried": []}
        start = time.perf_counter()
        for container in boxes[first:]:
            planner = HeightmapPlanner()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = planner.plan(items, container)
            row["tried"].append(container.name)
            if isinstance(result, Plan):
                c = container
                row.update(
                    packed=True,
                    container={"name": c.name, "length": c.length, "width": c.width, "height": c.height},
                    order=list(result.order),
                    poses={v: result.poses[v].matrix() for v in result.order},
                    items=[{"id": it.id, "source": it.source, "mass": load_shape(it).mass} for it in items],
                )
                break
            row["reason"] = result.reason
            if container.name == entry["offline_container"]:
                row["reason_offline_container"] = result.reason
        row["seconds"] = round(time.perf_counter() - start, 2)
        with out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(entry["id"], row["packed"], row.get("container", {}).get("name"), row["seconds"], flush=True)


def replay_plans(plans: Path, out: Path) -> None:
    import numpy as np

    from anyorder.model import Container, Item
    from anyorder.oracle.items import load_shape
    from anyorder.simulate import Placement, replay_to_json, simulate_placements

    done = _done(out)
    for line in plans.read_text().splitlines():
        row = json.loads(line)
        if row["id"] in done or not row["packed"]:
            continue
        c = row["container"]
        container = Container(c["name"], c["length"], c["width"], c["height"])
        items = {e["id"]: Item(e["id"], e["source"], mass=e["mass"]) for e in row["items"]}
        placements = []
        for v in row["order"]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                shape = load_shape(items[v])
            placements.append(Placement(v, shape.mesh.vertices, shape.mesh.faces, shape.mass, np.asarray(row["poses"][v])))
        start = time.perf_counter()
        replay = simulate_placements(placements, container)
        doc = replay_to_json(replay, {"id": row["id"], "container": c["name"], "order": row["order"]})
        doc["seconds"] = round(time.perf_counter() - start, 2)
        with out.open("a") as fh:
            fh.write(json.dumps(doc) + "\n")
        print(row["id"], doc["placed"], doc["moved"], doc["seconds"], flush=True)


def table(paths: list[Path]) -> None:
    print("| run | plans | items placed | items moved (> 1 cm or > 10 deg) | stayed | plans with a moved item |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for path in paths:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        placed = sum(r["placed"] for r in rows)
        moved = sum(r["moved"] for r in rows)
        bad = sum(1 for r in rows if r["moved"])
        share = 100.0 * (placed - moved) / placed if placed else float("nan")
        print(f"| {path.name} | {len(rows)} | {placed} | {moved} | {share:.1f} % | {bad} |")
    for path in paths:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        worst = sorted(
            ((m["displacement"], m["rotation_degrees"], r["id"], m["item"], m["moved_at"], m["shape"])
             for r in rows for m in r["items"] if m["moved"]),
            reverse=True,
        )
        print(f"\n{path.name}: moved items, largest displacement first")
        for d, a, set_id, item, at, shape in worst[:20]:
            print(f"  {set_id} {item}: {1000 * d:.1f} mm, {a:.1f} deg, moved when {at} was placed [{shape}]")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    p = sub.add_parser("plan")
    p.add_argument("dataset", type=Path)
    p.add_argument("--count", type=int, default=30)
    p.add_argument("-o", "--output", type=Path, required=True)
    r = sub.add_parser("replay")
    r.add_argument("plans", type=Path)
    r.add_argument("-o", "--output", type=Path, required=True)
    t = sub.add_parser("table")
    t.add_argument("results", type=Path, nargs="+")
    args = parser.parse_args(argv)
    if args.step == "plan":
        plan_sets(args.dataset, args.count, args.output)
    elif args.step == "replay":
        replay_plans(args.plans, args.output)
    else:
        table(args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
