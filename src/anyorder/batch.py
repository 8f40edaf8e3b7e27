"""Certify many item sets at once: a local process pool by default, a Dask cluster on request.

Every item set becomes a *task*, a JSON-able dict holding everything needed
(items, catalogue, mode, oracle settings, time limit), and :func:`run_one`
turns a task into a result row: a pure function, so any worker process on any
machine can run any task, and a task whose worker dies can be rerun elsewhere.
The synthetic oracle is seeded from the batch seed and the set's id, so a set
gets the same answer wherever it runs.

Results are appended to a JSON-lines file as each set finishes, flushed and
fsynced line by line.  :func:`run_batch` skips the ids already in the file and
drops a partial last line left by a crash, so an interrupted batch is resumed
by running it again: nothing finished is lost or repeated.

A result row::

    {"id": "5-0007", "category": "5", "mode": "ndop", "buffer": 0, "classes": "auto",
     "classes_used": false, "requested_container": null, "n_items": 5, "certified": true,
     "container": "mailer", "offline_container": "mailer", "seconds": 3.2, "oracle_calls": 2,
     "plans": 1, "nodes": null, "timed_out": false, "attempts": [...], "oracle": "heightmap",
     "certificate": "certs/5-0007.json", "error": null, "time_limit": 60.0, "cpu_limit": null,
     "cpu_seconds": 3.1}

``timed_out`` is true when the time limit (wall-clock ``time_limit`` or, with
``cpu_limit``, CPU seconds of the working process) stopped the set before an
answer: such a set is neither certified nor refuted.  One batch at a time holds
a results file (an exclusive lock), and pool workers die with their parent.
"""

from __future__ import annotations

import contextlib
import functools
import json
import multiprocessing
import os
import signal
import time
import traceback
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anyorder.certify.planners import connect_dask
from anyorder.datasets import DatasetRecord
from anyorder.deadline import cpu_clock, deadline_after, remaining
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import Container
from anyorder.options import CertifyOptions, OracleOptions

_POOL_RESTARTS = 3
_LOCK_FD: int | None = None  # the results lock this process holds (closed in forked workers)
_PLANNERS: dict[OracleOptions, Any] = {}


@dataclass(frozen=True)
class BatchConfig:
    """How every set of a batch is certified (see ``anyorder batch --help``).

    Attributes
    ----------
    options : CertifyOptions
        Mode, engine, buffer, classes, caps, time limit per set, oracle settings.
    container : str or None
        Certify in this container only (default: container optimisation).
    catalogue : tuple of Container
        The container catalogue (empty: the built-in one).
    certificates : str or None
        Folder where each set's certificate or refuted attempt is written.

    Examples
    --------
    >>> BatchConfig(CertifyOptions(mode="qop"), container="shipping-box").options.mode
    'qop'
    """

    options: CertifyOptions = field(default_factory=CertifyOptions)
    container: str | None = None
    catalogue: tuple[Container, ...] = field(default_factory=tuple)
    certificates: str | None = None
    cpu_limit: float | None = None

    def __post_init__(self) -> None:
        if self.cpu_limit is not None and (isinstance(self.cpu_limit, bool) or not self.cpu_limit > 0):
            raise InputError(f"the CPU limit must be positive, got {self.cpu_limit!r}")
        if self.cpu_limit is not None and self.options.time_limit is not None:
            raise InputError("give --time-limit (wall seconds) or --cpu-limit (CPU seconds), not both")
        if self.options.strategy == "large-to-small" and self.options.time_limit is None and self.cpu_limit is None:
            raise InputError("the large-to-small strategy needs --time-limit or --cpu-limit")


