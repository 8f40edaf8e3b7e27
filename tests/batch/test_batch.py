"""Batch runs: pure tasks, the results file, resuming after a kill, process pool versus a Dask cluster."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import psutil
import pytest

from anyorder.batch import BatchConfig, ResultsWriter, make_task, read_results, run_batch, run_one, save_document
from anyorder.cli import main
from anyorder.datasets import DatasetRecord, write_dataset
from anyorder.errors import InputError
from anyorder.model import Container
from anyorder.options import CertifyOptions, OracleOptions

BOXES = (Container("s", 0.3, 0.3, 0.3), Container("l", 0.6, 0.5, 0.4))
COMPARED = ("certified", "container", "plans", "oracle_calls", "classes_used", "n_items", "error")


def _records(n: int, size: int = 5, prefix: str = "t") -> list[DatasetRecord]:
    out = []
    for k in range(n):
        entries = [f"box:0.05,0.05,{0.01 * (j + 1) + 0.001 * k:g}" for j in range(size)]
        if k % 3 == 0:  # some sets with two interchangeable items
            entries[-1] = entries[0]
        out.append(DatasetRecord(f"{prefix}-{k:04d}", "5", {"items": entries}, "s"))
    return out


SYNTHETIC = OracleOptions("synthetic", keep_probability=0.5, seed=7)


def _config(container: str | None = None, certificates: str | None = None, **options) -> BatchConfig:
    return BatchConfig(CertifyOptions(oracle=SYNTHETIC, **options), container=container, catalogue=BOXES,
                       certificates=certificates)


def _by_id(rows: list[dict]) -> dict[str, tuple]:
    return {r["id"]: tuple(r[k] for k in COMPARED) for r in rows}


def test_run_one_is_a_pure_function_of_its_task() -> None:
    task = make_task(_records(1)[0], _config())
    json.dumps(task)  # everything in is JSON
    first, second = run_one(task), run_one(json.loads(json.dumps(task)))
    json.dumps(first)  # everything out is JSON
    assert _by_id([first]) == _by_id([second])
    assert first["certified"] and first["container"] == "s" and first["plans"] >= 1
    assert first["oracle_calls"] >= first["plans"]
    other = BatchConfig(CertifyOptions(oracle=OracleOptions("synthetic", seed=8)), catalogue=BOXES)
    other_seed = run_one(make_task(_records(1)[0], other))
    assert other_seed["n_items"] == first["n_items"]


def test_run_one_reports_errors_in_the_row() -> None:
    bad = DatasetRecord("bad", "5", {"items": ["ycb:no_such_object"]}, None)
    row = run_one(make_task(bad, _config()))
    assert row["certified"] is False and row["error"].startswith("InputError: ") and "no_such_object" in row["error"]
    missing = run_one(make_task(_records(1)[0], _config(container="nope")))
    assert "unknown container 'nope'" in missing["error"]


def test_run_one_records_mode_buffer_classes_and_timeouts() -> None:
    record = _records(1)[0]
    row = run_one(make_task(record, _config(mode="qop", container="l", buffer=1, classes="none")))
    assert (row["mode"], row["buffer"], row["classes"], row["requested_container"]) == ("qop", 1, "none", "l")
    assert row["classes_used"] is False and row["certified"] and row["nodes"] >= 1
    auto = run_one(make_task(record, _config()))
    assert auto["classes_used"] is True  # record 0 repeats an item


def test_process_pool_and_dask_cluster_give_the_same_results(tmp_path) -> None:
    records = _records(8)
    serial, pool, cluster = tmp_path / "serial.jsonl", tmp_path / "pool.jsonl", tmp_path / "dask.jsonl"
    run_batch(records, serial, _config(), workers=0)
    run_batch(records, pool, _config(), workers=2)
    summary = run_batch(records, cluster, _config(), workers=2, dask="local")
    assert summary.done == 8 and summary.skipped == 0
    rows = [read_results(p) for p in (serial, pool, cluster)]
    for found in rows:
        assert sorted(r["id"] for r in found) == [r.id for r in records]
    assert _by_id(rows[0]) == _by_id(rows[1]) == _by_id(rows[2])
    assert summary.certified == sum(r["certified"] for r in rows[2])


def test_dask_scheduler_address_and_a_dying_worker(tmp_path) -> None:
    from dask.distributed import LocalCluster

    records = _kill_records(10)
    reference = tmp_path / "serial.jsonl"
    run_batch(records, reference, _config(), workers=0)
    killed: list[int] = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        pids = [nanny.process.pid for nanny in cluster.workers.values()]

        def kill_one_worker(event: dict) -> None:
            if not killed and event["done"].startswith("2/"):
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        path = tmp_path / "tcp.jsonl"
        summary = run_batch(records, path, _config(), dask=cluster.scheduler_address, progress=kill_one_worker)
    assert killed and summary.done == 10
    rows = read_results(path)
    assert Counter(r["id"] for r in rows) == Counter(r.id for r in records)
    assert _by_id(rows) == _by_id(read_results(reference))


def test_dask_address_is_checked() -> None:
    with pytest.raises(InputError, match="--dask takes"):
        run_batch(_records(1), "unused.jsonl", _config(), dask="http://x")


def test_partial_last_line_is_ignored_and_replaced(tmp_path) -> None:
    records = _records(4)
    path = tmp_path / "r.jsonl"
    run_batch(records[:2], path, _config(), workers=0)
    with open(path, "a") as fh:
        fh.write('{"id": "t-0002", "certified": tr')  # a crash mid-write
    assert [r["id"] for r in read_results(path)] == ["t-0000", "t-0001"]
    summary = run_batch(records, path, _config(), workers=0)
    assert (summary.skipped, summary.done) == (2, 2)
    lines = path.read_text().splitlines()
    assert [json.loads(line)["id"] for line in lines] == ["t-0000", "t-0001", "t-0002", "t-0003"]


def test_a_damaged_middle_line_is_an_input_error(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('{"id": "a"}\nnot json\n{"id": "b"}\n')
    with pytest.raises(InputError, match="line 2"):
        read_results(path)


def test_results_writer_appends_durable_lines(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path) as out:
        out.write({"id": "a", "mode": "ndop", "certified": True})
        assert path.read_text() == '{"id": "a", "mode": "ndop", "certified": true}\n'  # visible before close
    with ResultsWriter(path) as out:
        out.write({"id": "b", "mode": "ndop", "certified": False})
    assert [r["id"] for r in read_results(path)] == ["a", "b"]


def test_certificates_are_written_and_never_overwritten(tmp_path) -> None:
    records = _records(3)
    folder = tmp_path / "certs"
    folder.mkdir()
    (folder / "t-0001.json").write_text("a user's file\n")
    run_batch(records, tmp_path / "r.jsonl", _config(certificates=str(folder)), workers=0)
    rows = {r["id"]: r for r in read_results(tmp_path / "r.jsonl")}
    assert (folder / "t-0001.json").read_text() == "a user's file\n"
    assert rows["t-0001"]["certificate"] == str(folder / "t-0001.1.json")
    for row in rows.values():
        doc = json.loads(Path(row["certificate"]).read_text())
        assert doc["format"] == "anyorder-certificate/1"
        assert "document" not in row
    assert save_document({"format": "anyorder-attempt/1"}, folder, "x", False).endswith("x.attempt.json")


def _write_dataset(tmp_path: Path, records: list[DatasetRecord]) -> Path:
    path = tmp_path / "d.jsonl"
    write_dataset(iter(records), path)
    return path


def _start_batch(dataset: Path, results: Path, workers: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "anyorder.cli", "batch", str(dataset), "-o", str(results), "--oracle", "synthetic",
           "--keep-probability", "0.5", "--seed", "7", "--workers", str(workers), "--quiet"]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=_interruptible)


def _interruptible() -> None:
    """Ctrl-C as at a terminal: a suite started in the background by a shell inherits SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_lines(path: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count("\n") >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"batch ended early: {proc.stderr.read().decode()}")
        time.sleep(0.05)
    pytest.fail("batch made no progress")


