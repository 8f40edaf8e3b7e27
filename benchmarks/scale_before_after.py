"""Two runs of the paper's experiments side by side: every group of one against the same group of the other.

Reads two sets of results files (``anyorder batch -o``, as ``benchmarks/experiments.py`` writes them), groups the
rows as ``anyorder report`` does (category, mode, buffer, classes, container scope), and prints one Markdown row
per group present in both: sets, success before and after (and the paper's rate where it has one), the sets
certified by one run only (of the sets both ran), timeouts, mean time (wall or CPU seconds, as each row was limited: see
:func:`anyorder.report.row_time`), planner calls and the plans of the certificate.

Usage::

    python benchmarks/scale_before_after.py --before docs/scale/*.jsonl --after docs/scale/8fcbca9/*.jsonl
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from anyorder.errors import InputError
from anyorder.report import PAPER_FIG15, GroupKey, GroupStats, group_rows, load_rows, paper_table

_CLOCK = {"cpu": "CPU s", "wall": "s", "mixed": "s (CPU and wall)"}


def paper_success(key: GroupKey) -> str:
    """The paper's success rate for a group, where it reports one.

    Examples
    --------
    >>> paper_success(GroupKey("10", "ndop", 0, "auto", "optimise")), paper_success(GroupKey("10", "ndop", 1, "auto", "optimise"))
    ('64.0', '-')
    """
    table = paper_table(key) if key.classes == "auto" else None
    if table is not None and key.category in table:
        return f"{table[key.category][0]:.1f}"
    return "-"


def _certified_ids(group: GroupStats) -> set[str]:
    return {str(r["id"]) for r in group.rows if r.get("certified")}


def _mean(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def compare(before: Sequence[GroupStats], after: Sequence[GroupStats]) -> str:
    """The Markdown table of the groups both runs have, in the report's order.

    Examples
    --------
    >>> from anyorder.report import summarise
    >>> key = GroupKey("5", "ndop", 0, "auto", "optimise")
    >>> old = summarise(key, [{"id": "a", "certified": True, "seconds": 4.0, "oracle_calls": 3, "plans": 2},
    ...                       {"id": "b", "certified": False, "seconds": 9.0, "oracle_calls": 5}])
    >>> new = summarise(key, [{"id": "a", "certified": True, "seconds": 1.0, "cpu_seconds": 1.0, "cpu_limit": 9,
    ...                        "oracle_calls": 2, "plans": 1},
    ...                       {"id": "b", "certified": True, "seconds": 2.0, "cpu_seconds": 2.0, "cpu_limit": 9,
    ...                        "oracle_calls": 2, "plans": 1}])
    >>> compare([old], [new]).splitlines()[2]
    '| 5 | ndop | 0 | auto | optimise | 2 | 50.0 -> 100.0 | 96.9 | 0 / 1 | 0 -> 0 | 6.50 s -> 1.50 CPU s | 4.00 -> 2.00 | 2.00 -> 1.00 |'
    """
    old = {g.key: g for g in before}
    header = ("Items", "Mode", "k", "Classes", "Container", "Sets", "Success (%) before -> after", "Paper (%)",
              "Certified only before / only after", "Timeouts", "Time mean", "Planner calls mean",
              "Plans of the certificate mean")
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for g in after:
        b = old.get(g.key)
        if b is None:
            continue
        both = {str(r["id"]) for r in b.rows} & {str(r["id"]) for r in g.rows}
        was, now = _certified_ids(b) & both, _certified_ids(g) & both
        sets = str(g.sets) if g.sets == b.sets else f"{b.sets} / {g.sets}"
        cells = [g.key.category, g.key.mode, str(g.key.buffer), g.key.classes, g.key.scope, sets,
                 f"{b.success:.1f} -> {g.success:.1f}", paper_success(g.key), f"{len(was - now)} / {len(now - was)}",
                 f"{b.timeouts} -> {g.timeouts}",
                 f"{b.time_mean:.2f} {_CLOCK[b.clock]} -> {g.time_mean:.2f} {_CLOCK[g.clock]}",
                 f"{b.calls_mean:.2f} -> {g.calls_mean:.2f}", f"{_mean(b.plans_mean)} -> {_mean(g.plans_mean)}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fig15_note(after: Sequence[GroupStats]) -> str:
    """The paper's planner calls of Fig. 15 beside the two-class groups of a run (one line each)."""
    out = []
    for g in after:
        if g.key.category == "10-two-class" and g.key.mode == "ndop" and g.key.buffer == 0:
            paper = PAPER_FIG15["std" if g.key.classes == "none" else "equiv"]
            out.append(f"- 10-two-class, classes {g.key.classes}: planner calls {g.calls_mean:.2f} / {g.calls_max}, "
                       f"plans of the certificate {_mean(g.plans_mean)} / {g.plans_max}; the paper {paper[0]:g} / "
                       f"{paper[1]:g} planner calls")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", nargs="+", type=Path, required=True, help="results files of the earlier run")
    parser.add_argument("--after", nargs="+", type=Path, required=True, help="results files of the later run")
    args = parser.parse_args(argv)
    try:
        before, after = group_rows(load_rows(args.before)), group_rows(load_rows(args.after))
    except InputError as exc:  # a missing or unreadable results file: one line, as the CLI answers
        print(f"{parser.prog}: {exc}", file=sys.stderr)
        return 2
    print(compare(before, after))
    note = fig15_note(after)
    if note:
        print()
        print(note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
