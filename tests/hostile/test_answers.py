"""A time limit is never a refutation, and a file of the wrong kind is never read as an empty answer."""

from __future__ import annotations

import json

from conftest import EXAMPLES, SLOW_ITEMS, anyorder, refused


def test_certify_out_of_time_exits_3_and_names_the_boxes(tmp_path) -> None:
    # 3 CPU s (the limit on the CPU clock, so waiting for a busy machine does not count): past loading the five
    # items (under 1.5), short of the small mailer and the mailer together (about 3 and 5 CPU s to refute)
    out = tmp_path / "o.json"
    run = anyorder("certify", SLOW_ITEMS, "-o", out, "--time-limit", "3", "--quiet", cpu_limits=True)
    assert run.code == 3, run.err
    doc = json.loads(out.read_text())
    assert doc["format"] == "anyorder-attempt/1"
    assert doc["timed_out"] in (["small-mailer"], ["mailer"])
    assert "time limit" in run.message and f"out of time in {doc['timed_out'][0]};" in run.message
    assert "medium-box" in doc["not_tried"] and "shipping-box" in doc["not_tried"]
    assert "no container of the catalogue has a guarantee" not in doc["reason"]
    assert "no guarantee found" not in run.out


def test_certify_json_says_timed_out(tmp_path) -> None:
    run = anyorder("certify", SLOW_ITEMS, "-o", tmp_path / "o.json", "--time-limit", "0.5",
                   "--json", "--quiet")
    assert run.code == 3
    answer = json.loads(run.out)
    assert answer["timed_out"] is True and answer["certified"] is False


def _row(**kw) -> str:
    row = {"id": "a", "category": "5", "mode": "ndop", "buffer": 0, "classes": "auto", "certified": True,
           "container": "mailer", "offline_container": "mailer", "seconds": 2.0, "oracle_calls": 3, "plans": 2,
           "timed_out": False}
    row.update(kw)
    return json.dumps(row)


def test_report_refuses_a_dataset_file(tmp_path) -> None:
    path = tmp_path / "sets.jsonl"
    path.write_text("".join(json.dumps({"id": f"5-{k}", "category": "5", "items": ["ycb:062_dice"]}) + "\n"
                            for k in range(8)))
    refused(anyorder("report", path), "dataset file, not a results file")


def test_report_reads_a_last_line_without_newline(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text(_row())
    run = anyorder("report", path)
    assert run.code == 0, run.err
    assert "1 results from" in run.out


def test_report_refuses_a_row_of_bad_types(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text(_row(seconds="x") + "\n")
    refused(anyorder("report", path), "line 1", "'seconds' must be a number")


def test_report_lists_every_bad_line(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text("\n".join([_row(seconds="x"), _row(id="b"), _row(id="c", certified="yes"), _row(id="d", plans=1.5),
                               _row(id="e", oracle_calls=None)]) + "\n")
    line = refused(anyorder("report", path), "4 bad lines")
    for where in ("line 1", "line 3", "line 4", "line 5"):
        assert where in line


def test_fig11_counts_timeouts_apart(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text(_row() + "\n" + _row(id="b", certified=False, container=None, timed_out=True) + "\n"
                    + _row(id="c", certified=False, container=None) + "\n")
    run = anyorder("report", path)
    assert run.code == 0
    section = run.out.split("## Fig. 11")[1].split("##")[0]
    assert "|  | mailer | none | timeout |" in section, section
    assert "| NDOP | 1 | 1 | 1 |" in section, section


def test_certify_json_answers_when_time_runs_out_before_any_box_is_tried(tmp_path) -> None:
    # a nanosecond is gone by the time the items file is read: no box tried, no file, still one JSON answer
    run = anyorder("certify", EXAMPLES / "four-items.json", "-o", tmp_path / "o.json", "--time-limit", "1e-9",
                   "--json", "--quiet")
    assert run.code == 3 and "time limit" in run.err
    answer = json.loads(run.out)
    assert answer["timed_out"] is True and answer["certified"] is False and answer["attempts"] == []
    assert not (tmp_path / "o.json").exists()


def test_certify_out_of_time_in_the_first_box_says_so_and_keeps_the_attempt(tmp_path) -> None:
    run = anyorder("certify", EXAMPLES / "four-items.json", "-o", tmp_path / "o.json", "--time-limit", "0.001",
                   "--json", "--quiet")
    assert run.code == 3 and "time limit" in run.err and "not tried: mailer" in run.err
    answer = json.loads(run.out)
    assert answer["timed_out"] is True and answer["certified"] is False
    assert [a["outcome"] for a in answer["attempts"]] == ["timeout"]
