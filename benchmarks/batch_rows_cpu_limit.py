"""``anyorder batch`` rows with a CPU limit per set, for a source tree whose batch has no ``--cpu-limit``.

Run with the tree on ``PYTHONPATH``: each set of the dataset goes through that tree's own
``anyorder.batch.run_one`` (default configuration, the mode and container given), in this one process,
inside a profiling timer (``ITIMER_PROF``, the user and system time of the process) that stops the set
after ``--cpu-limit`` CPU seconds; a stopped set is a row with ``timed_out`` true, never a refutation.
Rows are appended to ``OUT`` as JSON lines with ``cpu_seconds`` and ``cpu_limit``, as the current batch
writes them; rerunning skips the ids already in ``OUT``.

Usage::

    PYTHONPATH=/tmp/old/src python benchmarks/batch_rows_cpu_limit.py docs/scale/datasets/10.jsonl \\
        -o /tmp/old-rows.jsonl --cpu-limit 60 [--mode qop --container shipping-box]
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any


class _OutOfCpu(BaseException):
    """Raised by the timer's signal; a BaseException so that the tree's ``except Exception`` does not catch it.

    The same timer as ``anyorder.batch.cpu_limit``, which the trees this script is for do not have."""


def _stop(signum: int, frame: Any) -> None:
    raise _OutOfCpu()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True, help="rows file (JSON lines, appended)")
    parser.add_argument("--cpu-limit", type=float, required=True, help="CPU seconds per set")
    parser.add_argument("--mode", default="ndop", choices=("ndop", "qop"))
    parser.add_argument("--container", default=None, help="one container (default: container optimisation)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.cpu_limit) and args.cpu_limit > 0):
        parser.error(f"--cpu-limit must be a positive number of seconds, got {args.cpu_limit!r}")
    if not args.dataset.is_file():
        parser.error(f"no dataset file {args.dataset}")

    warnings.simplefilter("ignore")
    from anyorder.batch import BatchConfig, make_task, run_one
    from anyorder.datasets import read_dataset

    config = BatchConfig(mode=args.mode, container=args.container)
    done = set()
    if args.output.exists():
        done = {json.loads(line)["id"] for line in args.output.read_text().splitlines() if line.strip()}
    signal.signal(signal.SIGPROF, _stop)
    with args.output.open("a") as out:
        for record in read_dataset(args.dataset):
            if record.id in done:
                continue
            task = make_task(record, config)
            start = time.process_time()
            signal.setitimer(signal.ITIMER_PROF, args.cpu_limit)
            try:
                row = run_one(task)
            except _OutOfCpu:
                row = {"id": record.id, "category": record.category, "mode": args.mode, "certified": False,
                       "timed_out": True, "container": None, "error": None}
            finally:
                signal.setitimer(signal.ITIMER_PROF, 0)
            row.update(cpu_limit=args.cpu_limit, cpu_seconds=round(time.process_time() - start, 2))
            out.write(json.dumps(row) + "\n")
            out.flush()
            print(record.id, "certified" if row["certified"] else "timed out" if row["timed_out"] else "not certified",
                  row["cpu_seconds"], flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
