"""Container catalogues: the default boxes, user JSON/TOML catalogues, lookup by name."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from anyorder.errors import InputError
from anyorder.model import Container, Item
from anyorder.oracle.catalogue import catalogue_from_data, default_catalogue, find_container, load_catalogue
from anyorder.oracle.items import load_shape


def test_default_catalogue_has_five_boxes_of_increasing_cost():
    cat = default_catalogue()
    assert len(cat) == 5
    costs = [c.cost for c in cat]
    assert costs == sorted(costs) and len(set(costs)) == 5
    for c in cat:
        assert c.cost == pytest.approx(c.length + 2 * c.width + 2 * c.height)
        assert 0.05 < c.height <= c.width <= c.length < 1.0


def test_larger_default_boxes_hold_several_ycb_objects_by_volume():
    names = ["025_mug", "010_potted_meat_can", "005_tomato_soup_can", "011_banana", "013_apple", "007_tuna_fish_can"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        volume = sum(float(np.prod(load_shape(Item(n, f"ycb:{n}")).extents)) for n in names)
    largest = default_catalogue()[-1]
    assert largest.length * largest.width * largest.height > 2 * volume


def test_json_and_toml_catalogues_read_the_same(tmp_path):
    boxes = [
        {"name": "big", "length": 0.5, "width": 0.4, "height": 0.3},
        {"name": "small", "length": 0.2, "width": 0.1, "height": 0.1},
    ]
    (tmp_path / "c.json").write_text(json.dumps({"containers": boxes}))
    toml = "".join(
        f'[[containers]]\nname = "{b["name"]}"\nlength = {b["length"]}\nwidth = {b["width"]}\nheight = {b["height"]}\n\n'
        for b in boxes
    )
    (tmp_path / "c.toml").write_text(toml)
    from_json = load_catalogue(tmp_path / "c.json")
    from_toml = load_catalogue(tmp_path / "c.toml")
    assert from_json == from_toml == [Container("small", 0.2, 0.1, 0.1), Container("big", 0.5, 0.4, 0.3)]


def test_bare_list_is_accepted():
    assert catalogue_from_data([{"name": "a", "length": 1, "width": 1, "height": 1}])[0].cost == 5.0


@pytest.mark.parametrize(
    "entries, message",
    [
        ([], "non-empty"),
        ([{"name": "a", "length": 1, "width": 1}], "misses 'height'"),
        ([{"name": "a", "length": 1, "width": 1, "height": 1, "depth": 2}], "unknown key 'depth'"),
        ([{"name": "a", "length": -1, "width": 1, "height": 1}], "length must be a positive"),
        ([{"name": "a", "length": "1", "width": 1, "height": 1}], "length"),
        ([{"name": "", "length": 1, "width": 1, "height": 1}], "name"),
        ([{"name": "a", "length": 1, "width": 1, "height": 1}] * 2, "duplicate container name 'a'"),
        (["a"], "must be an object"),
    ],
)
def test_bad_catalogues(entries, message):
    with pytest.raises(InputError, match=message):
        catalogue_from_data({"containers": entries})


def test_bad_catalogue_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_catalogue(tmp_path / "none.json")
    with pytest.raises(InputError, match="does not exist"):
        load_catalogue(tmp_path / "none.toml")
    (tmp_path / "bad.json").write_text("{boxes: ")
    with pytest.raises(InputError, match="not valid JSON"):
        load_catalogue(tmp_path / "bad.json")
    with pytest.raises(InputError, match=".json or .toml"):
        load_catalogue(tmp_path / "boxes.yaml")
    (tmp_path / "bad.toml").write_text("[[containers]\nname=")
    with pytest.raises(InputError, match="cannot be parsed"):
        load_catalogue(tmp_path / "bad.toml")
    (tmp_path / "top.json").write_text(json.dumps({"boxes": []}))
    with pytest.raises(InputError, match="unknown top-level key 'boxes'"):
        load_catalogue(tmp_path / "top.json")


def test_find_container_lists_the_names_on_error():
    cat = default_catalogue()
    assert find_container(cat, "medium-box").name == "medium-box"
    with pytest.raises(InputError, match="unknown container 'tiny'.*small-mailer, mailer"):
        find_container(cat, "tiny")
