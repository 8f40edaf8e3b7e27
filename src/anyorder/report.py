"""Tables and figures of batch results, beside the paper's own numbers.

:func:`build_report` reads one or more results files (``anyorder batch -o``),
groups the rows by category, mode, buffer, class setting and container scope
(container optimisation, or one named container), and renders:

* Table I -- NDOP container optimisation (no buffer): success %, time mean / max,
  planner calls mean / max, plans of the certificate mean / max, per category;
* Table II -- QOP (no buffer) in a fixed container (the largest, in the experiments);
* Fig. 11 -- the certified container, offline versus NDOP, per category;
* Fig. 15 -- planner calls of standard versus equivalence-class NDOP on two-class sets;
* Fig. 16 -- planner calls and success rate against the buffer size k;
* every group, in one table.

Means and maxima are over all sets of a group, certified or not (the time of a
failed set is the time spent before giving up; CPU seconds of the working
process for a set run under ``batch --cpu-limit``, wall seconds otherwise, and the
tables mark which), except the plans of the
certificate, which only certified sets have: for NDOP the plans whose
dependency graphs cover every order in the certified container, for QOP the
plans the policy tree uses.  Planner calls count every Offline-Pack call,
including the offline check of each container tried and the calls of
containers that failed; the plans count is what the certificate itself needs.  A set whose run raised an
error counts as not certified and is listed in the ``errors`` column.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anyorder.batch import read_results
from anyorder.errors import InputError

# Wang & Hauser, Table I and Table II: success %, time mean, time max (s), planner calls mean, max.
PAPER_TABLE_I: dict[str, tuple[float, float, float, float, float]] = {
    "2-5": (99.3, 73.0, 1813, 1.3, 9),
    "5": (96.9, 94.4, 1417, 1.6, 14),
    "10": (64.0, 1048, 33300, 5.2, 118),
}
PAPER_TABLE_II: dict[str, tuple[float, float, float, float, float]] = {
    "2-5": (99.4, 22.4, 1520, 1.4, 43),
    "5": (97.0, 65.1, 5800, 2.1, 46),
    "10": (43.7, 2850, 85478, 45.8, 5363),
}
# Sec. IX-C: planner calls (mean, max) on 10-item two-class sets.
PAPER_FIG15: dict[str, tuple[float, float]] = {"std": (14.45, 239), "equiv": (1.65, 7)}

TWO_CLASS = "10-two-class"
_CATEGORY_ORDER = ("2-5", "5", "10", TWO_CLASS)


@dataclass(frozen=True)
class GroupKey:
    """What a group of rows shares."""

    category: str
    mode: str
    buffer: int
    classes: str
    scope: str  # "optimise" or the one container every set was certified in

    def label(self) -> str:
        """A short human name, e.g. ``10 ndop k=1 classes=none optimise``."""
        return f"{self.category} {self.mode} k={self.buffer} classes={self.classes} {self.scope}"


@dataclass(frozen=True)
class GroupStats:
    """Aggregates of one group (see the module docstring for what is averaged).

    Examples
    --------
    >>> g = summarise(GroupKey("5", "ndop", 0, "auto", "optimise"),
    ...               [{"certified": True, "seconds": 1.0, "oracle_calls": 2},
    ...                {"certified": False, "seconds": 3.0, "oracle_calls": 4}])
    >>> g.success, g.time_mean, g.calls_max
    (50.0, 2.0, 4)
    """

    key: GroupKey
    sets: int
    certified: int
    errors: int
    timeouts: int
    success: float
    time_mean: float
    time_max: float
    calls_mean: float
    calls_max: int
    plans_mean: float | None = None
    plans_max: int | None = None
    rows: tuple[Mapping[str, Any], ...] = field(repr=False, default=())
    clock: str = "wall"  # "wall", "cpu" (every row ran under a CPU limit) or "mixed"


def _category_rank(category: str) -> tuple[int, str]:
    return (_CATEGORY_ORDER.index(category) if category in _CATEGORY_ORDER else len(_CATEGORY_ORDER), category)


def load_rows(paths: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """The rows of every file; a set run twice with the same settings counts once (the later row).

    Raises
    ------
    InputError
        A missing file, a file of no complete row, or a line that is not a result row.

    Examples
    --------
    >>> import tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> _ = open(path, "w").write('{"id": "a", "mode": "ndop", "certified": false}\\n{"id": "a", "mode": "ndop", "certified": true}\\n')
    >>> load_rows([path])[0]["certified"]
    True
    """
    if not paths:
        raise InputError("no results file given")
    by_key: dict[tuple[Any, ...], dict[str, Any]] = {}
    for path in paths:
        if not Path(path).is_file():
            raise InputError(f"results file not found: {path}")
        rows = read_results(path)
        if not rows:
            raise InputError(f"{path} holds no complete result row")
        for row in rows:
            by_key[(row["id"], row.get("mode"), row.get("buffer", 0), row.get("classes"),
                    row.get("requested_container"), row.get("oracle"))] = row
    return list(by_key.values())


def group_key(row: Mapping[str, Any]) -> GroupKey:
    """The group a row belongs to.

    Examples
    --------
    >>> group_key({"category": "5", "mode": "qop", "requested_container": "shipping-box"}).scope
    'shipping-box'
    """
    return GroupKey(str(row.get("category", "")), str(row.get("mode", "ndop")), int(row.get("buffer") or 0),
                    str(row.get("classes") or "auto"), row.get("requested_container") or "optimise")


def row_time(row: Mapping[str, Any]) -> tuple[float, str]:
    """A row's time and its clock: the CPU seconds of the working process for a set run under a CPU limit
    (``batch --cpu-limit``, the limit it was held to), else the wall seconds.

    Examples
    --------
    >>> row_time({"seconds": 3.5, "cpu_seconds": 2.0, "cpu_limit": 60.0})
    (2.0, 'cpu')
    >>> row_time({"seconds": 3.5})
    (3.5, 'wall')
    """
    if row.get("cpu_limit") is not None and row.get("cpu_seconds") is not None:
        return float(row["cpu_seconds"]), "cpu"
    return float(row.get("seconds") or 0.0), "wall"


def summarise(key: GroupKey, rows: Sequence[Mapping[str, Any]]) -> GroupStats:
    """Aggregate one group's rows (times on the clock each row was limited by, :func:`row_time`)."""
    timed = [row_time(r) for r in rows]
    times = [t for t, _ in timed]
    clocks = {c for _, c in timed}
    calls = [int(r.get("oracle_calls") or 0) for r in rows]
    certified = sum(bool(r.get("certified")) for r in rows)
    plans = [int(r["plans"]) for r in rows if r.get("certified") and r.get("plans") is not None]
    n = len(rows)
    return GroupStats(
        key, n, certified, sum(r.get("error") is not None for r in rows), sum(bool(r.get("timed_out")) for r in rows),
        round(100.0 * certified / n, 6) if n else 0.0, sum(times) / n if n else 0.0, max(times, default=0.0),
        sum(calls) / n if n else 0.0, max(calls, default=0),
        sum(plans) / len(plans) if plans else None, max(plans) if plans else None, tuple(rows),
        clocks.pop() if len(clocks) == 1 else ("mixed" if clocks else "wall"),
    )


