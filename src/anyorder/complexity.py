"""The random 3-SAT experiment: how coverage engines scale on reduced hard formulas.

Each uniform random 3-SAT formula is reduced to a DEPSET-COMPAT instance
(:func:`anyorder.encodings.threesat.reduce_to_depset`) and handed to
:func:`anyorder.certify.coverage.verify_instance` with each engine.  Two sweeps:

* **size**: the number of variables at a fixed clause-to-variable ratio (4.26,
  the hard region), showing the growth of running time;
* **ratio**: the ratio at a fixed size, showing the satisfiability phase
  transition (the instance is *not covered* iff the formula is satisfiable).

Timeouts are counted, not fatal.  A timed-out run enters the time statistics
with the time it used (a lower bound).

Examples
--------
>>> rows = run_complexity(sizes=(4,), seeds=2, engines=("recursive",))
>>> len(rows), sorted(rows[0])[:4]
(2, ['clauses', 'engine', 'num_vars', 'ratio'])
>>> print(format_table(rows).splitlines()[0].split()[:3])
['sweep', 'engine', 'vars']
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

from anyorder.certify.coverage import verify_instance
from anyorder.encodings.instances import random_3sat
from anyorder.encodings.threesat import reduce_to_depset
from anyorder.errors import InputError, TimeLimitReached
from anyorder.options import ENGINES, check_choice

DEFAULT_SIZES = (6, 8, 10, 12, 14)
DEFAULT_RATIO = 4.26
_WORK_KEY = {"recursive": "calls"}  # the other engines report SAT conflicts


def parse_ratio_range(text: str) -> tuple[float, ...]:
    """``"2:7:0.5"`` -> (2.0, 2.5, ..., 7.0); a comma list ``"3,4.26"`` is also accepted.

    Examples
    --------
    >>> parse_ratio_range("2:3:0.5"), parse_ratio_range("4.26")
    ((2.0, 2.5, 3.0), (4.26,))
    """
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            lo, hi, step = parts
            if not step > 0 or hi < lo:
                raise InputError(f"bad ratio range {text!r}: need START:STOP:STEP with STOP >= START and STEP > 0")
            count = int(round((hi - lo) / step + 1e-9)) + 1
            values = tuple(round(lo + i * step, 10) for i in range(count))
        else:
            values = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise InputError(f"bad ratio range {text!r}: expected START:STOP:STEP or a comma list") from None
    if any(not v >= 0 for v in values):
        raise InputError(f"ratios must be non-negative, got {text!r}")
    return values


def _tasks(
    sizes: Sequence[int], ratio: float, ratios: Sequence[float], size: int, seeds: int
) -> list[tuple[str, int, float, int]]:
    tasks = [("size", n, ratio, s) for n in sizes for s in range(seeds)]
    tasks += [("ratio", size, r, s) for r in ratios for s in range(seeds)]
    return tasks


def run_complexity(
    sizes: Iterable[int] = DEFAULT_SIZES,
    *,
    ratio: float = DEFAULT_RATIO,
    ratios: Iterable[float] = (),
    size: int = 10,
    seeds: int = 5,
    engines: Iterable[str] = ENGINES,
    time_limit: float | None = 2.0,
    progress: TextIO | None = None,
) -> list[dict[str, Any]]:
    """Run every engine on every random formula of both sweeps; one row per run.

    Parameters
    ----------
    sizes : iterable of int
        Variable counts of the size sweep (at ``ratio``); empty for none.
    ratio : float
        Clause-to-variable ratio of the size sweep.
    ratios : iterable of float
        Ratios of the ratio sweep (at ``size`` variables); empty for none.
    size : int
        Variable count of the ratio sweep.
    seeds : int
        Formulas per point, seeded 0..seeds-1.
    engines : iterable of str
        Coverage engines (``recursive``, ``sat``, ``cpsat``).
    time_limit : float or None
        Seconds per run.
    progress : text stream, optional
        Receives one line per run, e.g. ``[12/60] size n=8 ratio=4.26 seed=3 sat: covered 0.01 s``.

    Returns
    -------
    list of dict
        Keys: ``sweep`` ("size" or "ratio"), ``engine``, ``num_vars``, ``ratio``,
        ``clauses``, ``seed``, ``satisfiable`` (``not covered``; None on timeout),
        ``timeout``, ``seconds``, ``work`` (recursion calls for ``recursive``,
        SAT conflicts otherwise; None if not reported), ``work_name``.

    Raises
    ------
    InputError
        On an unknown engine, fewer than 3 variables, or a non-positive seed count.
    """
    sizes, ratios, engines = tuple(sizes), tuple(ratios), tuple(engines)
    for e in engines:
        check_choice("engine", e, ENGINES)
    if not engines:
        raise InputError("no engine to run")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise InputError(f"the number of seeds must be a positive integer, got {seeds!r}")
    if time_limit is not None and not time_limit > 0:
        raise InputError(f"the time limit must be positive, got {time_limit!r}")
    tasks = _tasks(sizes, ratio, ratios, size, seeds)
    total = len(tasks) * len(engines)
    rows: list[dict[str, Any]] = []
    done = 0
    for sweep, n, r, seed in tasks:
        formula = random_3sat(n, r, seed)
        inst, _ = reduce_to_depset(formula)
        for engine in engines:
            done += 1
            row = _run_one(inst, engine, time_limit)
            row.update(sweep=sweep, num_vars=n, ratio=r, clauses=len(formula.clauses), seed=seed)
            rows.append(row)
            if progress is not None:
                answer = "timeout" if row["timeout"] else ("satisfiable" if row["satisfiable"] else "covered")
                progress.write(
                    f"[{done}/{total}] {sweep} n={n} ratio={r:g} seed={seed} {engine}: "
                    f"{answer} {row['seconds']:.3f} s\n"
                )
                progress.flush()
    return rows


def _run_one(inst: Any, engine: str, time_limit: float | None) -> dict[str, Any]:
    work_name = _WORK_KEY.get(engine, "conflicts")
    start = time.perf_counter()
    try:
        result = verify_instance(inst, engine, time_limit=time_limit)
    except TimeLimitReached as exc:
        return {
            "engine": engine,
            "satisfiable": None,
            "timeout": True,
            "seconds": round(time.perf_counter() - start, 6),
            "work": exc.stats.get(work_name),
            "work_name": work_name,
        }
    return {
        "engine": engine,
        "satisfiable": not result.covered,
        "timeout": False,
        "seconds": round(time.perf_counter() - start, 6),
        "work": result.stats.get(work_name),
        "work_name": work_name,
    }


def summarize(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Group runs by (sweep, engine, variables, ratio): medians, maxima, satisfiable fraction, timeouts.

    The satisfiable fraction is over the runs that answered (None if none did).

    Examples
    --------
    >>> rows = [{"sweep": "size", "engine": "sat", "num_vars": 5, "ratio": 4.26, "clauses": 21,
    ...          "seed": s, "satisfiable": s == 0, "timeout": False, "seconds": 0.1 * (s + 1),
    ...          "work": s, "work_name": "conflicts"} for s in range(3)]
    >>> g = summarize(rows)[0]
    >>> g["runs"], g["median_seconds"], g["max_work"], round(g["satisfiable"], 3), g["timeouts"]
    (3, 0.2, 2, 0.333, 0)
    """
    groups: dict[tuple[str, str, int, float], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["sweep"], row["engine"], row["num_vars"], row["ratio"]), []).append(row)
    out = []
    for (sweep, engine, n, r), runs in groups.items():
        seconds = [x["seconds"] for x in runs]
        work = [x["work"] for x in runs if x["work"] is not None]
        answered = [x for x in runs if not x["timeout"]]
        out.append({
            "sweep": sweep,
            "engine": engine,
            "num_vars": n,
            "ratio": r,
            "clauses": runs[0]["clauses"],
            "runs": len(runs),
            "median_seconds": statistics.median(seconds),
            "max_seconds": max(seconds),
            "work_name": runs[0]["work_name"],
            "median_work": statistics.median(work) if work else None,
            "max_work": max(work) if work else None,
            "satisfiable": (sum(1 for x in answered if x["satisfiable"]) / len(answered)) if answered else None,
            "timeouts": len(runs) - len(answered),
        })
    out.sort(key=lambda g: (g["sweep"] != "size", g["engine"], g["num_vars"], g["ratio"]))
    return out