def make_task(record: DatasetRecord, config: BatchConfig, base_dir: str | None = None) -> dict[str, Any]:
    """Everything :func:`run_one` needs for one set, as plain JSON data.

    Examples
    --------
    >>> rec = DatasetRecord("s-0000", "s", {"items": ["box:0.1,0.1,0.1"]}, "c")
    >>> synthetic = CertifyOptions(oracle=OracleOptions("synthetic"))
    >>> task = make_task(rec, BatchConfig(synthetic, catalogue=(Container("c", 1, 1, 1),)))
    >>> task["id"], task["config"]["catalogue"][0]["name"]
    ('s-0000', 'c')
    """
    config_data = {
        "options": config.options.to_json(),
        "container": config.container,
        "cpu_limit": config.cpu_limit,
        "catalogue": [{"name": c.name, "length": c.length, "width": c.width, "height": c.height}
                      for c in config.catalogue],
    }
    return {"id": record.id, "category": record.category, "items": record.items,
            "offline_container": record.offline_container, "base_dir": base_dir,
            "want_document": config.certificates is not None, "config": config_data}


def task_seed(seed: int, set_id: str) -> int:
    """The synthetic oracle's seed for one set: the same on every worker.

    Examples
    --------
    >>> task_seed(0, "5-0001") == task_seed(0, "5-0001") != task_seed(1, "5-0001")
    True
    """
    return (int(seed) * 1_000_003 + zlib.crc32(set_id.encode())) % (2**32)


def _oracle(settings: OracleOptions, set_id: str) -> Any:
    if settings.kind == "synthetic":
        return settings.build(seed=task_seed(settings.seed, set_id))
    # A heightmap planner is reused by every set a worker runs: what it keeps (settling answers, grasps) gives the
    # answers a fresh planner computes, so a set's row does not depend on the sets the worker ran before.
    if settings not in _PLANNERS:
        _PLANNERS[settings] = settings.build()
    return _PLANNERS[settings]


def _catalogue(config: Mapping[str, Any]) -> list[Container]:
    from anyorder.oracle.catalogue import catalogue_from_data, default_catalogue, find_container

    boxes = catalogue_from_data(config["catalogue"]) if config["catalogue"] else default_catalogue()
    return [find_container(boxes, config["container"])] if config["container"] else boxes


def run_one(task: Mapping[str, Any]) -> dict[str, Any]:
    """Certify one set; never raises: a failure is a row with ``error`` set.

    Parameters
    ----------
    task : dict
        From :func:`make_task`.

    Returns
    -------
    dict
        The result row (module docstring); with ``want_document`` also
        ``"document"``, the certificate or refuted-attempt dict (the caller
        saves it and drops the key).

    Examples
    --------
    >>> rec = DatasetRecord("s-0000", "s", {"items": ["3 x box:0.1,0.1,0.1"]}, "c")
    >>> synthetic = CertifyOptions(oracle=OracleOptions("synthetic"))
    >>> row = run_one(make_task(rec, BatchConfig(synthetic, catalogue=(Container("c", 1, 1, 1),))))
    >>> row["certified"], row["container"], row["n_items"], row["error"]
    (True, 'c', 3, None)
    """
    from anyorder.notices import collected

    with collected() as said:
        row = _run_one(task)
    if said:
        row["notices"] = said
    return row


def _run_one(task: Mapping[str, Any]) -> dict[str, Any]:
    config = task["config"]
    row = _base_row(task)
    import anyorder.certify.pipeline  # noqa: F401  (imported before the clocks start: not the set's work)
    import anyorder.oracle.planner  # noqa: F401

    limit = config.get("cpu_limit")
    if limit is not None:
        _compile_kernels()
    start = time.perf_counter()
    cpu_start = time.process_time()
    try:
        # The search itself stops at the limit on the CPU clock, keeping what it did; the timer is a backstop
        # for work that does not look at the clock.
        clock = cpu_clock() if limit is not None else contextlib.nullcontext()
        with cpu_limit(None if limit is None else limit + _CPU_GRACE), clock:
            return _certify_task(task, row, start)
    except TimeLimitReached:  # out of CPU seconds: not a refutation
        row.update({"seconds": round(time.perf_counter() - start, 6), "timed_out": True})
        return row
    finally:
        row["cpu_seconds"] = round(time.process_time() - cpu_start, 6)


