"""Fig. 14 with coverage sessions beside the rebuild-per-round loop, in one run.

Each cell (model p, variant, n, engine, loop) runs NDOP-Solve with the
synthetic oracle in a child process whose ``PYTHONPATH`` is the new source
(``--new``, default: this checkout's ``src``) or an old checkout (``--old``,
e.g. a ``git worktree`` of the commit before sessions).  The child reports
plans, verification calls and seconds, the whole run's seconds and its peak
resident memory.  A loop with coverage sessions is given a progress callback
(the plan count) and its session's own count and clock of answers (wall
seconds of ``time.perf_counter``, so the ms per round is the session's); the
loop before sessions is timed around each fresh ``verify_instance`` in CPU
seconds.  A cell stops at ``--cap-seconds`` CPU seconds of its child
process (planning included), on the child's own clock (``time.process_time``,
read by a watchdog thread four times a second, so the load of a shared
machine does not move the budget; a call that holds the GIL, such as one
solver call, can run past it by its own length), with the kernel's
``RLIMIT_CPU`` at 1.5 times the budget as a backstop only: on a virtual
machine the kernel's account of a process's CPU can lag the process's own
clock (the fourteenth run in ``docs/results.md``).  Every time reported is CPU
seconds of the child except the ms per round of a session loop; larger n of a capped (variant, engine,
loop) are skipped.  ``--labels`` names the two trees in the tables when both have sessions.

Usage::

    git worktree add /tmp/old-sessions <commit before sessions>
    python benchmarks/fig14_sessions.py --old /tmp/old-sessions/src --cap-seconds 120 --markdown --json out.json
    python benchmarks/fig14_sessions.py --plot docs/fig14.png --from-json out.json
    python benchmarks/fig14_sessions.py --plot docs/fig14.png --from-tables docs/results.md   # the tables written there
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path

OUT_OF_BUDGET = 86  # the child's exit status when its watchdog stops it at the budget
CHILD = r"""
import json, os, resource, sys, threading, time
n, keep, buffer, n_classes, engine, cap = json.loads(sys.argv[1])
import anyorder.certify.ndop as ndop
if engine == "satcnf":  # the sat engine with its solver session at every size (no order table)
    engine = "sat"
    try:
        import anyorder.certify.order_table as order_table
        order_table.TABLE_ITEMS = 0
    except ImportError:  # a loop from before the table
        pass
from anyorder.model import Container, Item
from anyorder.oracle.synthetic import SyntheticOracle
state = {"plans": 0, "verify_calls": 0, "verify_seconds": 0.0}
start = time.process_time()
last = [start]
sync_now = [lambda: None]

