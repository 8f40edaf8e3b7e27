"""Batch faults: workers die with their parent, one results file takes one batch, CPU limits are recorded."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from conftest import EXAMPLES, SLOW_ITEMS, anyorder, refused, start_anyorder


def _dataset(tmp_path, sets: int = 4):
    items = json.loads((EXAMPLES / "four-items.json").read_text())
    path = tmp_path / "d.jsonl"
    path.write_text("".join(json.dumps({"id": f"s-{k}", "category": "5", "items": items}) + "\n"
                            for k in range(sets)))
    return path


def _children(pid: int) -> set[int]:
    found = set()
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                found.update(int(p) for p in fh.read().split())
        except OSError:
            pass
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _wait_for(condition, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.2)
    return condition()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(tmp_path, how) -> None:
    batch = start_anyorder("batch", _dataset(tmp_path), "-o", tmp_path / "r.jsonl", "--workers", "2",
                           "--time-limit", "120", "--quiet")
    try:
        assert _wait_for(lambda: len(_children(batch.pid)) >= 2, 90), batch.stderr
        workers = _children(batch.pid)
    finally:
        batch.send_signal(how)
        batch.wait(timeout=30)
    assert _wait_for(lambda: not any(_alive(p) for p in workers), 10), [p for p in workers if _alive(p)]


def test_a_second_batch_on_one_results_file_is_refused(tmp_path) -> None:
    results = tmp_path / "r.jsonl"
    first = start_anyorder("batch", _dataset(tmp_path), "-o", results, "--workers", "0", "--time-limit", "120",
                           "--quiet")
    try:
        assert _wait_for(results.exists, 60)
        time.sleep(0.5)
        refused(anyorder("batch", _dataset(tmp_path), "-o", results, "--workers", "0", "--quiet"),
                "another batch is writing")
    finally:
        first.kill()
        first.wait(timeout=30)


def test_cpu_limit_is_a_timeout_recorded_in_each_row(tmp_path) -> None:
    path = tmp_path / "d.jsonl"
    items = json.loads(SLOW_ITEMS.read_text())
    path.write_text(json.dumps({"id": "slow", "category": "5", "items": items}) + "\n"
                    + json.dumps({"id": "quick", "category": "5", "items": {"items": ["box:0.1,0.1,0.1"]}}) + "\n")
    # 2 CPU seconds: the first set a process runs pays about one second of warm-up (imports, first meshes)
    run = anyorder("batch", path, "-o", tmp_path / "r.jsonl", "--workers", "0", "--cpu-limit", "2", "--quiet",
                   timeout=120)
    assert run.code == 0, run.err
    rows = {r["id"]: r for r in map(json.loads, (tmp_path / "r.jsonl").read_text().splitlines())}
    assert rows["slow"]["timed_out"] is True and rows["slow"]["certified"] is False
    assert rows["slow"]["error"] is None
    # The search stopped itself on the CPU clock, so the row keeps what it tried before the limit.
    assert rows["slow"]["attempts"] and rows["slow"]["attempts"][-1][1] == "timeout"
    assert rows["slow"]["oracle_calls"] >= 1
    # The limit was reached (an upper bound would time the machine: a C solver call may finish past it).
    assert rows["slow"]["cpu_seconds"] >= 1.9
    assert rows["quick"]["certified"] is True and rows["quick"]["timed_out"] is False
    assert all(r["cpu_limit"] == 2.0 for r in rows.values())


def test_cpu_limit_and_time_limit_together_are_refused(tmp_path) -> None:
    refused(anyorder("batch", _dataset(tmp_path, 1), "-o", tmp_path / "r.jsonl", "--workers", "0",
                     "--cpu-limit", "5", "--time-limit", "5", "--quiet"), "not both")


def test_cpu_limit_is_refused_with_dask(tmp_path) -> None:
    refused(anyorder("batch", _dataset(tmp_path, 1), "-o", tmp_path / "r.jsonl", "--dask", "local",
                     "--cpu-limit", "5", "--quiet"), "--cpu-limit")


def test_large_to_small_takes_its_time_limit_from_the_cpu_limit(tmp_path) -> None:
    results = tmp_path / "r.jsonl"
    run = anyorder("batch", _dataset(tmp_path, 1), "-o", results, "--workers", "0", "--strategy", "large-to-small",
                   "--cpu-limit", "30", "--quiet", timeout=120)
    assert run.code == 0, run.err
    row = json.loads(results.read_text().splitlines()[0])
    # The largest box was tried first: large-to-small ran, on the CPU clock.
    assert row["attempts"][0][0] == "shipping-box" and row["cpu_limit"] == 30.0


def test_large_to_small_without_any_limit_is_refused(tmp_path) -> None:
    refused(anyorder("batch", _dataset(tmp_path, 1), "-o", tmp_path / "r.jsonl", "--workers", "0",
                     "--strategy", "large-to-small", "--quiet"), "needs --time-limit or --cpu-limit")


def test_certify_refuses_large_to_small_without_a_limit_before_reading_the_items(tmp_path) -> None:
    # The items are never read: a file that is no items file gets the strategy's message, not the file's.
    (tmp_path / "bad.json").write_text("not json\n")
    refused(anyorder("certify", tmp_path / "bad.json", "--strategy", "large-to-small", "-o", tmp_path / "c.json"),
            "large-to-small strategy needs a time limit")
    assert not (tmp_path / "c.json").exists()
    # With a limit the same command gets as far as the items.
    refused(anyorder("certify", tmp_path / "bad.json", "--strategy", "large-to-small", "--time-limit", "5",
                     "-o", tmp_path / "c.json"), "bad.json")
