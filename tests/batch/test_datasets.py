"""Seeded item-set datasets: categories, reproducibility, the offline filter, files and the CLI."""

from __future__ import annotations

import json
import warnings
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.cli import main
from anyorder.datasets import (
    CATEGORIES,
    DatasetRecord,
    candidate_rng,
    draw_candidate,
    draw_item_sets,
    offline_container,
    read_dataset,
    usable_ycb_names,
    write_dataset,
)
from anyorder.errors import Infeasible, InputError
from anyorder.model import Container, Plan
from anyorder.notices import collected
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.items import items_from_json, ycb_names
from anyorder.oracle.synthetic import SyntheticOracle

POOL = ["025_mug", "062_dice", "077_rubiks_cube", "061_foam_brick", "055_baseball", "058_golf_ball",
        "056_tennis_ball", "038_padlock", "063-b_marbles", "073-b_lego_duplo", "065-a_cups", "054_softball"]
BOXES = [Container("s", 0.1, 0.1, 0.1), Container("m", 0.2, 0.2, 0.2), Container("l", 0.4, 0.3, 0.3)]


def _sources(record: DatasetRecord) -> list[str]:
    return [item.source for item in items_from_json(record.items).items]


@given(seed=st.integers(0, 2**31), index=st.integers(0, 400), attempt=st.integers(0, 5),
       category=st.sampled_from(CATEGORIES))
@settings(max_examples=60, deadline=None)
def test_candidates_have_the_category_shape(seed: int, index: int, attempt: int, category: str) -> None:
    data = draw_candidate(category, index, attempt, seed, POOL)
    sources = [item.source for item in items_from_json(data).items]
    counts = Counter(sources)
    if category == "2-5":
        assert len(sources) == 2 + index % 4 and len(counts) == len(sources)
    elif category in ("5", "10"):
        assert len(sources) == int(category) and len(counts) == len(sources)
    else:
        assert len(sources) == 10 and len(counts) == 2
        assert all(4 <= n <= 6 for n in counts.values())
    assert all(s.removeprefix("ycb:") in POOL for s in sources)
    assert draw_candidate(category, index, attempt, seed, POOL) == data


def test_candidate_streams_are_independent() -> None:
    draws = {tuple(candidate_rng(3, "5", index, attempt).integers(0, 10**9, 4)) for index in range(5)
             for attempt in range(5)}
    assert len(draws) == 25
    assert tuple(candidate_rng(3, "5", 1, 0).integers(0, 10**9, 4)) != tuple(
        candidate_rng(3, "10", 1, 0).integers(0, 10**9, 4))


def test_two_five_category_has_equal_numbers_of_each_size() -> None:
    sets = list(draw_item_sets("2-5", 12, 5, catalogue=BOXES, oracle=SyntheticOracle(seed=0), names=POOL,
                               skip_too_large=False))
    assert Counter(len(_sources(s)) for s in sets) == {2: 3, 3: 3, 4: 3, 5: 3}


def test_draws_are_reproducible_and_seed_dependent() -> None:
    def draw(seed: int) -> list[dict]:
        return [r.to_json() for r in draw_item_sets("10-two-class", 4, seed, catalogue=BOXES,
                                                    oracle=SyntheticOracle(seed=0), names=POOL, skip_too_large=False)]

    first = draw(11)
    assert first == draw(11)
    assert first != draw(12)
    assert [r["id"] for r in first] == [f"10-two-class-{k:04d}" for k in range(4)]
    assert all(r["offline_container"] == "s" for r in first)  # the synthetic planner packs anything anywhere


class _NoMugs:
    """An oracle that packs a set unless it holds a mug, and then only in containers named 'l'."""

    def __init__(self, mug_ok_in: tuple[str, ...] = ("l",)) -> None:
        self.inner = SyntheticOracle(seed=0)
        self.mug_ok_in = mug_ok_in
        self.calls = 0

    def plan(self, items, container, **kw) -> Plan | PlanFailure:
        self.calls += 1
        if any("mug" in it.source for it in items) and container.name not in self.mug_ok_in:
            return PlanFailure("no room for the mug")
        return self.inner.plan(items, container, **kw)


def test_offline_filter_keeps_only_packable_sets_and_records_the_cheapest_box() -> None:
    sets = list(draw_item_sets("5", 20, 2, catalogue=BOXES, oracle=_NoMugs(), names=POOL, skip_too_large=False))
    for record in sets:
        has_mug = any("mug" in s for s in _sources(record))
        assert record.offline_container == ("l" if has_mug else "s")
    assert any(r.offline_container == "l" for r in sets) and any(r.offline_container == "s" for r in sets)
    none_ok = list(draw_item_sets("5", 20, 2, catalogue=BOXES, oracle=_NoMugs(()), names=POOL, skip_too_large=False))
    assert not any(any("mug" in s for s in _sources(r)) for r in none_ok)


