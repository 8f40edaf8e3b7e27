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


def read_json_file(path: str | Path, what: str = "file") -> Any:
    """Parse a JSON file, turning every failure into a one-line :class:`InputError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} {str(p)!r} does not exist") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} {str(p)!r}: {exc.__class__.__name__}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{str(p)!r} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None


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
