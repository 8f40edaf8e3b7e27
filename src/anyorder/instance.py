"""Read and write DEPSET-COMPAT instance files (the JSON format of docs/formats.md).

::

    {"items": ["a", "b", "c"],
     "cdgs": [[["a", "b"], ["a", "c"]], [["b", "c"]]],
     "classes": {"a": "mug", "b": "mug", "c": "box"},
     "buffer": 0}

``classes`` and ``buffer`` are optional.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from anyorder.errors import InputError
from anyorder.model import CoverageInstance

_KEYS = {"items", "cdgs", "classes", "buffer"}


def instance_from_json(data: Any) -> CoverageInstance:
    """Validate parsed JSON into a :class:`~anyorder.model.CoverageInstance`.

    Examples
    --------
    >>> inst = instance_from_json({"items": ["a", "b"], "cdgs": [[["a", "b"]]]})
    >>> inst.cdgs[0].edges
    (('a', 'b'),)
    """
    if not isinstance(data, dict):
        raise InputError("an instance must be a JSON object with 'items' and 'cdgs'")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} in the instance (expected items, cdgs, classes, buffer)")
    if "items" not in data:
        raise InputError("the instance has no 'items' list")
    if "cdgs" not in data:
        raise InputError("the instance has no 'cdgs' list")
    items = data["items"]
    if not isinstance(items, list):
        raise InputError("'items' must be a list of item ids")
    cdgs = data["cdgs"]
    if not isinstance(cdgs, list):
        raise InputError("'cdgs' must be a list of edge lists")
    for i, g in enumerate(cdgs):
        if not isinstance(g, list) or not all(isinstance(e, list) for e in g):
            raise InputError(f"CDG {i} must be a list of [before, after] pairs")
    return CoverageInstance.build(items, cdgs, data.get("classes"), data.get("buffer", 0))


def instance_to_json(inst: CoverageInstance) -> dict[str, Any]:
    """The JSON object of an instance (inverse of :func:`instance_from_json`)."""
    out: dict[str, Any] = {"items": list(inst.items), "cdgs": [g.to_json() for g in inst.cdgs]}
    if inst.classes is not None:
        out["classes"] = dict(inst.classes)
    if inst.buffer:
        out["buffer"] = inst.buffer
    return out


def parse_json(text: str | bytes, where: str) -> Any:
    """Parse JSON text held to :data:`~anyorder.limits.MAX_JSON_DEPTH`; every failure is one :class:`InputError`.

    Parameters
    ----------
    text : str or bytes
        UTF-8 bytes are decoded here.
    where : str
        Names the text in messages (``"'items.json'"``, ``"'d.jsonl' line 3"``).

    Examples
    --------
    >>> parse_json('{"a": [1, 2]}', "x")
    {'a': [1, 2]}
    >>> parse_json("[" * 100000, "x")
    Traceback (most recent call last):
    anyorder.errors.InputError: x is not valid JSON: nested deeper than 100 levels
    """
    from anyorder.limits import MAX_JSON_DEPTH, json_depth_error

    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(f"{where} is not UTF-8 text (byte {exc.start})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:  # deeper than the interpreter's own limit: certainly past ours
        data, problem = None, f"nested deeper than {MAX_JSON_DEPTH} levels"
    else:
        problem = json_depth_error(data, MAX_JSON_DEPTH)
    if problem is not None:
        raise InputError(f"{where} is not valid JSON: {problem}")
    return data


def read_json_file(path: str | Path, what: str = "file") -> Any:
    """Parse a JSON file, turning every failure into a one-line :class:`InputError`.

    The file is held to :data:`~anyorder.limits.MAX_JSON_BYTES` (checked before reading) and its
    nesting to :data:`~anyorder.limits.MAX_JSON_DEPTH`.
    """
    from anyorder.limits import MAX_JSON_BYTES, read_capped

    p = Path(path)
    return parse_json(read_capped(p, what, MAX_JSON_BYTES), repr(str(p)))


def read_json_lines(path: str | Path, what: str = "file", *, torn_tail_ok: bool = False) -> list[tuple[int, Any]]:
    """The parsed non-blank lines of a JSON-lines file, as ``(line number, value)`` pairs.

    The file is held to :data:`~anyorder.limits.MAX_JSONL_BYTES`, each line to
    :data:`~anyorder.limits.MAX_JSON_LINE_BYTES` and the nesting limit.

    Parameters
    ----------
    torn_tail_ok : bool
        A last line with no final newline that does not parse is dropped (a write cut short by a
        crash) instead of refused; one that parses is kept.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
    >>> _ = open(path, "w").write('{"id": "a"}\\n\\n{"id": "b"}')
    >>> read_json_lines(path)
    [(1, {'id': 'a'}), (3, {'id': 'b'})]
    """
    from anyorder.limits import MAX_JSON_LINE_BYTES, MAX_JSONL_BYTES, read_capped

    p = Path(path)
    raw = read_capped(p, what, MAX_JSONL_BYTES)
    lines = raw.split(b"\n")
    out: list[tuple[int, Any]] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        where = f"{what} {str(p)!r} line {number}"
        if len(line) > MAX_JSON_LINE_BYTES:
            raise InputError(f"{where} is longer than the limit of {MAX_JSON_LINE_BYTES} bytes")
        try:
            out.append((number, parse_json(line, where)))
        except InputError:
            if torn_tail_ok and number == len(lines):
                break  # everything after the last newline was never completed
            raise
    return out


def load_instance(path: str | Path) -> CoverageInstance:
    """Read and validate an instance file."""
    return instance_from_json(read_json_file(path, "instance file"))


def save_instance(inst: CoverageInstance, path: str | Path) -> None:
    """Write an instance file (pretty JSON, one CDG per line)."""
    data = instance_to_json(inst)
    lines = ["{", f'  "items": {json.dumps(data["items"])},', '  "cdgs": [']
    lines += [f"    {json.dumps(g)}," for g in data["cdgs"]]
    if data["cdgs"]:
        lines[-1] = lines[-1].rstrip(",")
    tail = ["  ]"]
    if "classes" in data:
        tail[-1] += ","
        tail.append(f'  "classes": {json.dumps(data["classes"])}')
    if "buffer" in data:
        tail[-1] += ","
        tail.append(f'  "buffer": {data["buffer"]}')
    Path(path).write_text("\n".join(lines + tail + ["}"]) + "\n", encoding="utf-8")