def report(capped=None):
    out = dict(state, seconds=time.process_time() - start, capped=capped,
               peak_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    sys.stdout.write(json.dumps(out) + "\n")  # one write: the watchdog thread reports too
    sys.stdout.flush()

def watchdog():  # the budget on the process's own CPU clock, four times a second (the GIL allowing)
    while True:
        time.sleep(0.25)
        if time.process_time() - start > cap:
            sync_now[0]()
            report("time")
            os._exit(OUT_OF_BUDGET)

threading.Thread(target=watchdog, daemon=True).start()

def timed(call):
    def run(*args, **kwargs):
        t = time.process_time()
        try:
            return call(*args, **kwargs)
        finally:
            state["verify_calls"] += 1
            state["verify_seconds"] += time.process_time() - t
            if time.process_time() - last[0] > 0.25:  # the parent keeps the last line when the CPU limit kills us
                last[0] = time.process_time()
                report("time")
    return run

items = [Item(f"i{j}", "box:0.1,0.1,0.1") for j in range(n)]
classes = {f"i{j}": f"c{j % n_classes}" for j in range(n)} if n_classes else None
box = Container("abstract", 1.0, 1.0, 1.0)
if hasattr(ndop, "open_session"):  # a loop with sessions: plans from the progress calls, answers from the session
    sessions = []
    opened = ndop.open_session
    def open_kept(*args, **kwargs):
        sessions.append(opened(*args, **kwargs))
        return sessions[-1]
    ndop.open_session = open_kept
    rounds = [0]

    def sync():
        if sessions:  # the session's own count and clock of its answers (compact rounds keep them too)
            state["verify_calls"] = sessions[-1].stats["calls"]
            state["verify_seconds"] = sessions[-1].stats["seconds"]
    sync_now[0] = sync

    def progress(event):
        if event.get("stage") != "planning":
            return
        state["plans"] = event["plans"]
        rounds[0] += 1
        if rounds[0] % 64 == 0 and time.process_time() - last[0] > 0.25:  # the parent keeps the last line
            last[0] = time.process_time()
            sync()
            report("time")

    from anyorder.options import CertifyOptions
    oracle = SyntheticOracle(keep_probability=keep, seed=n)  # not a subclass: compact rounds need the class itself
    r = ndop.certify_ndop(items, box, oracle, CertifyOptions(engine=engine, buffer=buffer, max_plans=None),
                          classes=classes, progress=progress)
    state["plans"] = len(r.plans)
    sync()
else:  # the loop before sessions: time each fresh verify_instance, count the oracle's plans
    ndop.verify_instance = timed(ndop.verify_instance)

    class Counting(SyntheticOracle):
        def plan(self, *args, **kwargs):
            answer = super().plan(*args, **kwargs)
            state["plans"] += hasattr(answer, "cdg")
            return answer

    oracle = Counting(keep_probability=keep, seed=n)
    try:
        from anyorder.options import CertifyOptions
    except ImportError:
        r = ndop.certify_ndop(items, box, oracle, engine=engine, buffer=buffer, classes=classes, max_plans=None)
    else:
        r = ndop.certify_ndop(items, box, oracle, CertifyOptions(engine=engine, buffer=buffer, max_plans=None),
                              classes=classes)
report("" if r.certified else "failed")
""".replace("OUT_OF_BUDGET", str(OUT_OF_BUDGET))

PAPER_STD = {1.0: 6, 0.5: 8}  # the paper's standard NDOP-Solve: largest n within 10 minutes (Sec. IX-C)
VARIANTS = [("Std", 0, 0), ("Buf 1", 1, 0), ("Buf 2", 2, 0), ("Buf 3", 3, 0),
            ("Equiv 1", 0, 1), ("Equiv 2", 0, 2), ("Equiv 3", 0, 3), ("Equiv 4", 0, 4)]


def run_cell(src: str, n: int, keep: float, buffer: int, n_classes: int, engine: str, cap: float) -> dict:
    """One NDOP-Solve run in a child process on the source tree ``src``, stopped at ``cap`` CPU seconds.

    The child's watchdog enforces the budget on its own CPU clock (exit status
    ``OUT_OF_BUDGET``), the kernel's ``RLIMIT_CPU`` at 1.5 times it being the
    backstop; the child prints its progress (plans, verification calls and CPU
    seconds) every quarter CPU second, and a stopped cell reports the last of
    those lines (its seconds set to ``cap``).
    """
    env = dict(os.environ, PYTHONPATH=src)
    args = json.dumps([n, keep, buffer, n_classes, engine, cap])
    limit = max(1, math.ceil(cap * 1.5) + 10)  # the backstop only: the child's watchdog stops it at ``cap``

    def cpu_limit() -> None:
        resource.setrlimit(resource.RLIMIT_CPU, (limit, limit + 5))

    empty = {"plans": 0, "verify_calls": 0, "verify_seconds": 0.0, "seconds": cap, "capped": "time",
             "peak_mib": 0.0}
    try:
        done = subprocess.run([sys.executable, "-c", CHILD, args], env=env, capture_output=True, text=True,
                              timeout=cap * 100 + 600, preexec_fn=cpu_limit)
    except subprocess.TimeoutExpired:  # wall-clock safety net only (a machine loaded a hundredfold)
        return empty
    lines = [json.loads(x) for x in done.stdout.splitlines() if x.startswith("{") and x.endswith("}")]
    if done.returncode == 0 and lines:
        return lines[-1]
    if done.returncode in (OUT_OF_BUDGET, -signal.SIGXCPU, -signal.SIGKILL):
        return dict(lines[-1], seconds=float(cap), capped="time") if lines else empty
    raise SystemExit(f"cell {args} on {src} failed:\n{done.stderr}")


LOG_LINE = re.compile(r"\s*\[(?P<label>.+) p=(?P<keep>[0-9.]+) n=(?P<n>\d+) (?P<engine>\w+) (?P<loop>\w+)\] "
                      r"(?:cap \((?P<cplans>\d+) plans, (?P<cms>[0-9.]+) ms\)|"
                      r"(?P<plans>\d+) / (?P<s>[0-9.]+) s / (?P<ms>[0-9.]+) ms) peak (?P<peak>[0-9.]+) MiB")


def read_log(text: str) -> dict:
    """The cells of a run's progress lines (the per-round ms stands for the verification time of one call)."""
    out = {}
    for line in text.splitlines():
        m = LOG_LINE.match(line)
        if not m:
            continue
        capped = m["cplans"] is not None
        if capped and float(m["peak"]) == 0:  # stopped by the wall-clock safety net before any report: no data
            continue
        cell = {"plans": int(m["cplans"] or m["plans"]), "verify_calls": 1,
                "verify_seconds": float(m["cms"] if capped else m["ms"]) / 1000,
                "seconds": float("nan") if capped else float(m["s"]), "capped": "time" if capped else "",
                "peak_mib": float(m["peak"])}
        out[float(m["keep"]), m["label"], int(m["n"]), m["engine"], m["loop"]] = cell
    return out


