"""Recorded piles of tests/data, read one way: a container, items, a placing order, poses, and the placed bodies."""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from anyorder.model import Container, Item, Pose
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.geometry import place
from anyorder.oracle.items import load_shape

DATA = Path(__file__).resolve().parent / "data"


def recorded_case(name: str) -> tuple[Container, dict[str, Item], list[str], dict[str, Pose]]:
    """A recorded pile of tests/data: its container, items, placing order and poses."""
    doc = json.loads((DATA / name).read_text())
    c = doc["container"]
    container = Container(c["name"], c["length"], c["width"], c["height"])
    items = {e["id"]: Item(e["id"], e["source"], mass=e["mass"]) for e in doc["items"]}
    poses = {v: Pose.from_matrix(doc["poses"][v]) for v in doc["order"]}
    return container, items, doc["order"], poses


def placed_bodies(items: Mapping[str, Item], order: Sequence[str], poses: Mapping[str, Pose]) -> list[PlacedBody]:
    """The items placed at their poses, in ``order`` (an open scan replaced by its hull says nothing here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return [place(load_shape(items[v]), poses[v]) for v in order]
