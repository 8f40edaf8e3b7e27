"""The shipped JSON Schemas (items files, certificates), checked with :mod:`jsonschema`, reported in one line.

``anyorder/data/items.schema.json`` and ``anyorder/data/certificate.schema.json``
fix the shape of the two files a user writes or receives.  :func:`schema_problems`
lists every violation as one line naming where it is (``item entry 2: count
must be >= 1, got 0``); :func:`check_items_shape` raises the first as an
:class:`~anyorder.errors.InputError`.  What the schemas cannot say (a YCB name
exists, ids are unique, a certificate's proof holds) is checked by the readers
and by ``anyorder check``.

Examples
--------
>>> schema_problems({"items": [{"source": "box:1,1,1", "count": 0}]}, "items")
['item entry 0: count must be >= 1, got 0']
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

from anyorder.errors import InputError

SCHEMAS = {"items": "items.schema.json", "certificate": "certificate.schema.json"}


@lru_cache(maxsize=None)
def schema(name: str) -> dict[str, Any]:
    """The schema ``"items"`` or ``"certificate"`` as shipped in the package.

    Examples
    --------
    >>> schema("certificate")["title"]
    'anyorder-certificate/1'
    """
    text = resources.files("anyorder").joinpath("data", SCHEMAS[name]).read_text(encoding="utf-8")
    return json.loads(text)


@lru_cache(maxsize=None)
def _validator(name: str) -> Any:
    import jsonschema

    return jsonschema.Draft202012Validator(schema(name))


def _where(path: list[Any], name: str) -> str:
    if name == "items":
        if len(path) >= 2 and path[0] == "items" and isinstance(path[1], int):
            return f"item entry {path[1]}"
        if path and isinstance(path[0], int):
            return f"item entry {path[0]}"
        return "items file"
    return "certificate" + "".join(f"[{p!r}]" if isinstance(p, str) else f"[{p}]" for p in path)


def _describe(error: Any, name: str) -> str:
    """One line for one schema error: where, the key, what is wrong."""
    path = list(error.absolute_path)
    # An entry that is neither a string nor an object: say what an entry looks like.
    if name == "items" and error.validator == "oneOf" and path and isinstance(path[-1], int):
        return f"item entry {path[-1]}: expected an object or a string like '3 x ycb:025_mug', got {error.instance!r}"
    if name == "items" and error.validator == "oneOf" and not path:
        return "items file: expected {\"items\": [...]} or a list of entries"
    key = path[-1] if path and isinstance(path[-1], str) else None
    entry_path = path[:-1] if key is not None else path
    where = _where(entry_path, name)
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(set(error.instance) - set(allowed))
        return f"{where}: unknown key {extra[0]!r} (allowed: {', '.join(allowed)})"
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in error.instance]
        return f"{where}: missing {missing[0]!r}"
    what = f"{key} " if key is not None else ""
    value = error.instance
    rules = {
        "minimum": f"must be >= {error.validator_value}", "exclusiveMinimum": f"must be > {error.validator_value}",
        "type": f"must be of type {error.validator_value}", "enum": f"must be one of {error.validator_value}",
        "minItems": "must not be empty" if error.validator_value == 1 else f"needs {error.validator_value} entries",
        "minLength": "must not be empty", "pattern": "is malformed", "const": f"must be {error.validator_value!r}",
    }
    if error.validator == "oneOf" and key in ("mass",):
        return f"{where}: {what}must be a positive number, got {value!r}"
    if key == "id" and error.validator == "pattern":
        return f"{where}: id must be a non-empty string without '#', got {value!r}"
    rule = rules.get(error.validator, error.message)
    return f"{where}: {what}{rule}, got {value!r}"


def schema_problems(data: Any, name: str) -> list[str]:
    """Every way ``data`` violates schema ``name``, one line each (empty: it fits).

    Examples
    --------
    >>> schema_problems({"items": ["box:0.1,0.1,0.1"], "colour": "red"}, "items")
    ["items file: unknown key 'colour' (allowed: items, units)"]
    """
    errors = [leaf for error in _validator(name).iter_errors(data) for leaf in _leaves(error)]
    errors.sort(key=lambda e: [(0, p) if isinstance(p, int) else (1, str(p)) for p in e.absolute_path])
    out = []
    for error in errors:
        line = _describe(error, name)
        if line not in out:
            out.append(line)
    return out


def _leaves(error: Any) -> list[Any]:
    """For a oneOf over forms (an items file, an entry), every error of the form the value has."""
    if error.validator == "oneOf" and error.context and isinstance(error.instance, (dict, list)) and error.instance:
        branches: dict[Any, list[Any]] = {}
        for sub in error.context:
            branches.setdefault(sub.relative_schema_path[0], []).append(sub)
        fitting = [subs for subs in branches.values()
                   if not any(e.validator == "type" and not e.relative_path for e in subs)]
        if len(fitting) == 1:
            return [leaf for sub in fitting[0] for leaf in _leaves(sub)]
    return [error]


def check_items_shape(data: Any) -> None:
    """Raise the first violation of the items schema as an :class:`InputError`.

    Examples
    --------
    >>> check_items_shape({"items": []})
    Traceback (most recent call last):
    ...
    anyorder.errors.InputError: items file: items must not be empty, got []
    """
    problems = schema_problems(data, "items")
    if problems:
        raise InputError(problems[0])