TABLE_TITLE = re.compile(r"\*\*(?P<label>.+), p = (?P<keep>[0-9.]+): plans / run CPU seconds")
TABLE_CELL = re.compile(r"(?:cap \((?P<cplans>\d+) plans, (?P<cms>[0-9.]+) ms\)|"
                        r"(?P<plans>\d+) / (?P<s>[0-9.]+) s / (?P<ms>[0-9.]+) ms)$")


def read_tables(text: str) -> dict:
    """The cells of the per-variant markdown tables this script prints (``--markdown``), in document order.

    A later table's cell replaces an earlier one of the same (p, variant, n, engine, loop), so a results file
    whose newer runs come after the older ones gives the current cells.
    """
    out = {}
    title = None
    columns: list[tuple[str, ...]] | None = None
    for line in text.splitlines():
        m = TABLE_TITLE.match(line.strip())
        if m:
            title, columns = (float(m["keep"]), m["label"]), None
            continue
        if line.startswith("#"):
            title = None
        if title is None or not line.startswith("|"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if columns is None:
            if cells[0] == "n":
                columns = [tuple(c.split()) for c in cells[1:]]
            else:
                title = None  # another kind of table
            continue
        if not cells[0].isdigit():
            continue
        for (engine, loop), cell in zip(columns, cells[1:]):
            c = TABLE_CELL.match(cell)
            if not c:
                continue
            capped = c["cplans"] is not None
            out[title[0], title[1], int(cells[0]), engine, loop] = {
                "plans": int(c["cplans"] or c["plans"]), "verify_calls": 1,
                "verify_seconds": float(c["cms"] if capped else c["ms"]) / 1000,
                "seconds": float("nan") if capped else float(c["s"]), "capped": "time" if capped else "",
                "peak_mib": 0.0}
    return out


def fmt(cell: dict) -> str:
    per = 1000 * cell["verify_seconds"] / max(cell["verify_calls"], 1)
    if cell["capped"] == "time":
        return f"cap ({cell['plans']} plans, {per:.3f} ms)"
    return f"{cell['plans']} / {cell['seconds']:.2f} s / {per:.3f} ms"


def tables(results: dict, markdown: bool, labels: dict[str, str] | None = None) -> str:
    """The per-variant tables; ``labels`` names the loops' trees in the headers (e.g. ``{"old": "5d36344"}``)."""
    labels = labels or {}
    out = []
    for keep in sorted({k for k, *_ in results}, reverse=True):
        for label, *_ in VARIANTS:
            rows = sorted({n for k, lab, n, *_ in results if k == keep and lab == label})
            if not rows:
                continue
            cols = sorted({(e, loop) for k, lab, n, e, loop in results if k == keep and lab == label},
                          key=lambda c: (c[0], c[1] != "old"))
            header = ["n"] + [f"{e} {labels.get(loop, loop)}" for e, loop in cols]
            body = [[str(n)] + [fmt(results[keep, label, n, e, loop]) if (keep, label, n, e, loop) in results
                                else "skipped" for e, loop in cols] for n in rows]
            title = (f"{label}, p = {keep}: plans / run CPU seconds / verification ms per round "
                     "(cap: plans and ms per round when the CPU budget ran out)")
            if markdown:
                lines = [f"**{title}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                lines += ["| " + " | ".join(r) + " |" for r in body]
            else:
                lines = [title] + ["  ".join(r) for r in [header] + body]
            out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def reach(results: dict, last: int = 12) -> str:
    """Markdown: per p and variant, the largest n each loop certified within its budget, and how many further.

    ``last``: the sweep's largest n (a curve that certified it may have gone further).
    """
    lines = ["| p | variant | old loop: largest n | new loop: largest n | further |", "|---|---|---|---|---|"]
    for keep in sorted({k for k, *_ in results}, reverse=True):
        for label, *_ in VARIANTS:
            best = {}
            for loop in ("old", "new"):
                done = [(n, c) for (k, lab, n, e, lp), c in results.items()
                        if k == keep and lab == label and lp == loop and e == "sat" and not c["capped"]]
                best[loop] = max(done, key=lambda x: x[0]) if done else None
            if not any(best.values()):
                continue
            cells = [f"n = {b[0]} ({b[1]['plans']}, {b[1]['seconds']:.1f} s)" if b else "none" for b in
                     (best["old"], best["new"])]
            further = (f"+{best['new'][0] - best['old'][0]}" if best["old"] and best["new"] else "")
            if best["new"] and best["new"][0] >= last:
                further += " (end of sweep)"
            lines.append(f"| {keep} | {label} | {cells[0]} | {cells[1]} | {further} |")
    return "\n".join(lines) + "\n"


def plot(results: dict, path: str) -> None:
    """Run seconds against n (log scale), one panel per p; new loop solid, old dashed, the paper's Std limit dotted.

    The paper gives its curves' ends in the text only for Std (n = 6 at p = 1, n = 8 at p = 0.5 within 10
    minutes), so that is what is drawn of it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    keeps = sorted({k for k, *_ in results}, reverse=True)
    fig, axes = plt.subplots(1, len(keeps), figsize=(6.5 * len(keeps), 4.8), squeeze=False)
    for col, keep in enumerate(keeps):
        ax = axes[0][col]
        for li, (label, *_) in enumerate(VARIANTS):
            for loop, style in (("new", "-"), ("old", "--")):
                pts = sorted((n, c["seconds"]) for (k, lab, n, e, lp), c in results.items()
                             if k == keep and lab == label and lp == loop and e == "sat" and not c["capped"])
                if pts:
                    ax.plot([n for n, _ in pts], [max(s, 1e-3) for _, s in pts], style, color=f"C{li}", marker="o",
                            ms=3, label=f"{label} ({loop})")
        if keep in PAPER_STD:  # the paper gives its Std curve's end in the text only
            ax.axvline(PAPER_STD[keep] + 0.5, color="k", ls=":", lw=1)
            ax.text(PAPER_STD[keep] + 0.55, 0.02, f"paper: Std up to n = {PAPER_STD[keep]} in 10 min",
                    transform=ax.get_xaxis_transform(), va="bottom", fontsize=7, rotation=90)
        ax.set_title(f"Fig. 14{'ab'[col] if len(keeps) == 2 else ''}: p = {keep}, sat engine")
        ax.set_yscale("log")
        ax.set_xlabel("items n")
        ax.set_ylabel("NDOP-Solve CPU seconds (planning included)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--new", default=str(Path(__file__).resolve().parent.parent / "src"))
    parser.add_argument("--old", default=None, help="the old source tree (its src directory)")
    parser.add_argument("--engines", default="sat",
                        help="comma-separated: recursive, sat, cpsat, and satcnf (sat with its CaDiCaL session even "
                             "where the order table would answer; new loop only)")
    parser.add_argument("--keep", default="1.0,0.5")
    parser.add_argument("--variants", default=None, help="e.g. 'Std,Buf 1'")
    parser.add_argument("--min-n", type=int, default=4)
    parser.add_argument("--max-n", type=int, default=12)
    parser.add_argument("--cap-seconds", type=float, default=60.0,
                        help="CPU seconds per cell, whole run (paper: 600 s of wall time)")
    parser.add_argument("--loops", default="new,old", help="which of the loops to run (new, old)")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--json", default=None, help="append the cells to this JSON file")
    parser.add_argument("--from-json", default=None, help="only print / plot cells stored earlier (files, comma-separated)")
    parser.add_argument("--from-log", default=None,
                        help="only print / plot the cells of earlier runs' progress lines (stderr files, comma-separated;"
                             " for runs stopped before they wrote their JSON)")
    parser.add_argument("--from-tables", default=None, metavar="MD",
                        help="only print / plot the cells of the markdown tables in these files (later ones win)")
    parser.add_argument("--plot", default=None, metavar="PNG")
    parser.add_argument("--labels", default=None, metavar="NEW,OLD",
                        help="name the two trees in the tables' headers (e.g. two commits after sessions: the "
                             "columns then read 'sat <NEW>' and 'sat <OLD>', not 'sat new' and 'sat old')")
    args = parser.parse_args(argv)
    names = None
    if args.labels is not None:
        parts = args.labels.split(",")
        if len(parts) != 2 or not all(part.strip() for part in parts):
            parser.error(f"--labels takes two names, NEW,OLD, got {args.labels!r}")
        names = dict(zip(("new", "old"), (part.strip() for part in parts)))
    results: dict = {}
    if args.from_tables:
        for name in args.from_tables.split(","):
            results.update(read_tables(Path(name).read_text()))
    elif args.from_json or args.from_log:
        for name in (args.from_json or "").split(",") if args.from_json else []:
            for row in json.loads(Path(name).read_text()):
                results[tuple(row["key"])] = row["cell"]
        for name in args.from_log.split(",") if args.from_log else []:
            results.update(read_log(Path(name).read_text()))
    else:
        loops = [(loop, src) for loop, src in (("new", args.new), ("old", args.old))
                 if src and loop in args.loops.split(",")]
        for keep in (float(p) for p in args.keep.split(",")):
            for label, buffer, n_classes in VARIANTS:
                if args.variants and label not in args.variants.split(","):
                    continue
                stopped: set[tuple[str, str]] = set()
                for n in range(args.min_n, args.max_n + 1):
                    for engine in args.engines.split(","):
                        for loop, src in loops:
                            if (engine, loop) in stopped:
                                continue
                            cell = run_cell(src, n, keep, buffer, n_classes, engine, args.cap_seconds)
                            results[keep, label, n, engine, loop] = cell
                            print(f"  [{label} p={keep} n={n} {engine} {loop}] {fmt(cell)} "
                                  f"peak {cell['peak_mib']:.0f} MiB", file=sys.stderr, flush=True)
                            if cell["capped"]:
                                stopped.add((engine, loop))
                    if len(stopped) == len(loops) * len(args.engines.split(",")):
                        break
        if args.json:
            path = Path(args.json)
            rows = json.loads(path.read_text()) if path.exists() else []
            trees = {"new": args.new, "old": args.old}
            rows += [{"key": list(k), "cell": c, "tree": trees[k[4]],
                      **({"label": names[k[4]]} if names else {})}
                     for k, c in results.items()]
            path.write_text(json.dumps(rows, indent=1) + "\n")
    print(reach(results, args.max_n))
    print(tables(results, args.markdown, names))
    if args.plot:
        plot(results, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
