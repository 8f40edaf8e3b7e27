"""benchmarks/fig14_sessions.py reads back the markdown tables it prints (the source of docs/fig14.png)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

spec = importlib.util.spec_from_file_location(
    "fig14_sessions", Path(__file__).parents[2] / "benchmarks" / "fig14_sessions.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)

labels = [label for label, *_ in bench.VARIANTS]
cells = st.builds(
    lambda plans, cs, ms, capped: {"plans": plans, "verify_calls": 1, "verify_seconds": ms / 1000,
                                   "seconds": float("nan") if capped else cs / 100, "capped": "time" if capped else "",
                                   "peak_mib": 0.0},
    st.integers(1, 10**6), st.integers(0, 10**5), st.integers(0, 10**6).map(lambda k: k / 1000), st.booleans())
keys = st.tuples(st.sampled_from([1.0, 0.5]), st.sampled_from(labels), st.integers(4, 12),
                 st.sampled_from(["sat", "recursive"]), st.sampled_from(["old", "new"]))


def _same(a: dict, b: dict) -> bool:
    return (a["plans"] == b["plans"] and a["capped"] == b["capped"]
            and abs(a["verify_seconds"] - b["verify_seconds"]) < 1e-9
            and (a["capped"] or abs(a["seconds"] - b["seconds"]) < 1e-9))


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(keys, cells, min_size=1, max_size=20), st.dictionaries(keys, cells, max_size=6))
def test_tables_read_back_and_later_tables_win(results: dict, later: dict) -> None:
    text = "## Some section\n\n" + bench.tables(results, markdown=True)
    text += "\n| p | variant | old loop: largest n |\n|---|---|---|\n| 1.0 | Std | n = 6 |\n"  # another kind of table
    assert set(bench.read_tables(text)) == set(results)
    assert all(_same(bench.read_tables(text)[k], c) for k, c in results.items())
    both = bench.read_tables(text + "\n" + bench.tables(later, markdown=True))
    assert set(both) == set(results) | set(later)
    assert all(_same(both[k], later.get(k, results.get(k))) for k in both)


def test_a_cell_is_stopped_at_its_budget_by_the_childs_own_clock() -> None:
    import resource

    src = str(Path(__file__).parents[2] / "src")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    capped = bench.run_cell(src, 9, 1.0, 0, 0, "sat", 1.0)  # Std, p = 1, n = 9: 362,880 plans, far past 1 s
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    child_cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    assert capped["capped"] == "time" and capped["seconds"] == 1.0 and 0 < capped["plans"] < 362_880
    # the kernel's backstop would stop it only at 1.5 x 1 + 10 CPU s (imports included): the watchdog did
    assert child_cpu < 8.0
    done = bench.run_cell(src, 4, 1.0, 0, 0, "sat", 30.0)
    assert done["capped"] == "" and done["plans"] == 24
