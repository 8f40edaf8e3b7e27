"""Prepared YCB solids, orientations and their rasterised maps kept on disk (:mod:`anyorder.disk_cache`) are those a fresh computation
gives."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from anyorder.model import Container, Item
from anyorder.oracle import capacity, heightmap, items, planner
from anyorder.oracle.capacity import orientation_extents, shape_orientations
from anyorder.oracle.geometry import ItemShape, shape_from_mesh, shape_from_solid
from anyorder.oracle.heightmap import cached_oriented_maps, oriented_maps
from anyorder.oracle.items import load_shape
from anyorder.oracle.planner import HeightmapPlanner

YCB = [Item(n, f"ycb:{n}") for n in ("061_foam_brick", "030_fork", "007_tuna_fish_can")]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # open YCB scans are closed by their hulls
        yield


def _same(first, second) -> bool:
    return len(first) == len(second) and all(
        a.rotation is b.rotation and a.resolution == b.resolution
        and all(np.array_equal(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype == getattr(b, f).dtype
                for f in ("shift", "extents", "bottom", "top"))
        for a, b in zip(first, second)
    )


@pytest.mark.parametrize("item", YCB, ids=lambda i: i.id)
def test_kept_maps_are_read_back_without_rasterising_and_equal_the_fresh_ones(item, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    shape = load_shape(item)
    rotations = shape_orientations(shape, 4)
    fresh = [oriented_maps(shape.mesh, r) for r in rotations]
    first = cached_oriented_maps(shape.mesh, rotations)
    assert len(list((tmp_path / "maps").glob("*.npz"))) == 1

    def not_again(*args, **kwargs):
        raise AssertionError("rasterised again instead of read from the cache")

    monkeypatch.setattr(heightmap, "oriented_maps", not_again)
    again = cached_oriented_maps(shape.mesh, rotations)
    assert _same(fresh, first) and _same(fresh, again)


def test_another_rotation_set_or_resolution_does_not_read_the_kept_maps(tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    shape = load_shape(YCB[0])
    rotations = shape_orientations(shape, 4)
    cached_oriented_maps(shape.mesh, rotations)
    cached_oriented_maps(shape.mesh, rotations[:2])
    cached_oriented_maps(shape.mesh, rotations, 0.01)
    assert len(list((tmp_path / "maps").glob("*.npz"))) == 3


@pytest.mark.parametrize("damage", ["replaced", "truncated"])
def test_a_damaged_file_is_rasterised_again(damage, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    shape = load_shape(YCB[1])
    rotations = shape_orientations(shape, 4)
    fresh = cached_oriented_maps(shape.mesh, rotations)
    (kept,) = (tmp_path / "maps").glob("*.npz")
    data = kept.read_bytes()
    kept.write_bytes(b"not an npz file" if damage == "replaced" else data[: len(data) // 2])
    assert _same(cached_oriented_maps(shape.mesh, rotations), fresh)


def test_a_plan_from_kept_maps_is_the_plan_from_fresh_ones(tmp_path, monkeypatch):
    box = Container("box", 0.3, 0.25, 0.2)
    answers = []
    for cache in ("none", str(tmp_path), str(tmp_path)):  # rasterised, then kept and read back
        monkeypatch.setenv("ANYORDER_CACHE", cache)
        planner._MAPS_CACHE.clear()
        capacity._ORIENTATIONS.clear()
        result = HeightmapPlanner().plan(YCB, box)
        answers.append((list(result.order), {v: result.poses[v].matrix() for v in result.order},
                        sorted(result.cdg.edges)))
    assert len(list((tmp_path / "maps").glob("*.npz"))) == len(YCB)
    assert answers[0] == answers[1] == answers[2]


@pytest.mark.parametrize("item", YCB, ids=lambda i: i.id)
def test_kept_orientations_are_read_back_without_computing_and_equal_the_fresh_ones(item, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    shape = load_shape(item)
    computed = ItemShape.orientations
    fresh = shape.orientations(4)
    vertices = np.asarray(shape.mesh.vertices)
    fresh_extents = np.array([np.ptp(vertices @ r.T, axis=0) for r in fresh])
    capacity._ORIENTATIONS.clear()
    first = (shape_orientations(shape, 4), orientation_extents(shape, 4))
    assert len(list((tmp_path / "orientations").glob("*.npz"))) == 1

    def not_again(*args, **kwargs):
        raise AssertionError("computed again instead of read from the cache")

    monkeypatch.setattr(ItemShape, "orientations", not_again)
    capacity._ORIENTATIONS.clear()
    again = (shape_orientations(shape, 4), orientation_extents(shape, 4))
    for rotations, extents in (first, again):
        assert len(rotations) == len(fresh) and all(np.array_equal(a, b) for a, b in zip(rotations, fresh))
        assert np.array_equal(extents, fresh_extents)
        assert not extents.flags.writeable and not any(r.flags.writeable for r in rotations)
    monkeypatch.setattr(ItemShape, "orientations", computed)
    capacity._ORIENTATIONS.clear()
    assert len(shape_orientations(shape, 2)) <= len(fresh)  # another yaw step count is computed, not read
    assert len(list((tmp_path / "orientations").glob("*.npz"))) == 2


def test_a_damaged_orientations_file_is_computed_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    shape = load_shape(YCB[1])
    capacity._ORIENTATIONS.clear()
    fresh = shape_orientations(shape, 4)
    (kept,) = (tmp_path / "orientations").glob("*.npz")
    kept.write_bytes(kept.read_bytes()[:40])
    capacity._ORIENTATIONS.clear()
    again = shape_orientations(shape, 4)
    assert len(again) == len(fresh) and all(np.array_equal(a, b) for a, b in zip(again, fresh))


def _same_solid_shape(a, b) -> bool:
    return (np.array_equal(a.mesh.vertices, b.mesh.vertices) and np.array_equal(a.mesh.faces, b.mesh.faces)
            and a.mesh.faces.dtype == b.mesh.faces.dtype and np.array_equal(a.mesh.face_normals, b.mesh.face_normals)
            and a.mesh.metadata == b.mesh.metadata and a.mass == b.mass and a.origin == b.origin
            and len(a.resting) == len(b.resting) and all(np.array_equal(r, s) for r, s in zip(a.resting, b.resting))
            and a.resting_probabilities == b.resting_probabilities)


@pytest.mark.parametrize("name", ["ycb:031_spoon", "ycb:061_foam_brick", "ycb:030_fork"])
def test_a_kept_ycb_solid_is_read_back_without_reading_the_scan_and_gives_the_fresh_shape(name, tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    probe = Item(id=name, source=name, class_name=name)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        fresh = shape_from_mesh(probe, items.source_mesh(name))
    expected = [str(w.message) for w in said]
    answers = []
    for _ in range(2):  # prepared and kept, then read back
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            answers.append((shape_from_solid(probe, items.ycb_solid(name)), [str(w.message) for w in said]))

        def not_again(*args, **kwargs):
            raise AssertionError("read the scan again instead of the kept solid")

        monkeypatch.setattr(items, "source_mesh", not_again)
    assert len(list((tmp_path / "solid").glob("*.npz"))) == 1
    for shape, messages in answers:
        assert _same_solid_shape(shape, fresh) and messages == expected
    assert ("convex hull" in " ".join(expected)) == (name == "ycb:031_spoon")


def test_a_damaged_solid_file_is_prepared_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ANYORDER_CACHE", str(tmp_path))
    probe = Item(id="ycb:030_fork", source="ycb:030_fork", class_name="fork")
    fresh = shape_from_solid(probe, items.ycb_solid("ycb:030_fork"))
    (kept,) = (tmp_path / "solid").glob("*.npz")
    kept.write_bytes(b"not an npz file")
    assert _same_solid_shape(shape_from_solid(probe, items.ycb_solid("ycb:030_fork")), fresh)
