"""Coverage verification time with a k-item buffer and with classes (the paper's Fig. 14).

Plan sets are grown the way NDOP-Solve grows them, with an always-succeeding
artificial oracle: start with no plan, verify, take the counterexample's order,
add the random subset of its maximally dependent CDG (each pair kept with
probability 1.0 or 0.5, ``anyorder.encodings.instances.artificial_cdg``), repeat
until covered.  Each engine grows its own plan set from the same seed (so the
plan counts may differ slightly) and only the verification calls are timed.

Variants: ``Std`` (plain), ``Buf k`` for k = 1..3 and ``Equiv c`` for c = 1..4
balanced classes (item i in class i mod c).  A cell stops at ``--cap-seconds``
of verification or ``--cap-plans`` plans and is then reported as capped.

Usage::

    python benchmarks/buffer_classes.py --quick
    python benchmarks/buffer_classes.py --max-n 10 --cap-seconds 60 --markdown
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from dataclasses import dataclass

from anyorder.certify.coverage import verify_instance
from anyorder.encodings.instances import artificial_cdg
from anyorder.errors import TimeLimitReached
from anyorder.model import CDG, CoverageInstance


@dataclass
class Cell:
    """One (model, n, variant, engine) run."""

    plans: int
    calls: int
    seconds: float
    capped: str  # "" when covered, else "time" or "plans"

    @property
    def per_call_ms(self) -> float:
        return 1000.0 * self.seconds / max(self.calls, 1)


def variants(quick: bool) -> list[tuple[str, int, int]]:
    """(label, buffer, number of classes; 0 classes = distinct items)."""
    out = [("Std", 0, 0)]
    out += [(f"Buf {k}", k, 0) for k in (1, 2, 3)]
    out += [(f"Equiv {c}", 0, c) for c in ((1, 2) if quick else (1, 2, 3, 4))]
    return out


def grow(n: int, keep: float, buffer: int, n_classes: int, engine: str, cap_seconds: float, cap_plans: int,
         seed: int) -> Cell:
    """NDOP-Solve with the artificial oracle; time every verification call."""
    rng = random.Random(seed)
    items = tuple(f"i{j}" for j in range(n))
    classes = {v: f"c{j % n_classes}" for j, v in enumerate(items)} if n_classes else None
    cdgs: list[CDG] = []
    spent = 0.0
    calls = 0
    while True:
        inst = CoverageInstance(items, tuple(cdgs), classes, buffer)
        left = cap_seconds - spent
        if left <= 0:
            return Cell(len(cdgs), calls, spent, "time")
        start = time.perf_counter()
        try:
            result = verify_instance(inst, engine, time_limit=left)
        except TimeLimitReached:
            return Cell(len(cdgs), calls + 1, cap_seconds, "time")
        spent += time.perf_counter() - start
        calls += 1
        if result.covered:
            return Cell(len(cdgs), calls, spent, "")
        if len(cdgs) >= cap_plans:
            return Cell(len(cdgs), calls, spent, "plans")
        cdgs.append(artificial_cdg(result.counterexample.order, keep, rng))


def fmt_cell(cell: Cell) -> str:
    mark = {"": "", "time": " (time cap)", "plans": " (plan cap)"}[cell.capped]
    return f"{cell.plans} / {cell.seconds:.3f} / {cell.per_call_ms:.2f}{mark}"


def table(title: str, header: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = [f"**{title}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + "\n"
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    lines = [title, "  ".join(h.ljust(w) for h, w in zip(header, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="n = 4..7, 5 s caps, fewer variants")
    parser.add_argument("--min-n", type=int, default=4)
    parser.add_argument("--max-n", type=int, default=12)
    parser.add_argument("--cap-seconds", type=float, default=60.0, help="verification time per cell")
    parser.add_argument("--cap-plans", type=int, default=400)
    parser.add_argument("--engines", default="recursive,sat,cpsat")
    parser.add_argument("--keep", default="1.0,0.5", help="edge keep probabilities")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        args.max_n = min(args.max_n, 7)
        args.cap_seconds = min(args.cap_seconds, 5.0)
    engines = args.engines.split(",")
    sizes = list(range(args.min_n, args.max_n + 1))
    for keep in (float(p) for p in args.keep.split(",")):
        for label, buffer, n_classes in variants(args.quick):
            rows = []
            for n in sizes:
                row = [str(n)]
                for engine in engines:
                    cell = grow(n, keep, buffer, n_classes, engine, args.cap_seconds, args.cap_plans,
                                args.seed + n)
                    row.append(fmt_cell(cell))
                rows.append(row)
                sys.stdout.flush()
            title = f"{label}, edges kept with p = {keep}: plans / verify s total / ms per call"
            print(table(title, ["n", *engines], rows, args.markdown))
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
