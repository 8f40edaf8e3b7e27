"""Resting poses kept on disk (:mod:`anyorder.disk_cache`) are the poses a fresh computation gives."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from anyorder.oracle import geometry
from anyorder.oracle.geometry import resting_rotations

SOLIDS = {
    "box": trimesh.creation.box((0.3, 0.2, 0.1)),
    "cylinder": trimesh.creation.cylinder(0.04, 0.12, sections=24),
    "ball": trimesh.creation.icosphere(subdivisions=2, radius=0.05),
}


def same(first, second) -> bool:
    return (len(first[0]) == len(second[0]) and all(np.array_equal(a, b) for a, b in zip(first[0], second[0]))
            and list(first[1]) == list(second[1]))


@pytest.mark.parametrize("name", sorted(SOLIDS))
def test_a_kept_answer_is_read_back_without_computing_and_equals_the_fresh_one(name, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    mesh = SOLIDS[name]
    fresh = geometry._resting_rotations(mesh, geometry.MAX_RESTING_POSES)
    first = resting_rotations(mesh)
    assert len(list((tmp_path / "resting").glob("*.npz"))) == 1

    def not_again(*args):
        raise AssertionError("computed again instead of read from the cache")

    monkeypatch.setattr(geometry, "_resting_rotations", not_again)
    again = resting_rotations(mesh)
    assert same(fresh, first) and same(fresh, again)
    assert all(isinstance(p, float) for p in again[1])


def test_another_solid_or_setting_does_not_read_the_kept_answer(tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    resting_rotations(SOLIDS["box"])
    resting_rotations(SOLIDS["box"], limit=1)
    resting_rotations(SOLIDS["cylinder"])
    assert len(list((tmp_path / "resting").glob("*.npz"))) == 3


@pytest.mark.parametrize("damage", ["replaced", "truncated"])
def test_a_damaged_file_is_computed_again(damage, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    fresh = resting_rotations(SOLIDS["cylinder"])
    (kept,) = (tmp_path / "resting").glob("*.npz")
    data = kept.read_bytes()
    kept.write_bytes(b"not an npz file" if damage == "replaced" else data[: len(data) // 2])
    assert same(resting_rotations(SOLIDS["cylinder"]), fresh)


def test_the_cache_can_be_turned_off(tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", "none")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert len(resting_rotations(SOLIDS["box"])[0]) == 3
    assert not any(tmp_path.rglob("*.npz"))