def test_offline_container_tries_cheapest_first_and_says_none() -> None:
    items = items_from_json({"items": ["ycb:025_mug"]}).items
    oracle = _NoMugs(("m", "l"))
    assert offline_container(items, list(reversed(BOXES)), oracle) == "m"
    assert offline_container(items, BOXES[:1], _NoMugs(())) is None


def test_unpackable_category_is_reported() -> None:
    with pytest.raises(Infeasible):
        list(draw_item_sets("10", 1, 0, catalogue=BOXES, oracle=_NoMugs(()), names=["025_mug"] + POOL[1:10],
                            skip_too_large=False))


def test_bad_requests_are_input_errors() -> None:
    with pytest.raises(InputError, match="unknown category"):
        list(draw_item_sets("7", 1, 0, oracle=SyntheticOracle(seed=0), names=POOL, skip_too_large=False))
    with pytest.raises(InputError, match="non-negative"):
        list(draw_item_sets("5", -1, 0, oracle=SyntheticOracle(seed=0), names=POOL, skip_too_large=False))
    with pytest.raises(InputError, match="distinct objects"):
        draw_candidate("10", 0, 0, 0, POOL[:3])


def test_too_large_objects_are_left_out() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        usable, too_large = usable_ycb_names([Container("tiny", 0.05, 0.05, 0.05)], ["062_dice", "025_mug"])
    assert usable == ["062_dice"] and too_large == ["025_mug"]
    assert len(ycb_names()) >= 78


def test_heightmap_planner_keeps_small_real_sets() -> None:
    tiny = ["062_dice", "058_golf_ball", "063-b_marbles", "073-b_lego_duplo"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (record,) = draw_item_sets("2-5", 1, 0, names=tiny)
    assert record.offline_container == "small-mailer"
    assert len(_sources(record)) == 2


def test_files_round_trip_and_are_never_overwritten(tmp_path) -> None:
    path = tmp_path / "d.jsonl"
    records = list(draw_item_sets("5", 3, 0, catalogue=BOXES, oracle=SyntheticOracle(seed=0), names=POOL,
                                  skip_too_large=False))
    assert write_dataset(iter(records), path) == 3
    assert read_dataset(path) == records
    with pytest.raises(InputError, match="already exists"):
        write_dataset(iter(records), path)
    assert read_dataset(path) == records


@pytest.mark.parametrize("text, message", [
    ('{"id": "a", "items": ["ycb:062_dice"]}\nnot json\n', "line 2 is not valid JSON"),
    ('{"id": "a", "items": ["ycb:062_dice"]}\n{"id": "a", "items": ["ycb:062_dice"]}\n', "repeated id"),
    ('{"items": ["ycb:062_dice"]}\n', "missing 'id'"),
])
def test_bad_dataset_files(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "d.jsonl"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_dataset(path)


def test_cli_dataset(tmp_path, capsys) -> None:
    out = tmp_path / "d.jsonl"
    assert main(["dataset", "--category", "10-two-class", "--count", "3", "--seed", "4", "--oracle", "synthetic",
                 "-o", str(out)]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line["id"] for line in lines] == ["10-two-class-0000", "10-two-class-0001", "10-two-class-0002"]
    assert all(set(line) == {"id", "category", "items", "offline_container"} for line in lines)
    assert all(len(items_from_json(line["items"]).items) == 10 for line in lines)
    assert "3 item sets of category 10-two-class written" in capsys.readouterr().err
    before = out.read_text()
    assert main(["dataset", "--category", "5", "--count", "1", "--oracle", "synthetic", "-o", str(out)]) == 2
    assert out.read_text() == before
    with pytest.raises(SystemExit) as exc:
        main(["dataset", "--category", "7", "--count", "1", "-o", str(tmp_path / "x.jsonl")])
    assert exc.value.code == 2


class _CrashesOnMugs(_NoMugs):
    def plan(self, items, container, **kw) -> Plan | PlanFailure:
        if any("mug" in it.source for it in items):
            raise ValueError("max() arg is an empty sequence")
        return super().plan(items, container, **kw)


def test_a_planner_fault_skips_the_candidate_with_a_warning() -> None:
    with collected() as said:
        sets = list(draw_item_sets("5", 12, 2, catalogue=BOXES, oracle=_CrashesOnMugs(), names=POOL,
                                   skip_too_large=False))
    assert said and all("offline planner failed" in m and m.count("\n") == 0 for m in said)
    assert len(sets) == 12 and not any(any("mug" in s for s in _sources(r)) for r in sets)