def _kill_records(n: int) -> list[DatasetRecord]:
    """Two quick sets, then sets of 30 items (about half a second each), so the batch is still running
    when a test interrupts it after the first lines, however fast the quick sets are."""
    return [DatasetRecord(f"k-{k:04d}", "5", {"items": [f"box:0.04,0.04,{0.01 + 0.001 * (j + 10 * k):g}"
                                                        for j in range(5 if k < 2 else 30)]}, "s")
            for k in range(n)]


class RunningBatch(NamedTuple):
    records: list[DatasetRecord]
    dataset: Path
    results: Path
    proc: subprocess.Popen


def _running_batch(tmp_path: Path, workers: int, lines: int) -> RunningBatch:
    """A CLI batch over 16 records in its own process group, once ``lines`` results are written."""
    records = _kill_records(16)
    dataset, results = _write_dataset(tmp_path, records), tmp_path / "r.jsonl"
    proc = _start_batch(dataset, results, workers=workers)
    _wait_for_lines(results, lines, proc)
    return RunningBatch(records, dataset, results, proc)


def test_resume_after_killing_the_batch(tmp_path) -> None:
    records, dataset, results, proc = _running_batch(tmp_path, workers=1, lines=3)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = read_results(results)
    assert 3 <= len(finished) < len(records), "the kill should land mid-run"
    assert main(["batch", str(dataset), "-o", str(results), "--oracle", "synthetic", "--keep-probability", "0.5",
                 "--seed", "7", "--workers", "0", "--quiet"]) == 0
    rows = read_results(results)
    assert Counter(r["id"] for r in rows) == Counter(r.id for r in records)  # each id exactly once
    assert rows[: len(finished)] == finished  # nothing finished was lost or changed
    clean = tmp_path / "clean.jsonl"
    run_batch(records, clean, BatchConfig(CertifyOptions(oracle=SYNTHETIC)), workers=0)
    assert _by_id(rows) == _by_id(read_results(clean))