def group_rows(rows: Iterable[Mapping[str, Any]]) -> list[GroupStats]:
    """Rows grouped by :func:`group_key`, sorted by category, mode, scope, classes, buffer."""
    groups: dict[GroupKey, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(group_key(row), []).append(row)
    order = sorted(groups, key=lambda k: (_category_rank(k.category), k.mode, k.scope != "optimise", k.scope,
                                          k.classes, k.buffer))
    return [summarise(k, groups[k]) for k in order]


# --- Markdown ---------------------------------------------------------------------


def _num(x: float) -> str:
    return f"{x:,.2f}" if abs(x) < 1000 else f"{x:,.0f}"


def _time_cell(g: GroupStats) -> str:
    """Mean / max time, marked when it is CPU seconds (or a mix of both clocks)."""
    mark = {"cpu": " CPU", "mixed": " CPU and wall"}.get(g.clock, "")
    return f"{_num(g.time_mean)} / {_num(g.time_max)}{mark}"


def _plans_cell(g: GroupStats) -> str:
    return "-" if g.plans_mean is None else f"{_num(g.plans_mean)} / {g.plans_max}"


def _paper_cells(values: tuple[float, ...] | None) -> list[str]:
    if values is None:
        return ["-", "-", "-"]
    success, t_mean, t_max, c_mean, c_max = values
    return [f"{success:.1f}", f"{t_mean:,g} / {t_max:,g}", f"{c_mean:g} / {c_max:g}"]


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def _category_cell(g: GroupStats, show_classes: bool) -> str:
    if show_classes or g.key.classes != "auto":
        return f"{g.key.category} (classes {g.key.classes})"
    return g.key.category


_TABLE_HEADER = ("Items", "Sets", "Success (%)", "Time mean / max (s)", "Planner calls mean / max",
                 "Plans of the certificate mean / max", "Paper success (%)", "Paper time mean / max (s)", "Paper calls mean / max")


def _paper_table(groups: Sequence[GroupStats], paper: Mapping[str, tuple[float, ...]]) -> str:
    body = []
    for g in groups:
        body.append([_category_cell(g, False), str(g.sets), f"{g.success:.1f}", _time_cell(g),
                     f"{_num(g.calls_mean)} / {g.calls_max}", _plans_cell(g), *_paper_cells(paper.get(g.key.category))])
    return _table(_TABLE_HEADER, body)


def paper_table(key: GroupKey) -> Mapping[str, tuple[float, ...]] | None:
    """The paper's table a group's rows compare with: Table I (NDOP container optimisation without a buffer),
    Table II (QOP in a fixed container without a buffer), or None.

    Examples
    --------
    >>> paper_table(GroupKey("10", "ndop", 0, "auto", "optimise")) is PAPER_TABLE_I
    True
    >>> paper_table(GroupKey("10", "ndop", 1, "auto", "optimise")) is None
    True
    """
    if key.buffer != 0:
        return None
    if key.mode == "ndop" and key.scope == "optimise":
        return PAPER_TABLE_I
    if key.mode == "qop" and key.scope != "optimise":
        return PAPER_TABLE_II
    return None


def table_one(groups: Sequence[GroupStats]) -> str:
    """Table I: NDOP container optimisation, no buffer, one row per category (and class setting)."""
    chosen = [g for g in groups if paper_table(g.key) is PAPER_TABLE_I]
    return _paper_table(chosen, PAPER_TABLE_I) if chosen else "(no NDOP container-optimisation rows)"


def table_two(groups: Sequence[GroupStats]) -> str:
    """Table II: QOP in a fixed container, no buffer."""
    chosen = [g for g in groups if paper_table(g.key) is PAPER_TABLE_II]
    if not chosen:
        return "(no QOP rows in a fixed container)"
    body = []
    for g in chosen:
        body.append([_category_cell(g, False) + f" in {g.key.scope}", str(g.sets), f"{g.success:.1f}",
                     _time_cell(g), f"{_num(g.calls_mean)} / {g.calls_max}",
                     _plans_cell(g), *_paper_cells(PAPER_TABLE_II.get(g.key.category))])
    return _table(_TABLE_HEADER, body)


def fig15_groups(groups: Sequence[GroupStats]) -> tuple[GroupStats | None, GroupStats | None]:
    """The (standard, equivalence-class) NDOP groups of the two-class sets."""
    pick = {g.key.classes: g for g in groups
            if g.key.category == TWO_CLASS and g.key.mode == "ndop" and g.key.buffer == 0 and g.key.scope == "optimise"}
    return pick.get("none"), pick.get("auto")


def table_fig15(groups: Sequence[GroupStats]) -> str:
    """Planner calls, standard versus equivalence-class NDOP, with the paper's numbers."""
    std, equiv = fig15_groups(groups)
    if std is None and equiv is None:
        return "(no two-class NDOP rows)"
    body = []
    for name, g, paper in (("Std", std, PAPER_FIG15["std"]), ("Equiv", equiv, PAPER_FIG15["equiv"])):
        if g is None:
            continue
        body.append([name, str(g.sets), f"{g.success:.1f}", f"{_num(g.calls_mean)} / {g.calls_max}",
                     _plans_cell(g), _time_cell(g), f"{paper[0]:g} / {paper[1]:g}"])
    return _table(("NDOP", "Sets", "Success (%)", "Planner calls mean / max", "Plans of the certificate mean / max",
                   "Time mean / max (s)", "Paper calls mean / max"), body)


def buffer_series(groups: Sequence[GroupStats]) -> dict[str, list[GroupStats]]:
    """Per category, the NDOP container-optimisation groups (default classes) of two or more buffer sizes."""
    series: dict[str, list[GroupStats]] = {}
    for g in groups:
        if g.key.mode == "ndop" and g.key.scope == "optimise" and g.key.classes == "auto":
            series.setdefault(g.key.category, []).append(g)
    return {c: sorted(gs, key=lambda g: g.key.buffer) for c, gs in series.items() if len(gs) > 1}


def table_fig16(groups: Sequence[GroupStats]) -> str:
    """Planner calls and success rate against the buffer size."""
    series = buffer_series(groups)
    if not series:
        return "(fewer than two buffer sizes in any category)"
    body = [[c, str(g.key.buffer), str(g.sets), f"{g.success:.1f}", f"{_num(g.calls_mean)} / {g.calls_max}",
             _plans_cell(g), _time_cell(g)] for c, gs in series.items() for g in gs]
    return _table(("Items", "Buffer k", "Sets", "Success (%)", "Planner calls mean / max",
                   "Plans of the certificate mean / max", "Time mean / max (s)"), body)


def table_groups(groups: Sequence[GroupStats]) -> str:
    """Every group, one row each."""
    body = [[g.key.category, g.key.mode, str(g.key.buffer), g.key.classes, g.key.scope, str(g.sets), str(g.certified),
             f"{g.success:.1f}", str(g.timeouts), str(g.errors), _time_cell(g),
             f"{_num(g.calls_mean)} / {g.calls_max}"] for g in groups]
    return _table(("Items", "Mode", "k", "Classes", "Container", "Sets", "Certified", "Success (%)", "Timeouts",
                   "Errors", "Time mean / max (s)", "Planner calls mean / max"), body)


# --- figures ----------------------------------------------------------------------


def container_order(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """Container names cheapest first: the default catalogue's order, then any others by name.

    Examples
    --------
    >>> container_order([{"container": "mailer", "offline_container": "zbox"}])
    ['mailer', 'zbox']
    """
    from anyorder.oracle.catalogue import default_catalogue

    seen = {r.get(k) for r in rows for k in ("container", "offline_container")} - {None}
    known = [c.name for c in default_catalogue()]
    return [n for n in known if n in seen] + sorted(seen - set(known))


def _ndop_outcome(row: Mapping[str, Any]) -> str:
    """The certified container, ``timeout`` when time ran out before an answer, else ``none``."""
    if row.get("certified") and row.get("container"):
        return str(row["container"])
    return "timeout" if row.get("timed_out") else "none"


def fig11_counts(groups: Sequence[GroupStats]) -> dict[str, tuple[list[str], list[int], list[int]]]:
    """Per category: container labels (plus ``none`` and ``timeout``), offline counts, NDOP counts.

    A set whose time ran out is counted under ``timeout``, apart from the sets refuted in every container.

    Examples
    --------
    >>> rows = [{"certified": False, "timed_out": True, "offline_container": "mailer"},
    ...         {"certified": False, "timed_out": False, "offline_container": "mailer"}]
    >>> names, offline, ndop = fig11_counts([summarise(GroupKey("5", "ndop", 0, "auto", "optimise"), rows)])["5"]
    >>> dict(zip(names, ndop))
    {'mailer': 0, 'none': 1, 'timeout': 1}
    """
    out: dict[str, tuple[list[str], list[int], list[int]]] = {}
    chosen = [g for g in groups
              if g.key.mode == "ndop" and g.key.buffer == 0 and g.key.scope == "optimise" and g.key.classes == "auto"]
    names = container_order([r for g in chosen for r in g.rows]) + ["none", "timeout"]
    for g in chosen:
        offline = [sum((r.get("offline_container") or "none") == n for r in g.rows) for n in names]
        ndop = [sum(_ndop_outcome(r) == n for r in g.rows) for n in names]
        out[g.key.category] = (names, offline, ndop)
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_fig11(groups: Sequence[GroupStats], path: str | os.PathLike[str]) -> bool:
    """Bars of the certified container, offline versus NDOP, one panel per category; False if no data."""
    counts = fig11_counts(groups)
    if not counts:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, len(counts), figsize=(4.2 * len(counts), 3.6), squeeze=False)
    for ax, (category, (names, offline, ndop)) in zip(axes[0], counts.items()):
        total = max(sum(offline), 1)
        xs = range(len(names))
        ax.bar([x - 0.2 for x in xs], [100 * v / total for v in offline], 0.4, label="offline")
        ax.bar([x + 0.2 for x in xs], [100 * v / total for v in ndop], 0.4, label="NDOP")
        ax.set_xticks(list(xs), names, rotation=35, ha="right", fontsize=8)
        ax.set_title(f"{category} items ({total} sets)")
        ax.set_ylabel("sets (%)")
        ax.set_ylim(0, 100)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 11: container found, offline vs NDOP container optimisation")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _bars_with_max(ax, labels: Sequence[str], means: Sequence[float], maxima: Sequence[float], **kw: Any) -> None:
    xs = list(range(len(labels)))
    lower = [0.0] * len(means)
    upper = [max(m - a, 0.0) for a, m in zip(means, maxima)]
    ax.bar(xs, means, 0.6, yerr=[lower, upper], capsize=5, **kw)
    ax.set_xticks(xs, labels)


def _plans_markers(ax: Any, xs: Sequence[float], groups: Sequence[GroupStats], label: str | None) -> None:
    """Mean plans of the certificate as black ticks over the bars (groups with no certified set are skipped)."""
    shown = [(x, g.plans_mean) for x, g in zip(xs, groups) if g.plans_mean is not None]
    if shown:
        ax.plot([x for x, _ in shown], [y for _, y in shown], "k_", markersize=18, markeredgewidth=2, label=label)


def plot_fig15(groups: Sequence[GroupStats], path: str | os.PathLike[str]) -> bool:
    """Planner calls (bar = mean, error bar = max) of Std and Equiv NDOP, with the paper's; False if no data."""
    std, equiv = fig15_groups(groups)
    present = [(name, g) for name, g in (("Std", std), ("Equiv", equiv)) if g is not None]
    if not present:
        return False
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.8))
    labels = [name for name, _ in present]
    _bars_with_max(ax, labels, [g.calls_mean for _, g in present], [g.calls_max for _, g in present],
                   label="this run: planner calls", color="tab:blue")
    _plans_markers(ax, list(range(len(labels))), [g for _, g in present], "this run: plans of the certificate")
    paper = [PAPER_FIG15["std" if name == "Std" else "equiv"] for name in labels]
    ax.errorbar([x + 0.15 for x in range(len(labels))], [p[0] for p in paper],
                yerr=[[0] * len(paper), [p[1] - p[0] for p in paper]], fmt="D", color="tab:red", capsize=4,
                label="paper (mean, max)")
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.5)  # bars start below one call, so a single call shows
    ax.set_ylabel("offline planner calls")
    n = max(g.sets for _, g in present)
    ax.set_title(f"Fig. 15: two-class 10-item sets ({n} sets)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def plot_fig16(groups: Sequence[GroupStats], path: str | os.PathLike[str]) -> bool:
    """Planner calls (mean, max) and success rate against buffer size k, per category; False if no data."""
    series = buffer_series(groups)
    if not series:
        return False
    plt = _plt()
    fig, (calls_ax, success_ax) = plt.subplots(1, 2, figsize=(9, 3.8))
    width = 0.8 / len(series)
    for i, (category, gs) in enumerate(series.items()):
        xs = [g.key.buffer + (i - (len(series) - 1) / 2) * width for g in gs]
        means = [g.calls_mean for g in gs]
        upper = [max(g.calls_max - g.calls_mean, 0.0) for g in gs]
        calls_ax.bar(xs, means, width, yerr=[[0.0] * len(gs), upper], capsize=4, label=f"{category} items")
        _plans_markers(calls_ax, xs, gs, "plans of the certificate" if i == len(series) - 1 else None)
        success_ax.plot([g.key.buffer for g in gs], [g.success for g in gs], "o-", label=f"{category} items")
    buffers = sorted({g.key.buffer for gs in series.values() for g in gs})
    for ax in (calls_ax, success_ax):
        ax.set_xticks(buffers, ["Std" if k == 0 else f"Buf {k}" for k in buffers])
        ax.legend(fontsize=8)
    calls_ax.set_yscale("log")
    calls_ax.set_ylim(bottom=0.5)
    calls_ax.set_ylabel("offline planner calls")
    success_ax.set_ylabel("success (%)")
    success_ax.set_ylim(0, 105)
    fig.suptitle("Fig. 16: buffered NDOP (bar = mean planner calls, error bar = max; tick = mean plans)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# --- the whole report -------------------------------------------------------------


@dataclass(frozen=True)
class Report:
    """A rendered report: the Markdown text and the figures written (file names)."""

    markdown: str
    figures: tuple[str, ...]
    groups: tuple[GroupStats, ...]


FIGURES = ("fig11.png", "fig15.png", "fig16.png")
REPORT_NAME = "report.md"


def render_markdown(groups: Sequence[GroupStats], sources: Sequence[str], figures: Sequence[str] = ()) -> str:
    """The report's Markdown (tables; figure links for the names in ``figures``)."""
    rows = sum(g.sets for g in groups)
    parts = [
        "# anyorder experiment report", "",
        f"{rows} results from: " + ", ".join(f"`{s}`" for s in sources), "",
        "Means and maxima are over all sets of a row, certified or not. Times are wall seconds, or CPU seconds of "
        "the process doing the work (marked CPU) for sets run under a CPU limit (`batch --cpu-limit`). "
        "Paper numbers: Wang & Hauser, Tables I-II and Sec. IX-C (1000 sets per category, APC + YCB objects).", "",
        "## Table I: NDOP container optimisation", "", table_one(groups), "",
        "## Table II: QOP in a fixed container", "", table_two(groups), "",
        "## Fig. 11: container found, offline vs NDOP", "",
    ]
    counts = fig11_counts(groups)
    if counts:
        for category, (names, offline, ndop) in counts.items():
            parts += [f"{category} items:", "", _table(("", *names), [["offline", *map(str, offline)],
                                                                      ["NDOP", *map(str, ndop)]]), ""]
    else:
        parts += ["(no NDOP container-optimisation rows)", ""]
    if "fig11.png" in figures:
        parts += ["![Fig. 11](fig11.png)", ""]
    parts += ["## Fig. 15: standard vs equivalence-class NDOP (two-class sets)", "", table_fig15(groups), ""]
    if "fig15.png" in figures:
        parts += ["![Fig. 15](fig15.png)", ""]
    parts += ["## Fig. 16: buffered NDOP", "", table_fig16(groups), ""]
    if "fig16.png" in figures:
        parts += ["![Fig. 16](fig16.png)", ""]
    parts += ["## All groups", "", table_groups(groups), ""]
    return "\n".join(parts)


def build_report(paths: Sequence[str | os.PathLike[str]], folder: str | os.PathLike[str] | None = None,
                 force: bool = False) -> Report:
    """Read results, and with ``folder`` write ``report.md`` and the PNGs there.

    Parameters
    ----------
    paths : sequence of path
        Results files.
    folder : path, optional
        Created if missing.
    force : bool
        Replace an existing report and figures in ``folder``.

    Raises
    ------
    InputError
        A missing results file, or existing report files without ``force``.

    Examples
    --------
    >>> import tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> _ = open(path, "w").write('{"id": "a", "category": "5", "mode": "ndop", "certified": true, '
    ...                           '"seconds": 2.0, "oracle_calls": 3, "plans": 2}\\n')
    >>> "| 5 | 1 | 100.0 | 2.00 / 2.00 | 3.00 / 3 | 2.00 / 2 | 96.9 |" in build_report([path]).markdown
    True
    """
    rows = load_rows(paths)
    groups = group_rows(rows)
    sources = [str(p) for p in paths]
    written: list[str] = []
    if folder is not None:
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{str(folder)!r} is not a folder")
        if not force:
            for name in (REPORT_NAME, *FIGURES):
                if (folder / name).exists():
                    raise InputError(f"{str(folder / name)!r} already exists (use --force to replace it)")
        folder.mkdir(parents=True, exist_ok=True)
        for name, plot in zip(FIGURES, (plot_fig11, plot_fig15, plot_fig16)):
            if plot(groups, folder / name):
                written.append(name)
        text = render_markdown(groups, sources, written)
        (folder / REPORT_NAME).write_text(text, encoding="utf-8")
    else:
        text = render_markdown(groups, sources)
    return Report(text, tuple(written), tuple(groups))
