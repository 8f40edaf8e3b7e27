"""Where NDOP-Solve plans a round's counterexamples: a local process pool or a Dask cluster.

The paper's future work ("several orderings considered in parallel on cloud
computing resources"): each counterexample of a round is one planning job.
:class:`PlanPool` runs a list of jobs and returns their answers in job order,
on a :class:`~concurrent.futures.ProcessPoolExecutor` or on the workers of a
``dask.distributed`` cluster (``"local"``: a ``LocalCluster`` started here,
``tcp://HOST:PORT``: a running scheduler whose workers have anyorder
installed).  Both routes pickle the same job (oracle included), so they give
the same answers.  On Dask a job whose worker dies is rescheduled by the
scheduler on another worker (up to ``distributed.scheduler.allowed-failures``
deaths); exceptions are not retried, so a time limit is never re-run.

Examples
--------
>>> with PlanPool(workers=2) as pool:
...     pool.map(abs, [-1, -2, 3])
[1, 2, 3]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from anyorder.errors import InputError

DASK_SCHEMES = ("tcp://", "tls://", "inproc://")


def check_dask_address(address: str | None) -> None:
    """Refuse anything but ``"local"`` or a scheduler address.

    Examples
    --------
    >>> check_dask_address("tcp://127.0.0.1:8786")
    >>> check_dask_address("nowhere")
    Traceback (most recent call last):
    anyorder.errors.InputError: --dask takes 'local' or a scheduler address like tcp://HOST:PORT, got 'nowhere'
    """
    if address is not None and address != "local" and not address.startswith(DASK_SCHEMES):
        raise InputError(f"--dask takes 'local' or a scheduler address like tcp://HOST:PORT, got {address!r}")


# How long a client waits for a remote scheduler to answer before the address is refused.
DASK_CONNECT_SECONDS = 30.0


def connect_dask(address: str, workers: int | None = None) -> tuple[Any, Any]:
    """A Dask client for ``address``, and the cluster started for it (None for a remote scheduler).

    Parameters
    ----------
    address : str
        ``"local"`` starts a cluster of ``workers`` processes (one thread each; all cores if None) on this
        machine; ``tcp://HOST:PORT`` connects to a running scheduler within ``DASK_CONNECT_SECONDS``.
    workers : int, optional
        Worker processes of a local cluster.

    Returns
    -------
    tuple
        ``(client, cluster)``; close the client, then the cluster.

    Raises
    ------
    InputError
        When the scheduler cannot be reached.

    Examples
    --------
    >>> from dask.distributed import LocalCluster
    >>> with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as running:
    ...     client, started = connect_dask(running.scheduler_address)
    ...     print(client.submit(sum, [1, 2]).result(), started)
    ...     client.close()
    3 None
    """
    from dask.distributed import Client, LocalCluster

    if address == "local":
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout=DASK_CONNECT_SECONDS), None
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


class PlanPool:
    """Run planning jobs on a process pool (``dask=None``) or a Dask cluster.

    Parameters
    ----------
    workers : int
        Pool processes, or the size of a ``LocalCluster`` (default: the CPU count when 1).
    dask : str, optional
        ``"local"`` or ``tcp://HOST:PORT``.
    """

    def __init__(self, workers: int = 1, dask: str | None = None) -> None:
        check_dask_address(dask)
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None
        self._cluster: Any = None
        if dask is None:
            self._pool = ProcessPoolExecutor(max_workers=workers)
            return
        self._client, self._cluster = connect_dask(dask, workers if workers > 1 else None)

    @property
    def client(self) -> Any:
        """The Dask client (None on a process pool)."""
        return self._client

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
        """``[fn(job) for job in jobs]``, run remotely; an exception of a job is raised here."""
        if self._pool is not None:
            return list(self._pool.map(fn, jobs))
        futures = [self._client.submit(fn, job, pure=False) for job in jobs]
        try:
            return self._client.gather(futures)
        finally:
            for future in futures:
                future.release()

    def close(self) -> None:
        """Stop the pool, or disconnect (and stop a cluster started here)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> PlanPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