def _answers(rows: Iterable[dict[str, Any]]) -> dict[tuple[str, int, float, int], set[bool]]:
    """(sweep, variables, ratio, seed) -> the set of answers the engines that did not time out gave."""
    answers: dict[tuple[str, int, float, int], set[bool]] = {}
    for row in rows:
        key = (row["sweep"], row["num_vars"], row["ratio"], row["seed"])
        seen = answers.setdefault(key, set())
        if not row["timeout"]:
            seen.add(row["satisfiable"])
    return answers


def disagreements(rows: Iterable[dict[str, Any]]) -> list[tuple[str, int, float, int]]:
    """Formulas on which two engines that both answered disagree (sweep, variables, ratio, seed)."""
    return sorted(key for key, seen in _answers(rows).items() if len(seen) > 1)


def satisfiable_fraction(rows: Iterable[dict[str, Any]], sweep: str = "ratio") -> dict[float, float]:
    """Ratio (ratio sweep) or variable count (size sweep) -> fraction of formulas found satisfiable.

    A formula counts once, answered by whichever engine finished; formulas no
    engine answered are left out.

    Examples
    --------
    >>> base = {"sweep": "ratio", "num_vars": 5, "ratio": 3.0, "timeout": False}
    >>> rows = [dict(base, seed=0, satisfiable=True), dict(base, seed=1, satisfiable=False),
    ...         dict(base, seed=1, satisfiable=None, timeout=True)]
    >>> satisfiable_fraction(rows)
    {3.0: 0.5}
    """
    points: dict[float, list[bool]] = {}
    for (s, n, r, _), seen in _answers(rows).items():
        if s == sweep and len(seen) == 1:
            points.setdefault(r if sweep == "ratio" else n, []).append(next(iter(seen)))
    return {x: sum(v) / len(v) for x, v in sorted(points.items())}


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if digits == 0:  # counts: whole numbers, or a median halfway between two
            return str(int(value)) if value.is_integer() else f"{value:.1f}"
        return f"{value:.{digits}f}"
    return str(value)


