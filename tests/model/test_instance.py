"""Instance files: parsing, validation messages, round trip."""

from __future__ import annotations

import json

import pytest

from anyorder.errors import InputError
from anyorder.instance import instance_from_json, load_instance, save_instance


def test_round_trip(tmp_path):
    data = {"items": ["a", "b", "c"], "cdgs": [[["a", "b"], ["a", "c"]], [], [["b", "c"]]],
            "classes": {"a": "mug", "b": "mug", "c": "box"}, "buffer": 1}
    inst = instance_from_json(data)
    path = tmp_path / "inst.json"
    save_instance(inst, path)
    again = load_instance(path)
    assert again == inst
    assert json.loads(path.read_text()) == data


@pytest.mark.parametrize(
    "data, message",
    [
        ([], "JSON object"),
        ({"cdgs": []}, "no 'items'"),
        ({"items": ["a"]}, "no 'cdgs'"),
        ({"items": "a", "cdgs": []}, "'items' must be a list"),
        ({"items": ["a"], "cdgs": [["a"]]}, "CDG 0 must be a list"),
        ({"items": ["a"], "cdgs": [], "extra": 1}, "unknown key 'extra'"),
        ({"items": [], "cdgs": []}, "empty"),
        ({"items": ["a", "a"], "cdgs": []}, "duplicate item 'a'"),
        ({"items": ["a", 3], "cdgs": []}, "non-empty strings"),
        ({"items": ["a", "b"], "cdgs": [[["a", "b"], ["b", "a"]]]}, "cycle .* in CDG 0"),
        ({"items": ["a", "b"], "cdgs": [[["a", "x"]]]}, "unknown item 'x' in CDG 0"),
        ({"items": ["a"], "cdgs": [], "buffer": -1}, "buffer"),
        ({"items": ["a"], "cdgs": [], "classes": {"b": "x"}}, "unknown item 'b'"),
    ],
)
def test_bad_instances(data, message):
    with pytest.raises(InputError, match=message):
        instance_from_json(data)


def test_unreadable_files(tmp_path, unreadable_json):
    unreadable_json(load_instance, tmp_path, '{"items": [')
