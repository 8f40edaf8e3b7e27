"""Container optimisation before and after, side by side in one run: NDOP over the catalogue, set by set.

For each set of ``docs/scale/datasets/10.jsonl`` (or another dataset), the old
tree and then the new one each run ``python -m anyorder batch`` on a file
holding that one set (``--workers 1 --cpu-limit S``, cheapest box first, the
default catalogue and planner), each in its own process with its own
``PYTHONPATH``; only one runs at a time, and the two alternate set by set, so a
change in the machine's load falls on both.  CPU seconds are those of the
process doing the work (the batch row's ``cpu_seconds``).

Usage::

    python benchmarks/container_speed.py --old /tmp/old/src --new src --sets 0-19 [--cpu-limit 60] [-o rows.jsonl]

prints one row per set (outcome, box, CPU seconds, planner calls, plans, both
sides), the certified counts and the mean CPU seconds; where both certified, it
also says whether the certificates' plans (orders, poses and CDGs) are the same.
``-o`` keeps every row (``side``: ``old`` or ``new``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATASETS = ROOT / "docs" / "scale" / "datasets"


def parse_sets(text: str) -> list[int]:
    """``"0-19"`` or ``"0,3,5-7"`` -> the indices.

    Examples
    --------
    >>> parse_sets("0,3,5-7")
    [0, 3, 5, 6, 7]
    """
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def run_side(src: str, record_line: str, cpu_limit: float, folder: Path, side: str) -> dict:
    """One set in one tree: the batch row, with the certificate's plans (or None) under ``"plans"``."""
    one = folder / f"{side}.jsonl"
    one.write_text(record_line)
    out, certs = folder / f"{side}-rows.jsonl", folder / f"{side}-certs"
    env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()))
    cmd = [sys.executable, "-m", "anyorder", "batch", str(one), "--workers", "1", "--cpu-limit", str(cpu_limit),
           "-o", str(out), "--certificates", str(certs), "--quiet"]
    subprocess.run(cmd, env=env, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    row = json.loads(out.read_text().splitlines()[-1])
    cert = certs / f"{row['id']}.json"
    row["plans"] = json.loads(cert.read_text()).get("plans") if cert.exists() else None
    return row


def outcome(row: dict) -> str:
    if row.get("error"):
        return "error"
    if row["certified"]:
        return row["container"]
    return "timeout" if row["timed_out"] else "not certified"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", required=True, help="source tree (its src folder) before the change")
    parser.add_argument("--new", required=True, help="source tree after it")
    parser.add_argument("--dataset", default=str(DATASETS / "10.jsonl"))
    parser.add_argument("--sets", default="0-19", help="indices into the dataset, e.g. 0-19 or 0,2,5-9")
    parser.add_argument("--cpu-limit", type=float, default=60.0)
    parser.add_argument("-o", "--output", default=None, help="write every row here (JSON lines)")
    args = parser.parse_args(argv)
    lines = [ln for ln in Path(args.dataset).read_text().splitlines() if ln.strip()]
    rows: list[tuple[dict, dict]] = []
    keep = open(args.output, "w") if args.output else None
    print("| set | old | CPU s | calls | new | CPU s | calls | new / old CPU | same plans |")
    print("|---|---|---:|---:|---|---:|---:|---:|---|")
    for index in parse_sets(args.sets):
        with tempfile.TemporaryDirectory() as tmp:
            old = run_side(args.old, lines[index] + "\n", args.cpu_limit, Path(tmp), "old")
            new = run_side(args.new, lines[index] + "\n", args.cpu_limit, Path(tmp), "new")
        rows.append((old, new))
        if keep:
            for side, row in (("old", old), ("new", new)):
                keep.write(json.dumps({"side": side, **{k: v for k, v in row.items() if k != "plans"}}) + "\n")
            keep.flush()
        same = "" if old["plans"] is None or new["plans"] is None else ("yes" if old["plans"] == new["plans"] else "NO")
        print(f"| {old['id']} | {outcome(old)} | {old['cpu_seconds']:.1f} | {old['oracle_calls']} | {outcome(new)} | "
              f"{new['cpu_seconds']:.1f} | {new['oracle_calls']} | {new['cpu_seconds'] / old['cpu_seconds']:.2f} | "
              f"{same} |", flush=True)
    if keep:
        keep.close()
    for side, k in (("old", 0), ("new", 1)):
        done = [pair[k] for pair in rows if pair[k]["certified"]]
        mean = sum(r["cpu_seconds"] for r in done) / len(done) if done else float("nan")
        total = sum(pair[k]["cpu_seconds"] for pair in rows)
        print(f"{side}: {len(done)} of {len(rows)} certified, mean {mean:.1f} CPU s over the certified, "
              f"{total / len(rows):.1f} over all, {sum(pair[k]['oracle_calls'] for pair in rows)} planner calls")
    return 0


if __name__ == "__main__":
    sys.exit(main())