def _certify_task(task: Mapping[str, Any], row: dict[str, Any], start: float) -> dict[str, Any]:
    config = task["config"]
    try:
        from anyorder.certify.pipeline import certify_item_set, resolve_classes
        from anyorder.oracle.items import items_from_json

        options = CertifyOptions.from_json(config["options"])
        if config.get("cpu_limit") is not None:  # measured on the CPU clock of the block around this call
            options = options.replace(time_limit=config["cpu_limit"])
        deadline = deadline_after(options.time_limit)  # the limit covers loading the items too
        items = items_from_json(task["items"], task.get("base_dir")).items
        row["n_items"] = len(items)
        if deadline is not None:
            options = options.replace(time_limit=max(remaining(deadline), 1e-3))
        row["classes_used"] = resolve_classes(items, options.classes) is not None
        outcome = certify_item_set(items, _catalogue(config), _oracle(options.oracle, task["id"]), options)
    except TimeLimitReached:
        raise
    except Exception as exc:  # a batch must outlive one bad set; the row says what went wrong
        row["seconds"] = round(time.perf_counter() - start, 6)
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        row["traceback"] = traceback.format_exc(limit=4)
        return row
    stats = outcome.stats
    row.update({
        "certified": outcome.certified,
        "container": outcome.container.name if outcome.container is not None else None,
        "seconds": stats.get("seconds", round(time.perf_counter() - start, 6)),
        "oracle_calls": stats.get("oracle_calls", 0),
        "plans": stats.get("plans"),
        "nodes": stats.get("nodes"),
        "timed_out": outcome.timed_out,
        "attempts": [[a.container, a.outcome] for a in outcome.choice.attempts],
    })
    if task.get("want_document"):
        row["document"] = outcome.document
    return row


# CPU seconds past the limit before the backstop timer interrupts a search that has not stopped by itself.
_CPU_GRACE = 2.0


@functools.cache
def _compile_kernels() -> None:
    # numba compiles the proof kernel, the triangle grid's loops and the sweeps' near test on a machine's first
    # use (tens of seconds, then seconds to load from the disk cache in each new process): not a set's work, and
    # the CPU limit's backstop timer must not interrupt the compiler (its error would end the set, not a timeout).
    from anyorder.oracle.triangle_grid import compile_kernels
    from anyorder.proofs.drup import elaborate_lrat

    elaborate_lrat([[1, 2], [-1, 2], [1, -2], [-1, -2]], ["2 0", "0"])
    compile_kernels()


class _OutOfCpu(BaseException):
    """Raised by the SIGXCPU handler; a BaseException so that no ``except Exception`` in the work swallows it."""


@contextlib.contextmanager
def cpu_limit(seconds: float | None) -> Iterator[None]:
    """Stop the work after ``seconds`` of this process's CPU time, as :class:`TimeLimitReached`.

    A profiling timer (``ITIMER_PROF``: user and system time of the process) raises SIGPROF when
    the CPU seconds are spent; the work is interrupted the next time Python code runs (a call
    inside a C solver finishes first).  CPU seconds do not depend on the machine's load, so a batch
    run with a CPU limit gives the same answers on a busy machine.  Main thread only (the pool
    workers' and ``workers=0``).

    Examples
    --------
    >>> with cpu_limit(None):
    ...     pass
    """
    if seconds is None:
        yield
        return

    def out_of_cpu(signum: int, frame: Any) -> None:
        raise _OutOfCpu()

    previous = signal.signal(signal.SIGPROF, out_of_cpu)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    except _OutOfCpu:
        raise TimeLimitReached(seconds) from None
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, previous)


# --- the results file ------------------------------------------------------------