def format_table(rows: Iterable[dict[str, Any]]) -> str:
    """A plain-text table of :func:`summarize`, one line per engine and point.

    ``work`` is recursion calls for the recursive engine and SAT conflicts for
    the others; ``sat`` is the fraction of answered formulas that are
    satisfiable (instance not covered).
    """
    rows = list(rows)
    header = ["sweep", "engine", "vars", "ratio", "clauses", "runs", "sat", "timeouts",
              "median_s", "max_s", "work", "median_work", "max_work"]
    lines = [header]
    for g in summarize(rows):
        lines.append([
            g["sweep"], g["engine"], str(g["num_vars"]), f"{g['ratio']:g}", str(g["clauses"]), str(g["runs"]),
            _fmt(g["satisfiable"], 2), str(g["timeouts"]), _fmt(g["median_seconds"], 4),
            _fmt(g["max_seconds"], 4), g["work_name"], _fmt(g["median_work"], 0), _fmt(g["max_work"], 0),
        ])
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    text = "\n".join("  ".join(cell.rjust(w) for cell, w in zip(line, widths)) for line in lines)
    bad = disagreements(rows)
    if bad:
        text += "\nengines disagree on: " + ", ".join(f"{s} n={n} ratio={r:g} seed={seed}" for s, n, r, seed in bad)
    return text


def _median_panel(ax: Any, groups: Sequence[dict[str, Any]], x: str, xlabel: str, title: str) -> None:
    """One panel: each engine's median time per instance against ``x``, on a log scale."""
    for engine in sorted({g["engine"] for g in groups}):
        pts = sorted((g[x], g["median_seconds"]) for g in groups if g["engine"] == engine)
        ax.plot([p[0] for p in pts], [max(p[1], 1e-6) for p in pts], marker="o", label=engine)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("median time per instance (s)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)


def plot_complexity(rows: Iterable[dict[str, Any]], path: str | Path) -> Path:
    """Write a PNG: median time against variables (log scale), and the ratio sweep if there is one.

    The ratio panel shows median time per engine (log scale, left axis) and the
    fraction of satisfiable formulas (right axis).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(rows)
    groups = summarize(rows)
    size_groups = [g for g in groups if g["sweep"] == "size"]
    ratio_groups = [g for g in groups if g["sweep"] == "ratio"]
    panels = int(bool(size_groups)) + int(bool(ratio_groups))
    if panels == 0:
        raise InputError("nothing to plot: no runs")
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 4.2), squeeze=False)
    col = 0
    if size_groups:
        ax = axes[0][col]
        col += 1
        _median_panel(ax, size_groups, "num_vars", "variables (items = 2 x variables)",
                      f"random 3-SAT, ratio {size_groups[0]['ratio']:g}")
        ax.legend()
    if ratio_groups:
        ax = axes[0][col]
        _median_panel(ax, ratio_groups, "ratio", "clauses / variables",
                      f"random 3-SAT, {ratio_groups[0]['num_vars']} variables")
        frac = satisfiable_fraction(rows, "ratio")
        twin = ax.twinx()
        twin.plot(list(frac), list(frac.values()), color="black", linestyle="--", label="satisfiable")
        twin.set_ylim(-0.05, 1.05)
        twin.set_ylabel("fraction satisfiable (not covered)")
        lines, labels = ax.get_legend_handles_labels()
        lines2, labels2 = twin.get_legend_handles_labels()
        ax.legend(lines + lines2, labels + labels2, loc="best", fontsize="small")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
