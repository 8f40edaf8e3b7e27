"""Time the coverage engines on random 3-SAT reductions and random DAG sets; print tables.

Run from the repository root::

    .venv/bin/python benchmarks/coverage_engines.py            # the full grid, 10 seeds
    .venv/bin/python benchmarks/coverage_engines.py --quick    # a small subset, 3 seeds
    .venv/bin/python benchmarks/coverage_engines.py --markdown --encodings

Families:

(a) random 3-SAT at clause ratio 4.26 reduced to DEPSET-COMPAT (2 items per
    variable, one CDG per clause), 8 .. 200 variables;
(b) random DAG sets: n items, m CDGs of 3 random edges each.

Each engine gets a time cap per instance (``--recursive-cap``, default 60 s, for
the recursive search; ``--cap``, default 300 s, for the others; the caps are wall
clock).  Times are CPU seconds of this process by default (``--clock cpu``), so
that a machine shared with other jobs does not inflate them; ``--clock wall``
reports elapsed time instead.  The recursive
engine stops at a size after ``--give-up`` timeouts there (default 3; the
remaining seeds are not run), and larger sizes of that family then skip it
(shown as ``skipped``).  Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from anyorder.certify.coverage import verify_instance
from anyorder.certify.solvers import verify_sat
from anyorder.encodings.depset import encode_depset
from anyorder.encodings.instances import random_3sat, random_dag_set
from anyorder.encodings.threesat import reduce_to_depset
from anyorder.errors import TimeLimitReached
from anyorder.model import CoverageInstance

THREESAT_SIZES = (8, 10, 12, 14, 20, 50, 100, 200)
DAG_SIZES = ((10, 20), (20, 150), (30, 400), (40, 1000))
QUICK_THREESAT = (8, 12, 50, 100)
QUICK_DAG = ((10, 20), (20, 150))


@dataclass
class Cell:
    """The runs of one engine on one size: seconds of the finished ones, covered flags, timeouts."""

    cap: float
    seconds: list[float] = field(default_factory=list)
    covered: list[bool] = field(default_factory=list)
    timeouts: int = 0
    timeout_seconds: list[float] = field(default_factory=list)
    skipped: bool = False
    abandoned: bool = False
    last: str = "-"

    def median(self) -> float:
        """Median over the runs, a timeout counting as infinitely slow."""
        return statistics.median(self.seconds + [float("inf")] * self.timeouts)

    def summary(self) -> dict[str, str]:
        if self.skipped or not (self.seconds or self.timeouts):
            return {"median": "skipped", "max": "", "covered": "", "timeouts": ""}
        median = self.median()
        return {
            "median": _fmt(median) if median < float("inf") else "timeout",
            "max": "timeout" if self.timeouts else _fmt(max(self.seconds)),
            "covered": f"{sum(self.covered)}/{len(self.covered)}",
            "timeouts": f"{self.timeouts}/{len(self.seconds) + self.timeouts}" + ("+" if self.abandoned else ""),
        }


def _fmt(seconds: float) -> str:
    return f"{seconds:.3f}" if seconds < 10 else f"{seconds:.1f}"


def threesat_instance(num_vars: int, seed: int) -> CoverageInstance:
    return reduce_to_depset(random_3sat(num_vars, 4.26, seed=seed))[0]


def dag_instance(size: tuple[int, int], seed: int) -> CoverageInstance:
    n, m = size
    return random_dag_set(n, m, edges_per_cdg=3, seed=seed)


CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}
clock = CLOCKS["cpu"]


def run_engine(engine: str, inst: CoverageInstance, cap: float) -> tuple[float, bool | None]:
    """Seconds (on ``clock``) and answer of one run; answer None on timeout."""
    start = clock()
    try:
        result = verify_instance(inst, engine, time_limit=cap)
    except TimeLimitReached:
        return clock() - start, None
    return clock() - start, result.covered


def bench_family(
    name: str,
    sizes: Sequence,
    make: Callable[[object, int], CoverageInstance],
    engines: Sequence[str],
    seeds: int,
    caps: dict[str, float],
    log: Callable[[str], None],
    give_up: int = 3,
) -> list[tuple[object, dict[str, Cell]]]:
    rows = []
    recursive_dead = False
    for size in sizes:
        cells = {e: Cell(caps[e]) for e in engines}
        if recursive_dead and "recursive" in cells:
            cells["recursive"].skipped = True
        for seed in range(seeds):
            inst = make(size, seed)
            answers = set()
            for engine in engines:
                cell = cells[engine]
                if cell.skipped or cell.abandoned:
                    continue
                seconds, covered = run_engine(engine, inst, caps[engine])
                cell.last = _fmt(seconds) if covered is not None else "timeout"
                if covered is None:
                    cell.timeouts += 1
                    cell.timeout_seconds.append(seconds)
                    cell.abandoned = engine == "recursive" and cell.timeouts >= give_up and seed + 1 < seeds
                    continue
                cell.seconds.append(seconds)
                cell.covered.append(covered)
                answers.add(covered)
            if len(answers) > 1:
                raise SystemExit(f"engines disagree on {name} size {size} seed {seed}")
            log(f"{name} {_size_label(size)} seed {seed}: "
                + ", ".join(f"{e} {c.last}" for e, c in cells.items()))
        rec = cells.get("recursive")
        if rec is not None and not rec.skipped and (rec.abandoned or rec.timeouts == seeds):
            recursive_dead = True
        rows.append((size, cells))
    return rows


def print_table(title: str, rows, engines: Sequence[str], seeds: int, markdown: bool) -> None:
    header = ["size"]
    for e in engines:
        header += [f"{e} median s", f"{e} max s"]
    header += ["covered", "timeouts (" + "/".join(engines) + ")"]
    if "recursive" in engines and "sat" in engines:
        header += ["recursive/sat (medians)", "recursive/sat (totals)"]
    table = []
    for size, cells in rows:
        line = [_size_label(size)]
        for e in engines:
            s = cells[e].summary()
            line += [s["median"], s["max"]]
        covered = next((cells[e].summary()["covered"] for e in engines if cells[e].covered), "-")
        line.append(covered)
        line.append(" ".join(cells[e].summary()["timeouts"] or "-" for e in engines))
        if "recursive" in engines and "sat" in engines:
            line.append(_speedup(cells["recursive"], cells["sat"]))
            line.append(_total_speedup(cells["recursive"], cells["sat"]))
        table.append(line)
    _emit(title, header, table, markdown)


def _speedup(recursive: Cell, sat: Cell) -> str:
    """Ratio of medians; a lower bound (">") when the recursive median is a timeout."""
    if recursive.skipped or not (recursive.seconds or recursive.timeouts) or not sat.seconds:
        return "-"
    sat_median = max(sat.median(), 1e-6)
    rec_median = recursive.median()
    if rec_median == float("inf"):
        # A timed-out run used at least the time it had when stopped.
        return f">{min(recursive.timeout_seconds) / sat_median:,.0f}x"
    ratio = rec_median / sat_median
    return f"{ratio:,.1f}x" if ratio < 10 else f"{ratio:,.0f}x"


def _total_speedup(recursive: Cell, sat: Cell) -> str:
    """Ratio of total times over the seeds, when both engines finished every seed."""
    if recursive.skipped or recursive.timeouts or sat.timeouts or not recursive.seconds or not sat.seconds:
        return "-"
    ratio = sum(recursive.seconds) / max(sum(sat.seconds), 1e-6)
    return f"{ratio:,.1f}x" if ratio < 10 else f"{ratio:,.0f}x"


def _size_label(size: object) -> str:
    if isinstance(size, tuple):
        return f"n={size[0]}, m={size[1]}"
    return f"{size} vars"


def _emit(title: str, header: list[str], table: list[list[str]], markdown: bool) -> None:
    print()
    if markdown:
        print(f"**{title}**")
        print()
        print("| " + " | ".join(header) + " |")
        print("|" + "|".join("---" for _ in header) + "|")
        for line in table:
            print("| " + " | ".join(line) + " |")
    else:
        print(title)
        widths = [max(len(str(r[k])) for r in [header, *table]) for k in range(len(header))]
        for line in [header, *table]:
            print("  ".join(str(c).rjust(w) for c, w in zip(line, widths)))
    sys.stdout.flush()


def print_sizes(title: str, sizes: Sequence, make, seeds: int, markdown: bool) -> None:
    """Median encoding sizes of each encoding (no solving)."""
    header = ["size", "items n", "CDGs m", "support pairs p", "fill", "triangles t",
              "chordal vars", "chordal clauses", "full vars", "full clauses", "lazy clauses (start)"]
    table = []
    for size in sizes:
        acc: dict[str, list[int]] = {}
        for seed in range(seeds):
            inst = make(size, seed)
            _, chordal = encode_depset(inst.items, inst.cdgs)
            n, m = len(inst.items), len(inst.cdgs)
            values = {
                "n": n,
                "m": m,
                "p": chordal.sizes["support_pairs"],
                "f": chordal.sizes["fill_edges"],
                "t": chordal.sizes["triangles"],
                "cv": chordal.sizes["variables"],
                "cc": chordal.sizes["clauses"],
                "fv": n * (n - 1) // 2,
                "fc": 2 * (n * (n - 1) * (n - 2) // 6) + (chordal.sizes["clauses"] - 2 * chordal.sizes["triangles"]),
                "lc": chordal.sizes["clauses"] - 2 * chordal.sizes["triangles"],
            }
            for k, v in values.items():
                acc.setdefault(k, []).append(v)
        table.append([_size_label(size)] + [str(int(statistics.median(acc[k]))) for k in
                                            ("n", "m", "p", "f", "t", "cv", "cc", "fv", "fc", "lc")])
    _emit(title, header, table, markdown)


def print_encodings(title: str, sizes: Sequence, make, seeds: int, cap: float, markdown: bool, log) -> None:
    """Median sat-engine seconds per encoding over the finished runs (">" when some timed out)."""
    encodings = ("chordal", "full", "lazy")
    header = ["size"] + [f"{e} median s" for e in encodings] + [f"{e} timeouts" for e in encodings]
    header.append("lazy cuts (median)")
    table = []
    for size in sizes:
        times: dict[str, list[float]] = {e: [] for e in encodings}
        outs = {e: 0 for e in encodings}
        cuts: list[int] = []
        for seed in range(seeds):
            inst = make(size, seed)
            for e in encodings:
                start = clock()
                try:
                    r = verify_sat(inst.items, inst.cdgs, encoding=e, time_limit=cap)
                    times[e].append(clock() - start)
                    if e == "lazy":
                        cuts.append(r.stats.get("cuts", 0))
                except TimeLimitReached:
                    outs[e] += 1
            log(f"encodings {size} seed {seed}")
        line = [_size_label(size)]
        for e in encodings:
            line.append((">" if outs[e] else "") + _fmt(statistics.median(times[e])) if times[e] else "timeout")
        line += [f"{outs[e]}/{seeds}" for e in encodings]
        line.append(str(int(statistics.median(cuts))) if cuts else "-")
        table.append(line)
    _emit(title, header, table, markdown)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small subset of sizes, 3 seeds")
    parser.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per size (default 10, quick 3)")
    parser.add_argument("--cap", type=float, default=300.0, help="seconds per instance for sat/cpsat")
    parser.add_argument("--recursive-cap", type=float, default=60.0, help="seconds per instance for recursive")
    parser.add_argument("--give-up", type=int, default=3,
                        help="recursive: stop at a size after this many timeouts there")
    parser.add_argument("--engines", default="sat,cpsat,recursive", help="comma-separated engines")
    parser.add_argument("--family", choices=("all", "3sat", "dag"), default="all")
    parser.add_argument("--encodings", action="store_true",
                        help="also compare the chordal, full and lazy encodings (sat engine)")
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="cpu",
                        help="cpu: CPU seconds of this process (default); wall: elapsed seconds")
    parser.add_argument("--verbose", action="store_true", help="log every instance on stderr")
    args = parser.parse_args(argv)
    global clock
    clock = CLOCKS[args.clock]
    seeds = args.seeds or (3 if args.quick else 10)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    if "recursive" in engines and importlib.util.find_spec("anyorder.certify.recursive") is None:
        engines.remove("recursive")
        print("(the recursive engine is not available; skipped)", file=sys.stderr)
    caps = {e: (args.recursive_cap if e == "recursive" else args.cap) for e in engines}

    def log(msg: str) -> None:
        if args.verbose:
            print(msg, file=sys.stderr, flush=True)

    threesat_sizes = QUICK_THREESAT if args.quick else THREESAT_SIZES
    dag_sizes = QUICK_DAG if args.quick else DAG_SIZES
    families = []
    if args.family in ("all", "3sat"):
        families.append(("random 3-SAT reductions, ratio 4.26", threesat_sizes, threesat_instance))
    if args.family in ("all", "dag"):
        families.append(("random DAG sets, 3 edges per CDG", dag_sizes, dag_instance))
    warm = random_dag_set(4, 3, seed=0)
    for engine in engines:  # first-call imports and solver start-up are not benchmark time
        run_engine(engine, warm, caps[engine])
    print(f"{args.clock} seconds; seeds per size: {seeds}; wall-clock caps: " + ", ".join(f"{e} {c:g} s" for e, c in caps.items()))
    for title, sizes, make in families:
        print_sizes(f"Encoding sizes (median over seeds): {title}", sizes, make, seeds, args.markdown)
        rows = bench_family(title, sizes, make, engines, seeds, caps, log, args.give_up)
        print_table(f"Seconds per instance: {title}", rows, engines, seeds, args.markdown)
        if args.encodings:
            small = [s for s in sizes if (s <= 50 if isinstance(s, int) else s[0] <= 30)]
            few = min(seeds, 3)
            cap = min(args.cap, 60.0)
            print_encodings(f"Encodings compared (sat engine, cadical195, {few} seeds, cap {cap:g} s): {title}",
                            small, make, few, cap, args.markdown, log)


if __name__ == "__main__":
    main()