# The fields every result row has, and the types they take (None allowed where a set has no value).
_ROW_TYPES: dict[str, tuple[type, ...]] = {
    "id": (str,), "mode": (str,), "certified": (bool,), "buffer": (int,), "seconds": (int, float),
    "oracle_calls": (int,), "plans": (int, type(None)), "nodes": (int, type(None)), "timed_out": (bool,),
    "container": (str, type(None)), "offline_container": (str, type(None)), "category": (str,),
    "error": (str, type(None)), "cpu_seconds": (int, float, type(None)),
}
_ROW_REQUIRED = ("id", "mode", "certified")
_DATASET_RECORD = "a dataset record, not a result row (no certified)"


def row_problem(row: Any) -> str | None:
    """What makes ``row`` not a result row, or None.

    Examples
    --------
    >>> row_problem({"id": "a", "mode": "ndop", "certified": True, "seconds": "x"})
    "'seconds' must be a number, got 'x'"
    >>> row_problem({"id": "a", "category": "5", "items": ["ycb:062_dice"]})
    'a dataset record, not a result row (no certified)'
    """
    if not isinstance(row, dict):
        return "not a JSON object"
    missing = [k for k in _ROW_REQUIRED if k not in row]
    if missing:
        if "items" in row and "certified" not in row:
            return _DATASET_RECORD
        return f"not a result row (no {', '.join(missing)})"
    for key, types in _ROW_TYPES.items():
        value = row.get(key)
        if key in row and (not isinstance(value, types) or (isinstance(value, bool) and bool not in types)):
            kind = "a number" if float in types else " or ".join(
                {str: "a string", bool: "true or false", int: "a whole number", type(None): "null"}[t] for t in types)
            return f"{key!r} must be {kind}, got {value!r}"
    return None


