"""10-item QOP with two source trees side by side: ``anyorder batch`` per chunk of sets, the trees in turn.

``run``    certify the chosen sets of a dataset with ``anyorder batch --mode qop`` (shipping box, ``--cpu-limit``
           CPU seconds per set, ``--workers 1``, ``nice -n 10``), once with each tree (``--old-src``, ``--new-src``),
           a chunk of ``--chunk`` sets at a time, the two trees going first in turn, one process at a time; rows to
           ``OUT/old.jsonl`` and ``OUT/new.jsonl``, certificates to ``OUT/old-certs``, ``OUT/new-certs``, a log of
           start and end times with the load average to ``OUT/log.txt``.  Rerunning skips the sets done.
``check``  ``anyorder check`` (with the tree on ``PYTHONPATH``) of every certificate in ``OUT/new-certs``, one at a
           time; the verdict and the CPU seconds of the process (user + sys) to ``OUT/checks.jsonl``.
``table``  the markdown table of the two runs (status, CPU seconds, planner calls, distinct / tree nodes).

Usage::

    python benchmarks/qop_side_by_side.py run docs/scale/datasets/10.jsonl --old-src /tmp/old/src \\
        --new-src src --ids 10-0007 10-0016 -o /tmp/qop-side
    PYTHONPATH=src python benchmarks/qop_side_by_side.py check -o /tmp/qop-side
    python benchmarks/qop_side_by_side.py table -o /tmp/qop-side
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

PYTHON = sys.executable


def _status(row: dict) -> str:
    """certified, refuted, capped, offline-failed or timeout."""
    if row.get("certified"):
        return "certified"
    if row.get("attempts"):
        last = row["attempts"][-1][1]
        return "refuted" if last == "not-certified" else last
    return "timeout" if row.get("timed_out") else (row.get("error") or "failed")


def _rows(path: Path) -> dict[str, dict]:
    return {r["id"]: r for r in map(json.loads, path.read_text().splitlines())} if path.exists() else {}


def run(args: argparse.Namespace) -> None:
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    records = {json.loads(line)["id"]: line for line in Path(args.dataset).read_text().splitlines() if line.strip()}
    ids = args.ids or list(records)
    unknown = [i for i in ids if i not in records]
    if unknown:
        sys.exit(f"sets not in {args.dataset}: {', '.join(unknown)}")
    trees = {"old": Path(args.old_src).resolve(), "new": Path(args.new_src).resolve()}
    for k in range(0, len(ids), args.chunk):
        chunk = ids[k: k + args.chunk]
        dataset = out / f"chunk-{k // args.chunk}.jsonl"
        dataset.write_text("".join(records[i] + "\n" for i in chunk))
        order = ("old", "new") if (k // args.chunk) % 2 == 0 else ("new", "old")
        for side in order:
            if all(i in _rows(out / f"{side}.jsonl") for i in chunk):
                continue
            with open(out / "log.txt", "a") as log:
                log.write(f"{time.strftime('%H:%M:%S', time.gmtime())} {dataset.name} {side} start "
                          f"{os.getloadavg()[0]:.2f}\n")
            env = {**os.environ, "PYTHONPATH": str(trees[side])}
            subprocess.run(["nice", "-n", "10", PYTHON, "-m", "anyorder", "batch", str(dataset), "--mode", "qop",
                            "--container", "shipping-box", "--cpu-limit", str(args.cpu_limit), "--workers", "1",
                            "--quiet", "-o", str(out / f"{side}.jsonl"), "--certificates", str(out / f"{side}-certs")],
                           env=env, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            with open(out / "log.txt", "a") as log:
                log.write(f"{time.strftime('%H:%M:%S', time.gmtime())} {dataset.name} {side} end "
                          f"{os.getloadavg()[0]:.2f}\n")


def check(args: argparse.Namespace) -> None:
    out = Path(args.output)
    done = _rows(out / "checks.jsonl")
    for cert in sorted((out / "new-certs").glob("*.json")):
        if cert.name.endswith(".attempt.json") or cert.stem in done:
            continue
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(["nice", "-n", "10", PYTHON, "-m", "anyorder", "check", str(cert)],
                              capture_output=True, text=True, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        line = (proc.stdout.strip().splitlines() or [proc.stderr.strip()])[0]
        with open(out / "checks.jsonl", "a") as fh:
            fh.write(json.dumps({"id": cert.stem, "valid": proc.returncode == 0, "verdict": line,
                                 "cpu_seconds": round(cpu, 2), "bytes": cert.stat().st_size}) + "\n")


def table(args: argparse.Namespace) -> None:
    out = Path(args.output)
    old, new, checks = _rows(out / "old.jsonl"), _rows(out / "new.jsonl"), _rows(out / "checks.jsonl")
    print("| set | old | CPU s | planner calls | new | CPU s | planner calls | nodes (distinct / tree) | check |")
    print("|---|---|---:|---:|---|---:|---:|---:|---|")
    for i in sorted(set(old) | set(new)):
        cells = [i]
        for side, rows in (("old", old), ("new", new)):
            r = rows.get(i)
            if r is None:
                cells += ["", "", ""]
                continue
            cells += [_status(r), f"{r['cpu_seconds']:.1f}" if r.get("cpu_seconds") is not None else "",
                      str(r.get("oracle_calls"))]
        r = new.get(i) or {}
        nodes, verdict = "", ""
        if r.get("certified") and r.get("certificate") and Path(r["certificate"]).exists():
            stats = json.loads(Path(r["certificate"]).read_text())["solver"]["stats"]
            nodes = f"{stats['nodes']:,} / {stats.get('tree_nodes', stats['nodes']):,}"
            c = checks.get(i)
            verdict = "" if c is None else f"{'VALID' if c['valid'] else 'rejected'} ({c['cpu_seconds']:.1f} s)"
        print("| " + " | ".join(cells + [nodes, verdict]) + " |")
    for side, rows in (("old", old), ("new", new)):
        counts: dict[str, int] = {}
        for r in rows.values():
            counts[_status(r)] = counts.get(_status(r), 0) + 1
        print(f"\n{side}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run")
    p.add_argument("dataset")
    p.add_argument("--old-src", required=True)
    p.add_argument("--new-src", required=True)
    p.add_argument("--ids", nargs="*")
    p.add_argument("--chunk", type=int, default=4)
    p.add_argument("--cpu-limit", type=float, default=60.0)
    p.add_argument("-o", "--output", required=True)
    for name in ("check", "table"):
        sub.add_parser(name).add_argument("-o", "--output", required=True)
    args = parser.parse_args()
    {"run": run, "check": check, "table": table}[args.command](args)


if __name__ == "__main__":
    main()
