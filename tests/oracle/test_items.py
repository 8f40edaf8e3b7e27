"""Item sources (YCB, primitives, mesh files) and the items file."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.model import Item
from anyorder.notices import collected
from anyorder.oracle.items import items_from_json, load_items, load_shape, parse_source, source_mesh, ycb_names

MESHES = Path(__file__).resolve().parents[1] / "data" / "meshes"


# --- sources -------------------------------------------------------------------


def test_ycb_names_are_listed_from_the_package():
    names = ycb_names()
    assert len(names) >= 70
    assert {"025_mug", "010_potted_meat_can", "003_cracker_box"} <= set(names)
    assert list(names) == sorted(names)


def test_unknown_ycb_name_lists_close_matches():
    with pytest.raises(InputError, match="unknown YCB object 'mugg'.*025_mug"):
        parse_source("ycb:mugg")
    with pytest.raises(InputError, match="potted_meat"):
        load_shape(Item("x", "ycb:potted_meat"))


@pytest.mark.parametrize(
    "source",
    ["box:0.1,0.1", "box:0.1,-0.1,0.1", "box:a,b,c", "cylinder:0.1", "cylinder:0,0.1", "box:0.1,0.1,inf"],
)
def test_bad_primitive_numbers(source):
    with pytest.raises(InputError, match="positive numbers"):
        parse_source(source)


def test_unknown_kind_and_missing_file():
    with pytest.raises(InputError, match="unknown item source"):
        parse_source("sphere:0.1")
    with pytest.raises(InputError, match="not found"):
        parse_source("nowhere/widget.stl")
    with pytest.raises(InputError):
        parse_source("")


def test_primitive_sources_are_canonical():
    assert parse_source(" box:0.10, 0.050,0.05 ") == "box:0.1,0.05,0.05"
    assert parse_source("cylinder:0.03,0.1") == "cylinder:0.03,0.1"


@pytest.mark.parametrize("name", ["025_mug", "010_potted_meat_can", "011_banana", "003_cracker_box"])
def test_ycb_shapes_are_metre_scale_solids(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        shape = load_shape(Item(name, f"ycb:{name}"))
    extents = shape.extents
    assert np.all(extents > 0.01) and np.all(extents < 0.40)
    assert shape.mesh.is_watertight
    assert np.allclose(shape.mesh.center_mass, 0.0, atol=1e-6)
    assert shape.mass == pytest.approx(shape.mesh.volume * 500.0)
    assert 1 <= len(shape.resting) <= 4
    assert len(shape.mesh.faces) <= 16384


def test_shapes_are_cached_per_source_and_mass_but_keep_their_item():
    a = load_shape(Item("a", "box:0.1,0.2,0.05"))
    b = load_shape(Item("b", "box:0.1,0.2,0.05"))
    c = load_shape(Item("c", "box:0.1,0.2,0.05", mass=3.0))
    assert a.mesh is b.mesh and a.item.id == "a" and b.item.id == "b"
    assert c.mass == 3.0 and a.mass == pytest.approx(0.001 * 500.0)


@pytest.mark.parametrize("name, volume", [("block.stl", 0.08 * 0.05 * 0.03), ("peg.obj", None), ("ball.ply", None)])
def test_mesh_files_load(name, volume):
    shape = load_shape(Item("m", str(MESHES / name), density=1000.0))
    assert shape.mesh.is_watertight
    if volume is not None:
        assert shape.mesh.volume == pytest.approx(volume)
    assert shape.mass == pytest.approx(shape.mesh.volume * 1000.0)


def test_open_mesh_file_warns_once_naming_it():
    with collected() as said:
        load_shape(Item("cup", str(MESHES / "open_cup.stl"), density=124.0))
        load_shape(Item("cup2", str(MESHES / "open_cup.stl"), density=125.0))
    assert len(said) == 1 and "open_cup.stl" in said[0] and "convex hull" in said[0]


@pytest.mark.parametrize("name", ["flat_square.stl", "empty.stl"])
def test_degenerate_mesh_files_are_input_errors(name):
    with pytest.raises(InputError):
        load_shape(Item("bad", str(MESHES / name)))


# --- items file ----------------------------------------------------------------


def test_items_file_example_from_the_docs(tmp_path):
    (tmp_path / "parts").mkdir()
    shutil.copy(MESHES / "block.stl", tmp_path / "parts" / "widget.stl")
    data = {
        "items": [
            {"id": "mug", "source": "ycb:025_mug"},
            {"source": "ycb:010_potted_meat_can", "count": 3, "class": "meat"},
            {"id": "brick", "source": "box:0.1,0.05,0.05", "mass": 0.4},
            {"source": "parts/widget.stl", "density": 800},
            "2 x cylinder:0.03,0.1",
        ]
    }
    path = tmp_path / "items.json"
    path.write_text(json.dumps(data))
    items = load_items(path)
    assert items.ids == (
        "mug",
        "potted_meat_can#1",
        "potted_meat_can#2",
        "potted_meat_can#3",
        "brick",
        "widget",
        "cylinder#1",
        "cylinder#2",
    )
    by_id = {i.id: i for i in items.items}
    assert by_id["brick"].mass == 0.4
    assert by_id["widget"].density == 800.0
    assert Path(by_id["widget"].source) == (tmp_path / "parts" / "widget.stl").resolve()
    classes = items.classes
    assert classes["potted_meat_can#2"] == "meat"
    assert classes["cylinder#1"] == classes["cylinder#2"] == "cylinder:0.03,0.1"
    assert classes["mug"] == "ycb:025_mug"
    assert load_shape(by_id["widget"]).mass == pytest.approx(0.08 * 0.05 * 0.03 * 800)


def test_shorthand_strings():
    items = items_from_json({"items": ["3 x ycb:010_potted_meat_can", "ycb:025_mug", "2*box:0.1,0.1,0.1"]})
    assert items.ids == ("potted_meat_can#1", "potted_meat_can#2", "potted_meat_can#3", "mug", "box#1", "box#2")


def test_given_id_with_count_and_bare_list():
    items = items_from_json([{"id": "can", "source": "cylinder:0.03,0.1", "count": 2}])
    assert items.ids == ("can#1", "can#2")


def test_repeated_sources_without_ids_are_numbered_across_entries():
    items = items_from_json(["box:0.1,0.1,0.1", "box:0.2,0.1,0.1"])
    assert items.ids == ("box#1", "box#2")
    assert items.classes["box#1"] != items.classes["box#2"]


def test_same_source_with_different_masses_gets_different_classes():
    items = items_from_json([{"source": "box:0.1,0.1,0.1", "mass": 1}, {"source": "box:0.1,0.1,0.1", "mass": 2}])
    classes = items.classes
    assert classes["box#1"] != classes["box#2"]


@pytest.mark.parametrize(
    "entry, message",
    [
        ({"source": "box:0.1,0.1,0.1", "colour": "red"}, "unknown key 'colour'"),
        ({"source": "box:0.1,0.1,0.1", "count": 0}, "count"),
        ({"source": "box:0.1,0.1,0.1", "count": 1.5}, "count"),
        ({"source": "box:0.1,0.1,0.1", "count": True}, "count"),
        ({"source": "box:0.1,0.1,0.1", "mass": -1}, "mass"),
        ({"source": "box:0.1,0.1,0.1", "mass": "heavy"}, "mass"),
        ({"source": "box:0.1,0.1,0.1", "density": 0}, "density"),
        ({"source": "ycb:025_mugg"}, "025_mug"),
        ({"source": "parts/missing.stl"}, "not found"),
        ({"id": "a#1", "source": "box:0.1,0.1,0.1"}, "id"),
        ({"id": "", "source": "box:0.1,0.1,0.1"}, "id"),
        ({"class": 3, "source": "box:0.1,0.1,0.1"}, "class"),
        ({"id": "x"}, "missing 'source'"),
        (42, "expected an object"),
    ],
)
def test_bad_entries_are_one_line_input_errors(entry, message):
    with pytest.raises(InputError, match=message) as info:
        items_from_json({"items": ["box:0.1,0.1,0.1", entry]})
    assert "\n" not in str(info.value)
    assert "item entry 1" in str(info.value)


def test_duplicate_ids():
    with pytest.raises(InputError, match="duplicate item id 'a'"):
        items_from_json([{"id": "a", "source": "box:0.1,0.1,0.1"}, {"id": "a", "source": "ycb:025_mug"}])
    with pytest.raises(InputError, match="duplicate"):
        items_from_json([{"id": "mug", "source": "box:0.1,0.1,0.1"}, "ycb:025_mug"])


@pytest.mark.parametrize("data", [{}, {"items": []}, {"items": {}}, {"items": ["ycb:025_mug"], "extra": 1}, "x"])
def test_bad_top_level(data):
    with pytest.raises(InputError):
        items_from_json(data)


def test_unreadable_items_files(tmp_path, unreadable_json):
    unreadable_json(load_items, tmp_path, "{items: ")


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["box:0.1,0.1,0.1", "cylinder:0.02,0.05", "ycb:025_mug"]),
                  st.integers(1, 4), st.booleans()),
        min_size=1,
        max_size=5,
    )
)
def test_expansion_is_unique_and_counts_add_up(entries):
    data = []
    for k, (source, count, named) in enumerate(entries):
        entry = {"source": source, "count": count}
        if named:
            entry["id"] = f"item{k}"
        data.append(entry)
    items = items_from_json({"items": data})
    assert len(items.ids) == sum(c for _, c, _ in entries)
    assert len(set(items.ids)) == len(items.ids)
    sources = [s for s, c, _ in entries for _ in range(c)]
    assert [i.source for i in items.items] == sources
    for item in items.items:
        assert item.class_name == item.source


def test_a_ycb_mesh_read_twice_is_an_equal_copy_that_the_caller_may_change():
    first = source_mesh("ycb:025_mug")
    extents = first.extents.copy()
    first.apply_scale(2.0)
    again = source_mesh("ycb:025_mug")
    assert again is not first
    assert np.allclose(again.extents, extents)
