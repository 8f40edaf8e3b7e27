"""NDOP-Solve on a real Dask LocalCluster: the pool's answers, a lost worker retried elsewhere."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import cloudpickle
import pytest

from anyorder.certify.export import build_certificate
from anyorder.certify.ndop import certify_ndop
from anyorder.certify import planners
from anyorder.certify.planners import PlanPool
from anyorder.errors import InputError
from anyorder.model import Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SyntheticOracle

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import tests/

ITEMS = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(5)]
BOX = Container("box", 1, 1, 1)


class DyingOracle(SyntheticOracle):
    """The synthetic oracle, except that the first planning call in a worker process kills that process."""

    def __init__(self, marker: Path, **kw) -> None:
        super().__init__(**kw)
        self.marker = str(marker)
        self.parent = os.getpid()

    def plan(self, *args, **kw):
        if os.getpid() != self.parent and not os.path.exists(self.marker):
            Path(self.marker).write_text(str(os.getpid()))
            os._exit(1)
        return super().plan(*args, **kw)


def _certificate(result, oracle) -> dict:
    cert = build_certificate(result, ITEMS, oracle)
    stats = cert.get("solver", {}).pop("stats", {})  # keep the counts, drop the clock readings
    cert["counts"] = {k: v for k, v in stats.items() if not k.endswith("seconds")}
    return cert


def _run(oracle, **opts):
    options = CertifyOptions(counterexamples=3, workers=2, max_plans=None, **opts)
    return certify_ndop(ITEMS, BOX, oracle, options)


@pytest.mark.slow
def test_dask_route_gives_the_pools_certificate():
    pool = _run(SyntheticOracle(keep_probability=0.5, seed=11))
    dask = _run(SyntheticOracle(keep_probability=0.5, seed=11), dask="local")
    assert pool.certified and dask.certified
    assert [p.order for p in dask.plans] == [p.order for p in pool.plans]
    assert _certificate(dask, SyntheticOracle()) == _certificate(pool, SyntheticOracle())


def test_a_worker_lost_mid_round_is_planned_elsewhere(tmp_path):
    from dask.distributed import LocalCluster

    marker = tmp_path / "died"
    reference = _run(SyntheticOracle(keep_probability=0.5, seed=5))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = _run(DyingOracle(marker, keep_probability=0.5, seed=5), dask=cluster.scheduler_address)
    assert marker.exists()  # a worker did die
    assert result.certified
    assert [p.order for p in result.plans] == [p.order for p in reference.plans]


def test_bad_dask_addresses_are_refused(monkeypatch):
    with pytest.raises(InputError, match="--dask takes"):
        CertifyOptions(dask="http://x")
    # Nothing listens on port 9: the client retries until its connect timeout, 30 s by default.
    monkeypatch.setattr(planners, "DASK_CONNECT_SECONDS", 2.0)
    with pytest.raises(InputError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        PlanPool(dask="tcp://127.0.0.1:9")
