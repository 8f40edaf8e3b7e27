"""A batch's rows do not depend on the order of its sets: each worker's kept planner answers as a fresh one."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from anyorder.batch import BatchConfig, read_results, run_batch
from anyorder.datasets import read_dataset
from anyorder.oracle.catalogue import default_catalogue, find_container
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.options import CertifyOptions, OracleOptions

DATASET = Path(__file__).resolve().parents[2] / "docs" / "scale" / "datasets" / "5.jsonl"
# sets whose items have orientations the suction gripper cannot grasp (the fork, the large clamp, the sponge, the
# lego duplo), small enough to certify in the large box in a few seconds
SETS = ("5-0000", "5-0031", "5-0037")
TIMING = ("seconds", "cpu_seconds")


@pytest.fixture(autouse=True)
def _quiet():
    logging.getLogger("anyorder").setLevel(logging.ERROR)  # meshes replaced by their hulls
    yield
    logging.getLogger("anyorder").setLevel(logging.NOTSET)


def _rows(path: Path) -> dict[str, dict]:
    return {row["id"]: {k: v for k, v in row.items() if k not in TIMING} for row in read_results(path)}


def test_a_batch_with_its_sets_reversed_gives_the_same_rows(tmp_path) -> None:
    records = [r for r in read_dataset(DATASET) if r.id in SETS]
    assert [r.id for r in records] == sorted(SETS)
    box = find_container(default_catalogue(), "large-box")
    met = [HeightmapPlanner() for _ in records]
    for planner, record in zip(met, records):
        planner.plan(items_from_json(record.items).items, box)
    assert all(p.stats.get("ungraspable", 0) > 0 for p in met)  # orientations without a grasp are met in each set
    config = BatchConfig(CertifyOptions(mode="ndop", oracle=OracleOptions("heightmap")), container="large-box")
    forward, backward = tmp_path / "forward.jsonl", tmp_path / "backward.jsonl"
    # one process, one kept planner: the reversed run starts with the planner the forward run left
    run_batch(records, forward, config, workers=0)
    run_batch(list(reversed(records)), backward, config, workers=0)
    found, again = _rows(forward), _rows(backward)
    assert set(found) == set(again) == set(SETS)
    assert found == again
    assert all(row["error"] is None and row["plans"] for row in found.values())
    json.dumps(found)
