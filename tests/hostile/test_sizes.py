"""Sizes, counts and resolutions are bounded before anything is allocated for them."""

from __future__ import annotations

import json

import pytest

from conftest import anyorder, refused


def _items(tmp_path, *entries) -> str:
    path = tmp_path / "items.json"
    path.write_text(json.dumps({"items": list(entries)}))
    return str(path)


BOX = "box:0.1,0.1,0.1"


def test_a_kilometre_box(tmp_path) -> None:
    refused(anyorder("plan", _items(tmp_path, "box:1e9,1,1")), "past the size limit of 10 m")


def test_ten_million_items(tmp_path) -> None:
    items = _items(tmp_path, {"source": "box:0.01,0.01,0.01", "count": 10_000_000})
    refused(anyorder("plan", items, memory_mb=1500, timeout=60), "limit of 200 items")
    refused(anyorder("certify", items, "-o", tmp_path / "o.json", "--time-limit", "5", memory_mb=1500, timeout=60),
            "limit of 200 items")


def test_counts_add_up_to_the_limit(tmp_path) -> None:
    refused(anyorder("plan", _items(tmp_path, f"150 x {BOX}", f"100 x {BOX}")), "250 items")


def test_a_hangar_container(tmp_path) -> None:
    boxes = tmp_path / "boxes.json"
    boxes.write_text(json.dumps([{"name": "hangar", "length": 1e6, "width": 1e6, "height": 1}]))
    refused(anyorder("plan", _items(tmp_path, BOX), "--containers", boxes, memory_mb=1500), "limit of 10 m")


@pytest.mark.parametrize("resolution", ["1e-7", "1e-5"])
def test_a_tiny_resolution(tmp_path, resolution) -> None:
    refused(anyorder("plan", _items(tmp_path, BOX), "--resolution", resolution, memory_mb=2000),
            "heightmap cells, past the limit")


def test_a_hundred_million_yaw_steps(tmp_path) -> None:
    refused(anyorder("plan", _items(tmp_path, BOX), "--yaw-steps", "100000000", memory_mb=1500), "1..360")


def test_four_bad_entries_are_all_named(tmp_path) -> None:
    line = refused(anyorder("plan", _items(tmp_path, "box:0,1,1", "ycb:nope", 5, {"source": BOX, "mass": -1}, BOX)),
                   "4 bad item entries")
    for k in range(4):
        assert f"item entry {k}" in line
    assert "item entry 4" not in line


STL_TRIANGLE = "solid x\nfacet normal 0 0 1\nouter loop\nvertex {} 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid x\n"


def test_one_triangle_and_nan_vertices_are_told_apart(tmp_path) -> None:
    (tmp_path / "tri.stl").write_text(STL_TRIANGLE.format(0))
    (tmp_path / "nan.stl").write_text(STL_TRIANGLE.format("nan"))
    one = refused(anyorder("plan", _items(tmp_path, "tri.stl")), "1 triangle", "closed surface")
    nan = refused(anyorder("plan", _items(tmp_path, "nan.stl")), "not finite")
    assert one != nan


def test_random_bytes_are_not_an_stl(tmp_path) -> None:
    (tmp_path / "r.stl").write_bytes(bytes(range(256)) * 12)
    refused(anyorder("plan", _items(tmp_path, "r.stl")), "not an STL file")


def test_a_millimetre_stl_is_refused_before_rasterising(tmp_path) -> None:
    import trimesh

    trimesh.creation.box(extents=(60, 40, 30)).export(tmp_path / "mm.stl")
    refused(anyorder("plan", _items(tmp_path, "mm.stl"), memory_mb=1500), "past the size limit", "millimetres")


def test_an_oversized_mesh_file(tmp_path) -> None:
    path = tmp_path / "big.stl"
    with open(path, "wb") as fh:
        fh.truncate(65 * 2**20)
    refused(anyorder("plan", _items(tmp_path, "big.stl"), memory_mb=1500), "larger than the limit of 64 MiB")


@pytest.mark.parametrize("header", ["p cnf 99999999999 1", "p cnf 100000 100000"])
def test_a_dimacs_header_past_the_limits(tmp_path, header) -> None:
    path = tmp_path / "f.cnf"
    path.write_text(f"{header}\n1 2 3 0\n")
    refused(anyorder("reduce", path, "-o", tmp_path / "i.json", memory_mb=1500, timeout=60), "past the limits")
    assert not (tmp_path / "i.json").exists()