def test_ctrl_c_stops_promptly_and_keeps_what_finished(tmp_path) -> None:
    records, _, results, proc = _running_batch(tmp_path, workers=2, lines=2)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert "interrupted" in proc.stderr.read().decode()
    finished = read_results(results)
    assert len(finished) >= 2 and path_ends_with_newline(results)
    run_batch(records, results, BatchConfig(CertifyOptions(oracle=SYNTHETIC)), workers=0)
    assert Counter(r["id"] for r in read_results(results)) == Counter(r.id for r in records)


def path_ends_with_newline(path: Path) -> bool:
    return path.read_bytes().endswith(b"\n")


def test_resuming_with_other_settings_is_refused(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    run_batch(_records(2), path, _config(), workers=0)
    with pytest.raises(InputError, match="other settings.*buffer 0 \\(asked 1\\)"):
        run_batch(_records(3), path, _config(buffer=1), workers=0)
    assert len(read_results(path)) == 2


def test_killing_a_pool_worker_loses_and_repeats_nothing(tmp_path) -> None:
    records, _, results, proc = _running_batch(tmp_path, workers=2, lines=2)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert workers, "the pool has worker processes"
    workers[0].kill()
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()
    rows = read_results(results)
    assert Counter(r["id"] for r in rows) == Counter(r.id for r in records)
    assert not any(r["error"] for r in rows)


def test_cli_batch_reports_and_resumes(tmp_path, capsys) -> None:
    dataset = _write_dataset(tmp_path, _records(3))
    results = tmp_path / "r.jsonl"
    args = ["batch", str(dataset), "-o", str(results), "--oracle", "synthetic", "--workers", "0"]
    assert main(args) == 0
    assert "3 sets run, 0 already done, 3/3 certified" in capsys.readouterr().err
    assert main(args) == 0
    assert "0 sets run, 3 already done, 3/3 certified" in capsys.readouterr().err
    assert len(read_results(results)) == 3
    assert main(args[:1] + [str(tmp_path / "missing.jsonl")] + args[2:]) == 2
    assert main(["batch", str(dataset), "-o", str(dataset), "--oracle", "synthetic"]) == 2
    assert main(args + ["--dask", "nowhere"]) == 2
    assert main(args + ["--container", "nope"]) == 2


@pytest.mark.parametrize("dask", [None, "local"])
def test_worker_warnings_are_said_once_per_run_on_one_line(tmp_path, dask) -> None:
    import io

    from anyorder.notices import LOGGER, new_run, print_notices

    cup = str(Path(__file__).parents[1] / "data" / "meshes" / "open_cup.stl")
    records = [DatasetRecord(f"cup-{k}", "5", {"items": [{"source": cup, "density": 400.0 + k}]}, "s")
               for k in range(3)]
    config = BatchConfig(CertifyOptions(), container="s", catalogue=BOXES)
    said = io.StringIO()
    saved = LOGGER.handlers[:]
    print_notices(said)
    new_run()
    try:
        run_batch(records, tmp_path / "r.jsonl", config, workers=2, dask=dask)
    finally:
        LOGGER.handlers[:] = saved
    lines = said.getvalue().splitlines()
    hull = [line for line in lines if "open_cup.stl" in line]
    assert len(hull) == 1 and hull[0].startswith("anyorder: warning: the mesh of ") and "convex hull" in hull[0]
    rows = read_results(tmp_path / "r.jsonl")
    assert len(rows) == 3 and not any("notices" in r for r in rows)
