"""The paper's Fig. 14: NDOP-Solve with the artificial oracle, standard / buffered / equivalence classes.

NDOP-Solve (``anyorder.certify.ndop.certify_ndop``) runs with the synthetic
oracle of ``anyorder.oracle.synthetic``: every requested plan is granted, and
its CDG keeps each edge of the maximally dependent CDG with probability 1.0
(Fig. 14a, the worst case: one compatible order per plan) or 0.5 (Fig. 14b).
Planning is free, so what is measured is the number of plans needed and the
coverage-verification time of each engine.

Variants: ``Std`` (plain), ``Buf k`` for k = 1..3 and ``Equiv c`` for c = 1..4
balanced classes (item i in class i mod c).  A cell stops at ``--cap-seconds``
of solving (the paper used 10 minutes) or ``--cap-plans`` plans and is then
reported as capped; larger n of a capped variant and engine are skipped.

Usage::

    python benchmarks/buffer_classes.py --quick
    python benchmarks/buffer_classes.py --max-n 12 --cap-seconds 600 --markdown --plot fig14.png
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

from anyorder.certify.coverage import ENGINES, verify_instance
from anyorder.certify.ndop import certify_ndop
from anyorder.errors import TimeLimitReached
from anyorder.model import Container, CoverageInstance, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SyntheticOracle

BOX = Container("abstract", 1.0, 1.0, 1.0)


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
    """NDOP-Solve with the artificial oracle; the verification time is the engine's."""
    items = [Item(f"i{j}", "box:0.1,0.1,0.1") for j in range(n)]
    classes = {f"i{j}": f"c{j % n_classes}" for j in range(n)} if n_classes else None
    oracle = SyntheticOracle(keep_probability=keep, seed=seed)
    try:
        options = CertifyOptions(engine=engine, buffer=buffer, max_plans=cap_plans, time_limit=cap_seconds)
        r = certify_ndop(items, BOX, oracle, options, classes=classes)
    except TimeLimitReached as exc:
        return Cell(exc.stats.get("oracle_calls", 0), exc.stats.get("verify_calls", 0),
                    exc.stats.get("verify_seconds", cap_seconds), "time")
    stats = r.stats
    if r.certified:
        agree(r, buffer, classes, engine, cap_seconds)
    return Cell(len(r.plans), stats["verify_calls"], stats["verify_seconds"], "" if r.certified else "plans")


def agree(result, buffer: int, classes, engine: str, cap_seconds: float) -> None:
    """The other engines must find the final plan set covered too (skipped where they time out)."""
    inst = CoverageInstance(tuple(result.plans[0].cdg.items), tuple(p.cdg for p in result.plans), classes, buffer)
    for other in ENGINES:
        if other == engine:
            continue
        try:
            covered = verify_instance(inst, other, time_limit=cap_seconds).covered
        except TimeLimitReached:
            continue
        if not covered:
            raise SystemExit(f"{other} finds the plan set that {engine} certified not covered")


def fmt_cell(cell: Cell) -> str:
    if cell.capped == "time":
        return f"time cap ({cell.plans} plans)"
    mark = " (plan cap)" if cell.capped == "plans" else ""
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


def plot(results: dict, engines: list[str], path: str) -> None:
    """Plans and verification time against n, one panel pair per keep probability (log scales)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    keeps = sorted({k for k, *_ in results}, reverse=True)
    fig, axes = plt.subplots(2, len(keeps), figsize=(6.5 * len(keeps), 8), squeeze=False)
    styles = {"recursive": "-", "sat": "--", "cpsat": ":"}
    for col, keep in enumerate(keeps):
        labels = sorted({lab for k, lab, *_ in results if k == keep}, key=lambda x: (x[0] != "S", x))
        for li, label in enumerate(labels):
            colour = f"C{li}"
            for engine in engines:
                pts = sorted((n, c) for (k, lab, n, e), c in results.items()
                             if k == keep and lab == label and e == engine and not c.capped)
                if not pts:
                    continue
                ns = [n for n, _ in pts]
                axes[0][col].plot(ns, [c.plans for _, c in pts], styles.get(engine, "-"), color=colour,
                                  marker="o", ms=3, label=f"{label} ({engine})" if engine == engines[0] else None)
                axes[1][col].plot(ns, [max(c.seconds, 1e-4) for _, c in pts], styles.get(engine, "-"),
                                  color=colour, marker="o", ms=3, label=f"{label} {engine}")
        axes[0][col].set_title(f"Fig. 14{'ab'[col] if len(keeps) == 2 else ''}: edges kept with p = {keep}")
        axes[0][col].set_ylabel("offline plans")
        axes[1][col].set_ylabel("coverage verification time (s)")
        for row in (0, 1):
            axes[row][col].set_yscale("log")
            axes[row][col].set_xlabel("items n")
            axes[row][col].xaxis.set_major_locator(MaxNLocator(integer=True))
            axes[row][col].grid(True, which="both", alpha=0.3)
        axes[0][col].legend(fontsize=7, ncol=2)
        axes[1][col].legend(fontsize=6, ncol=3)
    fig.text(0.5, 0.005, "line style: recursive solid, sat dashed, cpsat dotted; capped cells omitted",
             ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="n = 4..7, 5 s caps, fewer variants")
    parser.add_argument("--min-n", type=int, default=4)
    parser.add_argument("--max-n", type=int, default=12)
    parser.add_argument("--cap-seconds", type=float, default=60.0, help="solving time per cell (paper: 600)")
    parser.add_argument("--cap-plans", type=int, default=400)
    parser.add_argument("--engines", default="recursive,sat,cpsat")
    parser.add_argument("--keep", default="1.0,0.5", help="edge keep probabilities")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--plot", default=None, metavar="PNG", help="write the Fig. 14 plot here")
    parser.add_argument("--variants", default=None, help="only these variants, e.g. 'Std,Buf 1'")
    args = parser.parse_args(argv)
    if args.quick:
        args.max_n = min(args.max_n, 7)
        args.cap_seconds = min(args.cap_seconds, 5.0)
    engines = args.engines.split(",")
    sizes = list(range(args.min_n, args.max_n + 1))
    results: dict[tuple[float, str, int, str], Cell] = {}
    for keep in (float(p) for p in args.keep.split(",")):
        for label, buffer, n_classes in variants(args.quick):
            if args.variants and label not in args.variants.split(","):
                continue
            rows = []
            stopped: set[str] = set()
            for n in sizes:
                row = [str(n)]
                for engine in engines:
                    if engine in stopped:
                        row.append("skipped")
                        continue
                    cell = grow(n, keep, buffer, n_classes, engine, args.cap_seconds, args.cap_plans, args.seed + n)
                    results[(keep, label, n, engine)] = cell
                    if cell.capped:
                        stopped.add(engine)
                    row.append(fmt_cell(cell))
                rows.append(row)
                print(f"  [{label} p={keep} n={n}] " + " | ".join(row[1:]), file=sys.stderr, flush=True)
            title = f"{label}, edges kept with p = {keep}: plans / verify s total / ms per call"
            print(table(title, ["n", *engines], rows, args.markdown))
            sys.stdout.flush()
    if args.plot:
        plot(results, engines, args.plot)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
