"""Physics replay of planned packings: how many placed items move in pybullet?

Two steps, so that plans from an older planner (another source tree) can be
replayed by the same simulator:

``plan``   plan each item set of a dataset (``anyorder dataset`` lines) offline
           with the planner on ``PYTHONPATH``, in the set's offline container or
           the next larger ones of the default catalogue; one plan line per set (with
           its CPU seconds and rejections by check); ``--before FILE --before-count K``
           plans the first K sets also without the balance on the points that touch,
           in the same process, for a side-by-side cost.
``compare`` plan the same sets with the planner on ``PYTHONPATH`` and, set by set,
           with another source tree (``--base-src``) into ``--before``: two planning
           processes fed one set at a time, only one of them at work, the two going
           first in turn (the one second finds the set's meshes in the disk cache), so
           that the CPU seconds of both stand side by side under the same load.
``certify`` certify each set of a dataset (NDOP, in the container the results file
           ``--results`` (default ``docs/scale/ndop.jsonl``) certified it in, with its
           category's time limit there as CPU seconds of the process, so that the
           machine's load does not decide: 120 s for up to 5 items, 45 s for 10) with
           the planner on ``PYTHONPATH``; certificates go to ``CERTS/ID.json``, one line
           per set to ``CERTS/certified.jsonl``.
``replay`` replay each plan line with :func:`anyorder.simulate.simulate_placements`
           (defaults: friction 0.5, 1 ms steps, 1.5 s settling per placement) and
           write one result line per plan; given a ``certified.jsonl``, replay every
           plan of each certificate and ``--orders N`` random arrival orders (seeded
           by the set's id) through it, as ``anyorder pack`` places them.
``table``  print a summary of result files.

Usage::

    PYTHONPATH=/tmp/old/src python benchmarks/physics_replay.py plan docs/scale/datasets/5.jsonl --count 30 -o old5.plans
    python benchmarks/physics_replay.py replay old5.plans -o old5.replay
    python benchmarks/physics_replay.py table old5.replay new5.replay
    PYTHONPATH=/tmp/old/src python benchmarks/physics_replay.py certify docs/scale/datasets/5.jsonl --count 10 -o old5-certs
    python benchmarks/physics_replay.py replay old5-certs/certified.jsonl --orders 20 --order-sets 5 -o old5-certs.replay

Each step appends and skips the work already done (sets, plans, orders), so it can be resumed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path


def _done(path: Path) -> set[str]:
    """The keys of the lines already written (a line's ``key``, else its ``id``)."""
    if not path.exists():
        return set()
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {row.get("key", row["id"]) for row in rows}


def _append(out: Path, row: dict) -> None:
    with out.open("a") as fh:
        fh.write(json.dumps(row) + "\n")


TIME_LIMITS = {"2-5": 120.0, "5": 120.0, "10": 45.0}  # docs/scale's NDOP limits per set (here CPU seconds)


def certify_sets(dataset: Path, count: int, results: Path, folder: Path, ids: list[str] | None = None) -> None:
    """NDOP-certify the first ``count`` sets that ``results`` certified, each in the container it was certified in."""
    from anyorder import certify_items
    from anyorder.batch import cpu_limit
    from anyorder.errors import TimeLimitReached
    from anyorder.oracle.items import items_from_json

    folder.mkdir(parents=True, exist_ok=True)
    index = folder / "certified.jsonl"
    done = _done(index)
    certified = {r["id"]: r for r in map(json.loads, results.read_text().splitlines()) if r.get("certified")}
    lines = [json.loads(line) for line in dataset.read_text().splitlines() if line.strip()]
    chosen = [e for e in lines if e["id"] in certified and (ids is None or e["id"] in ids)][:count]
    for entry in chosen:
        if entry["id"] in done:
            continue
        known = certified[entry["id"]]
        limit = TIME_LIMITS[entry["category"]]
        items = items_from_json(entry["items"])
        start = time.process_time()
        try:
            with warnings.catch_warnings(), cpu_limit(limit):
                warnings.simplefilter("ignore")
                result = certify_items(items, container=known["container"], mode="ndop")
        except TimeLimitReached:
            result = None
        row = {"id": entry["id"], "container": known["container"], "cpu_limit": limit,
               "certified": bool(result and result.certified), "timed_out": result is None or result.timed_out,
               "cpu_seconds": round(time.process_time() - start, 2)}
        if result is not None and result.certified:
            path = folder / f"{entry['id']}.json"
            result.certificate.save(path)
            row.update(certificate=path.name, plans=len(result.certificate.document["plans"]))
        _append(index, row)
        print(entry["id"], row["certified"], row.get("plans"), row["cpu_seconds"], flush=True)


def plan_sets(dataset: Path, count: int, out: Path, before: Path | None = None, before_count: int = 0) -> None:
    """Plan the first ``count`` sets into ``out``; with ``before``, the first ``before_count`` of them are planned
    first without the balance on the points that touch (``touching_balance=False``, the planner before it) into
    ``before``, in the same process, so that the CPU seconds of both stand side by side (the one planned second
    finds the set's shapes and maps in memory, so the two go first in turn: ``before`` first on even sets)."""
    lines = [json.loads(line) for line in dataset.read_text().splitlines() if line.strip()][:count]
    for k, entry in enumerate(lines):
        if before is not None and k < before_count and k % 2 == 0:
            _plan_set(entry, before, touching_balance=False)
        _plan_set(entry, out)
        if before is not None and k < before_count and k % 2 == 1:
            _plan_set(entry, before, touching_balance=False)


def compare_sets(dataset: Path, count: int, out: Path, before: Path, base_src: Path) -> None:
    """Plan the first ``count`` sets with this tree's planner into ``out`` and with ``base_src``'s into ``before``,
    set by set in two long-lived processes (``serve``), one at work at a time, going first in turn."""
    import os
    import subprocess

    lines = [json.loads(line) for line in dataset.read_text().splitlines() if line.strip()][:count]
    here = os.environ.get("PYTHONPATH", "")
    workers = []
    for path, src in ((out, here), (before, str(base_src))):
        env = dict(os.environ, PYTHONPATH=src)
        workers.append(subprocess.Popen([sys.executable, __file__, "serve", "-o", str(path)], env=env,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
    try:
        for k, entry in enumerate(lines):
            for worker in (workers if k % 2 == 0 else workers[::-1]):
                worker.stdin.write(json.dumps(entry) + "\n")
                worker.stdin.flush()
                print(("new  " if worker is workers[0] else "base ") + worker.stdout.readline().strip(), flush=True)
    finally:
        for worker in workers:
            worker.stdin.close()
            worker.wait()


def serve(out: Path) -> None:
    """Plan each set given as a JSON line on standard input into ``out``; answer each with one line."""
    for line in sys.stdin:
        entry = json.loads(line)
        _plan_set(entry, out, quiet=True)
        row = next((r for r in map(json.loads, out.read_text().splitlines()) if r["id"] == entry["id"]), {})
        print(entry["id"], row.get("packed"), row.get("container", {}).get("name"), row.get("cpu_seconds"),
              flush=True)


def _plan_set(entry: dict, out: Path, touching_balance: bool = True, quiet: bool = False) -> None:
    """One set: its offline container or the next larger ones of the default catalogue, until one packs."""
    from anyorder.model import Plan
    from anyorder.oracle.catalogue import default_catalogue
    from anyorder.oracle.items import items_from_json, load_shape
    from anyorder.oracle.planner import HeightmapPlanner

    if entry["id"] in _done(out):
        return
    boxes = sorted(default_catalogue(), key=lambda c: (c.cost, c.name))
    items = items_from_json(entry["items"]).items
    first = next(i for i, c in enumerate(boxes) if c.name == entry["offline_container"])
    row = {"id": entry["id"], "offline_container": entry["offline_container"], "packed": False, "tried": []}
    start, cpu = time.perf_counter(), time.process_time()
    rejections: dict[str, int] = {}
    for container in boxes[first:]:
        # an older planner (another tree on PYTHONPATH) knows no touching_balance: it is asked for only when off
        planner = HeightmapPlanner() if touching_balance else HeightmapPlanner(touching_balance=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = planner.plan(items, container)
        for check, n in planner.stats.get("rejections", {}).items():
            rejections[check] = rejections.get(check, 0) + n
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
    row["cpu_seconds"] = round(time.process_time() - cpu, 2)
    row["rejections"] = rejections
    row["src"] = str(Path(sys.modules[HeightmapPlanner.__module__].__file__).resolve().parents[2])
    _append(out, row)
    if not quiet:
        print(entry["id"], row["packed"], row.get("container", {}).get("name"), row["cpu_seconds"], flush=True)


def _replay_one(placements, container, out: Path, row: dict) -> None:
    from anyorder.simulate import replay_to_json, simulate_placements

    start = time.process_time()
    doc = replay_to_json(simulate_placements(placements, container), row)
    doc["cpu_seconds"] = round(time.process_time() - start, 2)
    _append(out, doc)
    print(row.get("key", row["id"]), doc["placed"], doc["moved"], doc["cpu_seconds"], flush=True)


def _plan_placements(row: dict):
    import numpy as np

    from anyorder.model import Container, Item
    from anyorder.oracle.items import load_shape
    from anyorder.simulate import Placement

    c = row["container"]
    container = Container(c["name"], c["length"], c["width"], c["height"])
    items = {e["id"]: Item(e["id"], e["source"], mass=e["mass"]) for e in row["items"]}
    placements = []
    for v in row["order"]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            shape = load_shape(items[v])
        placements.append(Placement(v, shape.mesh.vertices, shape.mesh.faces, shape.mass, np.asarray(row["poses"][v])))
    return container, placements


def arrival_orders(items: list[str], count: int, seed: str) -> list[list[str]]:
    """``count`` random arrival orders of ``items``, the same for the same seed text."""
    import hashlib
    import random

    rng = random.Random(int(hashlib.sha256(seed.encode()).hexdigest()[:16], 16))
    return [rng.sample(items, len(items)) for _ in range(count)]


def replay_plans(plans: Path, out: Path, orders: int = 0, order_sets: int | None = None,
                 ids: list[str] | None = None) -> None:
    """Replay a plans file (``plan``) or a certificates index (``certify``), skipping what ``out`` holds.

    Each certificate: every plan, then ``orders`` random arrival orders (only for
    the first ``order_sets`` certificates, when given).  With ``ids``, only those sets.
    """
    from anyorder.proofs.certificate import load_certificate
    from anyorder.simulate import certificate_replays

    done = _done(out)
    certificates = 0
    for line in plans.read_text().splitlines():
        row = json.loads(line)
        if ids is not None and row["id"] not in ids:
            continue
        if "certificate" not in row and "certified" not in row:  # a plan line
            if row["id"] not in done and row["packed"]:
                container, placements = _plan_placements(row)
                _replay_one(placements, container, out, {"id": row["id"], "container": container.name,
                                                          "order": row["order"]})
            continue
        if not row.get("certified"):
            continue
        certificates += 1
        data = load_certificate(plans.parent / row["certificate"])
        jobs: list[tuple[str, list[str] | None]] = [(f"{row['id']}/plans", None)]
        items = [str(i["id"]) for i in data["items"]]
        if order_sets is None or certificates <= order_sets:
            jobs += [(f"{row['id']}/order/{k}", o) for k, o in enumerate(arrival_orders(items, orders, row["id"]))]
        for key, order in jobs:
            if key in done:
                continue
            container, replays, _ = certificate_replays(data, plans.parent, order)
            for label, placements in replays:
                sub = key if order is not None else f"{key}/{label['plan']}"
                if sub in done:
                    continue
                kind = "order" if order is not None else "plan"
                _replay_one(placements, container, out, {"id": row["id"], "key": sub, "kind": kind,
                                                         "container": container.name, **label})


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def table(paths: list[Path]) -> None:
    """Per results file and kind of replay (plans, arrival orders): items placed, moved, and the worst moved items."""
    print("| run | replays | items placed | moved (> 1 cm or > 10 deg) | of them > 1 cm | follow-on | stayed "
          "| replays with a moved item |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for path in paths:
        rows = _rows(path)
        for kind in ("plan", "order"):
            part = [r for r in rows if r.get("kind", "plan") == kind]
            if not part:
                continue
            moved = [m for r in part for m in r["items"] if m["moved"]]
            placed = sum(r["placed"] for r in part)
            far = sum(1 for m in moved if m["displacement"] > 0.01)
            follow = sum(1 for m in moved if m["moved_at"] != m["item"])
            share = 100.0 * (placed - len(moved)) / placed if placed else float("nan")
            name = path.name if kind == "plan" else f"{path.name}, arrival orders"
            print(f"| {name} | {len(part)} | {placed} | {len(moved)} | {far} | {follow} | {share:.1f} % "
                  f"| {sum(1 for r in part if r['moved'])} |")
    for path in paths:
        worst = sorted(
            ((m["displacement"], m["rotation_degrees"], r.get("key", r["id"]), m["item"], m["moved_at"], m["shape"],
              m.get("overlap", 0.0))
             for r in _rows(path) for m in r["items"] if m["moved"]),
            reverse=True,
        )
        print(f"\n{path.name}: moved items, largest displacement first")
        for d, a, key, item, at, shape, overlap in worst[:30]:
            print(f"  {key} {item}: {1000 * d:.1f} mm, {a:.1f} deg, moved when {at} was placed [{shape}], "
                  f"overlap when placed {1000 * overlap:.2f} mm")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    p = sub.add_parser("plan")
    p.add_argument("dataset", type=Path)
    p.add_argument("--count", type=int, default=30)
    p.add_argument("-o", "--output", type=Path, required=True)
    p.add_argument("--before", type=Path, default=None,
                   help="also plan without the balance on the points that touch, into this file, set by set")
    p.add_argument("--before-count", type=int, default=0, help="... for the first this many sets")
    q = sub.add_parser("compare")
    q.add_argument("dataset", type=Path)
    q.add_argument("--count", type=int, default=30)
    q.add_argument("-o", "--output", type=Path, required=True)
    q.add_argument("--before", type=Path, required=True, help="the plans of the other tree's planner")
    q.add_argument("--base-src", type=Path, required=True, help="the other tree's src folder")
    v = sub.add_parser("serve")
    v.add_argument("-o", "--output", type=Path, required=True)
    c = sub.add_parser("certify")
    c.add_argument("dataset", type=Path)
    c.add_argument("--count", type=int, default=10)
    c.add_argument("--ids", default=None, help="comma-separated set ids (default: the first certified ones)")
    c.add_argument("--results", type=Path, default=Path("docs/scale/ndop.jsonl"))
    c.add_argument("-o", "--output", type=Path, required=True, help="folder for the certificates")
    r = sub.add_parser("replay")
    r.add_argument("plans", type=Path, help="plans file (plan) or certified.jsonl (certify)")
    r.add_argument("--orders", type=int, default=0, help="random arrival orders per certificate")
    r.add_argument("--order-sets", type=int, default=None, help="... only for the first this many certificates")
    r.add_argument("--ids", default=None, help="comma-separated set ids (default: every line)")
    r.add_argument("-o", "--output", type=Path, required=True)
    t = sub.add_parser("table")
    t.add_argument("results", type=Path, nargs="+")
    args = parser.parse_args(argv)
    if args.step == "plan":
        plan_sets(args.dataset, args.count, args.output, args.before, args.before_count)
    elif args.step == "compare":
        compare_sets(args.dataset, args.count, args.output, args.before, args.base_src)
    elif args.step == "serve":
        serve(args.output)
    elif args.step == "certify":
        ids = None if args.ids is None else args.ids.split(",")
        certify_sets(args.dataset, args.count, args.results, args.output, ids)
    elif args.step == "replay":
        replay_plans(args.plans, args.output, args.orders, args.order_sets,
                     None if args.ids is None else args.ids.split(","))
    else:
        table(args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