def read_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The complete rows of a results file (a torn last line from a crash is ignored).

    A last line without its final newline counts if it is a whole row.

    Raises
    ------
    InputError
        A line that is not a result row (with its line number), such as a dataset file given instead.

    Examples
    --------
    >>> import tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> _ = open(path, "w").write('{"id": "a", "mode": "ndop", "certified": true}\\n{"id": "b", "cert')
    >>> [r["id"] for r in read_results(path)]
    ['a']
    """
    from anyorder.instance import read_json_lines
    from anyorder.limits import one_line

    path = Path(path)
    if not path.exists():
        return []
    rows, problems = [], []
    for number, row in read_json_lines(path, "results file", torn_tail_ok=True):
        problem = row_problem(row)
        if problem is not None:
            problems.append(f"line {number}: {problem}")
        else:
            rows.append(row)
    if problems and not rows and all(p.endswith(_DATASET_RECORD) for p in problems):
        raise InputError(f"{path} is a dataset file, not a results file (run 'anyorder batch' on it first)")
    if problems:
        raise InputError(f"{path} is not a results file: " + one_line(problems, "bad lines"))
    return rows


class ResultsWriter:
    """Append rows to a results file, one durable line each (flush + fsync).

    Opening drops a partial last line, so appending never glues onto a torn row.

    Examples
    --------
    >>> import tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> with ResultsWriter(path) as out:
    ...     out.write({"id": "a", "mode": "ndop", "certified": True})
    >>> read_results(path)[0]["certified"]
    True
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if self.path.exists():
            data = self.path.read_bytes()
            end = data.rfind(b"\n") + 1
            if end != len(data):
                with open(self.path, "r+b") as fh:
                    if _is_row(data[end:]):
                        fh.seek(0, os.SEEK_END)
                        fh.write(b"\n")  # a whole row that only lacks its newline is kept
                    else:
                        fh.truncate(end)
        self.handle = open(self.path, "a", encoding="utf-8")

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row and make it durable before returning."""
        self.handle.write(json.dumps(row, sort_keys=False) + "\n")
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def close(self) -> None:
        """Close the file."""
        self.handle.close()

    def __enter__(self) -> "ResultsWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _is_row(line: bytes) -> bool:
    try:
        return row_problem(json.loads(line)) is None
    except (ValueError, RecursionError):
        return False


def save_document(document: Mapping[str, Any], folder: str | os.PathLike[str], set_id: str, certified: bool) -> str:
    """Write a set's certificate (``<id>.json``) or refuted attempt (``<id>.attempt.json``); returns the path.

    An existing file is never replaced: the new one gets ``.1``, ``.2``, ... before ``.json``.

    Examples
    --------
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> os.path.basename(save_document({"format": "x"}, folder, "5-0001", True))
    '5-0001.json'
    >>> os.path.basename(save_document({"format": "x"}, folder, "5-0001", True))
    '5-0001.1.json'
    """
    from anyorder.proofs.certificate import save_certificate

    from anyorder.limits import safe_name_problem

    problem = safe_name_problem(set_id)
    if problem is not None:
        raise InputError(f"set id {problem}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = set_id if certified else f"{set_id}.attempt"
    path = folder / f"{stem}.json"
    n = 0
    while path.exists():
        n += 1
        path = folder / f"{stem}.{n}.json"
    tmp = folder / f".{path.name}.part"
    save_certificate(document, tmp)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return str(path)


# --- running ------------------------------------------------------------------------


@dataclass
class BatchSummary:
    """What a :func:`run_batch` call did.

    Attributes
    ----------
    total : int
        Sets in the dataset.
    skipped : int
        Already in the results file when the run started.
    done : int
        Finished in this run.
    certified : int
        Certified among all rows of the file (old and new).
    errors : int
        Rows of this run with an error.
    seconds : float
    """

    total: int
    skipped: int
    done: int = 0
    certified: int = 0
    errors: int = 0
    seconds: float = 0.0


class _Tracker:
    """Counts, rate and ETA for the progress line (rate and ETA from tqdm's smoothed estimator)."""

    def __init__(self, total: int, skipped: int, certified: int,
                 progress: Callable[[dict[str, Any]], None] | None) -> None:
        import io

        from tqdm import tqdm

        self.total, self.skipped, self.certified = total, skipped, certified
        self.done = 0
        self.errors = 0
        self.progress = progress
        # tqdm only measures here; the ProgressLine prints, so a log file gets plain lines.
        self.meter = tqdm(total=max(0, total - skipped), file=io.StringIO(), mininterval=0, smoothing=0.3)

    def record(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.meter.update(1)
        self.certified += bool(row.get("certified"))
        self.errors += row.get("error") is not None
        self.show(row.get("id"))

    def show(self, last: Any = None) -> None:
        if self.progress is None:
            return
        from tqdm import tqdm

        rate = self.meter.format_dict.get("rate") or 0.0  # sets per second
        left = self.total - self.skipped - self.done
        eta = tqdm.format_interval(left / rate) if rate > 0 else "?"
        event = {"done": f"{self.skipped + self.done}/{self.total}", "certified": self.certified,
                 "rate": f"{rate * 60:.1f}/min", "eta": eta}
        if self.errors:
            event["errors"] = self.errors
        if last is not None:
            event["last"] = last
        self.progress(event)


def _finish(row: dict[str, Any], config: BatchConfig, out: ResultsWriter, tracker: _Tracker) -> None:
    from anyorder.notices import replay

    replay(row.pop("notices", ()))  # a worker's warnings, each said once per run
    document = row.pop("document", None)
    if document is not None and config.certificates is not None:
        row["certificate"] = save_document(document, config.certificates, row["id"], bool(row["certified"]))
    out.write(row)
    tracker.record(row)


def _base_row(task: Mapping[str, Any]) -> dict[str, Any]:
    """A row for the task with nothing found yet."""
    config, options = task["config"], task["config"]["options"]
    return {
        "id": task["id"], "category": task.get("category", ""), "mode": options["mode"], "buffer": options["buffer"],
        "classes": options["classes"], "classes_used": False, "requested_container": config["container"],
        "n_items": None, "certified": False, "container": None, "offline_container": task.get("offline_container"),
        "seconds": 0.0, "oracle_calls": 0, "plans": None, "nodes": None, "timed_out": False, "attempts": [],
        "oracle": options["oracle"]["kind"], "certificate": None, "error": None,
        "time_limit": options.get("time_limit"), "cpu_limit": config.get("cpu_limit"), "cpu_seconds": None,
    }


def _error_row(task: Mapping[str, Any], message: str) -> dict[str, Any]:
    return {**_base_row(task), "error": message}


def _worker_init(parent: int) -> None:
    """Pool worker setup: Ctrl-C is the parent's to handle, and the worker dies with its parent.

    The kernel ends the worker when its parent dies (``PR_SET_PDEATHSIG``, Linux), and a watchdog
    thread ends it when its parent has changed (other systems, or a parent gone before the call).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if _LOCK_FD is not None:  # a forked worker must not keep the results lock alive after its parent
        try:
            os.close(_LOCK_FD)
        except OSError:
            pass
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    import threading

    threading.Thread(target=watch, name="anyorder-parent-watch", daemon=True).start()


def _stop_pool(pool: ProcessPoolExecutor, others: set[multiprocessing.process.BaseProcess]) -> None:
    """Cancel what has not started and end the worker processes without waiting for running sets.

    The workers are the child processes that appeared with the pool (``others``
    were there before it): the executor keeps its own list private.
    """
    processes = [p for p in multiprocessing.active_children() if p not in others]
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()


def _run_pool(tasks: list[dict[str, Any]], workers: int | None, config: BatchConfig, out: ResultsWriter,
              tracker: _Tracker) -> None:
    pending = {t["id"]: t for t in tasks}
    for _ in range(_POOL_RESTARTS + 1):
        if not pending:
            return
        others = set(multiprocessing.active_children())
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),))
        try:
            futures = {pool.submit(run_one, task): set_id for set_id, task in pending.items()}
            for future in as_completed(futures):
                row = future.result()
                _finish(row, config, out, tracker)
                pending.pop(futures[future])
        except BrokenProcessPool:
            # A worker died (killed, out of memory); the unfinished sets are submitted again.
            _stop_pool(pool, others)
            continue
        except BaseException:
            _stop_pool(pool, others)
            raise
        pool.shutdown(wait=True)
    for task in pending.values():
        _finish(_error_row(task, "worker process died on every attempt"), config, out, tracker)


def _run_dask(tasks: list[dict[str, Any]], workers: int | None, address: str, config: BatchConfig,
              out: ResultsWriter, tracker: _Tracker) -> None:
    from dask.distributed import as_completed as dask_completed

    client, cluster = connect_dask(address, workers)
    try:
        futures = {}
        for task in tasks:
            future = client.submit(run_one, task, key=f"anyorder-{task['id']}-{time.time_ns()}", pure=False,
                                   retries=2)
            futures[future] = task
        for future in dask_completed(list(futures)):
            task = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # the task failed on every retry (its workers died)
                row = _error_row(task, f"{type(exc).__name__}: {exc}".splitlines()[0])
            _finish(row, config, out, tracker)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_SETTINGS = ("mode", "buffer", "classes", "requested_container", "oracle")


def _check_same_settings(rows: Sequence[Mapping[str, Any]], config: BatchConfig, path: Any) -> None:
    """Resuming into a file of other settings would silently skip sets: refuse."""
    opts = config.options
    mine = (opts.mode, opts.buffer, opts.classes, config.container, opts.oracle.kind)
    for row in rows:
        theirs = tuple(row.get(k) for k in _SETTINGS)
        if theirs != mine:
            diff = ", ".join(f"{k} {a!r} (asked {b!r})" for k, a, b in zip(_SETTINGS, theirs, mine) if a != b)
            raise InputError(f"{path} holds results of other settings ({diff}); choose another results file")


def run_batch(
    records: Sequence[DatasetRecord],
    results: str | os.PathLike[str],
    config: BatchConfig,
    *,
    workers: int | None = None,
    dask: str | None = None,
    base_dir: str | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> BatchSummary:
    """Certify every set not yet in ``results``, appending a row per set as it finishes.

    Parameters
    ----------
    records : sequence of DatasetRecord
    results : path
        JSON-lines results file, created or resumed.
    config : BatchConfig
    workers : int, optional
        Worker processes (default: one per CPU).  ``workers=0`` runs in this
        process, one set after another.
    dask : str, optional
        ``"local"`` for a ``LocalCluster`` of ``workers`` processes, or a
        scheduler address ``"tcp://HOST:PORT"``; None for the process pool.
    base_dir : str, optional
        Folder that relative mesh paths in the items are taken from.
    progress : callable, optional
        Called with ``{"done", "certified", "rate", "eta", ...}`` after every set.

    Returns
    -------
    BatchSummary

    Raises
    ------
    InputError
        Bad ``workers`` or ``dask``, repeated ids, a damaged results file, or
        a results file holding rows of other settings (mode, buffer, classes,
        container, oracle).

    Examples
    --------
    >>> import tempfile
    >>> recs = [DatasetRecord(f"s-{k}", "s", {"items": ["2 x box:0.1,0.1,0.1"]}, "c") for k in range(2)]
    >>> cfg = BatchConfig(CertifyOptions(oracle=OracleOptions("synthetic")), catalogue=(Container("c", 1, 1, 1),))
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> s = run_batch(recs, path, cfg, workers=0)
    >>> s.done, s.certified, run_batch(recs, path, cfg, workers=0).skipped
    (2, 2, 2)
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise InputError(f"workers must be a non-negative integer, got {workers!r}")
    if dask is not None and dask != "local" and not dask.startswith(("tcp://", "tls://", "inproc://")):
        raise InputError(f"--dask takes 'local' or a scheduler address like tcp://HOST:PORT, got {dask!r}")
    ids = [r.id for r in records]
    if len(set(ids)) != len(ids):
        raise InputError("the dataset repeats an id")
    if config.cpu_limit is not None and dask is not None:
        raise InputError("--cpu-limit needs the process pool or --workers 0, not --dask (its tasks run in threads)")
    start = time.monotonic()
    with _exclusive(results):
        return _run_locked(records, results, config, workers, dask, base_dir, progress, start)


@contextlib.contextmanager
def _exclusive(results: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock on the results file for the whole run: a second batch on it is refused."""
    import fcntl

    try:
        handle = open(results, "a", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot open results file {str(results)!r}: {exc.strerror}") from None
    global _LOCK_FD
    with handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError(f"another batch is writing {str(results)!r}; wait for it or choose another "
                             "results file") from None
        _LOCK_FD = handle.fileno()
        try:
            yield
        finally:
            _LOCK_FD = None


def _run_locked(records: Sequence[DatasetRecord], results: str | os.PathLike[str], config: BatchConfig,
                workers: int | None, dask: str | None, base_dir: str | None,
                progress: Callable[[dict[str, Any]], None] | None, start: float) -> BatchSummary:
    old = read_results(results)
    _check_same_settings(old, config, results)
    done_ids = {row["id"] for row in old}
    todo = [make_task(r, config, base_dir) for r in records if r.id not in done_ids]
    skipped = len(records) - len(todo)
    ids = {r.id for r in records}
    certified_before = sum(bool(row.get("certified")) for row in old if row["id"] in ids)
    tracker = _Tracker(len(records), skipped, certified_before, progress)
    tracker.show()
    with ResultsWriter(results) as out:
        if not todo:
            pass
        elif dask is not None:
            _run_dask(todo, workers, dask, config, out, tracker)
        elif workers == 0:
            for task in todo:
                _finish(run_one(task), config, out, tracker)
        else:
            _run_pool(todo, workers, config, out, tracker)
    return BatchSummary(len(records), skipped, tracker.done, tracker.certified, tracker.errors,
                        round(time.monotonic() - start, 3))

