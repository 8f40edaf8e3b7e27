"""Container catalogues: the five default open-top boxes and user catalogues.

A catalogue is a list of :class:`~anyorder.model.Container` sorted by cost
(``length + 2 * width + 2 * height``), cheapest first, which is the order the
container optimisation tries them in.  The file format (JSON or TOML) is in
``docs/formats.md``.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from anyorder.errors import InputError
from anyorder.instance import read_json_file
from anyorder.limits import MAX_EXTENT
from anyorder.model import Container

_KEYS = {"name", "length", "width", "height"}


def catalogue_from_data(data: Any, where: str = "catalogue") -> list[Container]:
    """Validate catalogue data (``{"containers": [...]}`` or a bare list), sorted by cost.

    Raises
    ------
    InputError
        Missing or unknown keys, non-positive dimensions, duplicate names, an
        empty list.

    Examples
    --------
    >>> cat = catalogue_from_data([{"name": "big", "length": 0.4, "width": 0.3, "height": 0.2},
    ...                            {"name": "small", "length": 0.2, "width": 0.1, "height": 0.1}])
    >>> [c.name for c in cat]
    ['small', 'big']
    """
    if isinstance(data, Mapping):
        unknown = sorted(set(data) - {"containers"})
        if unknown:
            raise InputError(f"{where}: unknown top-level key {unknown[0]!r} (expected 'containers')")
        if "containers" not in data:
            raise InputError(f"{where}: missing 'containers'")
        entries = data["containers"]
    else:
        entries = data
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{where}: 'containers' must be a non-empty list")
    out: list[Container] = []
    seen: set[str] = set()
    for index, entry in enumerate(entries):
        if not isinstance(entry, Mapping):
            raise InputError(f"{where}: container {index} must be an object with name, length, width, height")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise InputError(f"{where}: container {index} has unknown key {unknown[0]!r}")
        missing = sorted(_KEYS - set(entry))
        if missing:
            raise InputError(f"{where}: container {index} misses {missing[0]!r}")
        name = entry["name"]
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{where}: container {index} needs a non-empty string name")
        if name in seen:
            raise InputError(f"{where}: duplicate container name {name!r}")
        seen.add(name)
        dims = []
        for key in ("length", "width", "height"):
            value = entry[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"{where}: container {name!r} {key} must be a positive number of metres, got {value!r}")
            if value > MAX_EXTENT:
                raise InputError(f"{where}: container {name!r} {key} {value:g} m is past the limit of {MAX_EXTENT:g} m")
            dims.append(float(value))
        out.append(Container(name, *dims))
    return sorted(out, key=lambda c: (c.cost, c.name))


def default_catalogue() -> list[Container]:
    """The five default open-top boxes, cheapest first (see ``docs/formats.md``).

    Examples
    --------
    >>> [c.name for c in default_catalogue()]
    ['small-mailer', 'mailer', 'medium-box', 'large-box', 'shipping-box']
    >>> default_catalogue()[0].cost
    0.66
    """
    text = resources.files("anyorder").joinpath("data/containers.json").read_text(encoding="utf-8")
    return catalogue_from_data(json.loads(text), "default catalogue")


def load_catalogue(path: str | os.PathLike[str]) -> list[Container]:
    """Read a user catalogue, JSON (``.json``) or TOML (``.toml``), sorted by cost.

    Raises
    ------
    InputError
        Missing file, unknown extension, a parse error or a bad entry.

    Examples
    --------
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "boxes.toml")
    >>> _ = open(path, "w").write('[[containers]]\\nname = "tote"\\nlength = 0.6\\nwidth = 0.4\\nheight = 0.3\\n')
    >>> load_catalogue(path)[0].cost
    2.0
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise InputError(f"catalogue {path}: expected a .json or .toml file")
    if suffix == ".json":
        return catalogue_from_data(read_json_file(path, "catalogue file"), f"catalogue {path}")
    from anyorder.limits import MAX_JSON_BYTES, read_capped

    raw = read_capped(path, "catalogue file", MAX_JSON_BYTES)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(f"catalogue {path} cannot be parsed: {exc.__class__.__name__}: {exc}") from None
    return catalogue_from_data(data, f"catalogue {path}")


def find_container(catalogue: Sequence[Container], name: str) -> Container:
    """The container called ``name``.

    Raises
    ------
    InputError
        If there is none; the message lists the names.

    Examples
    --------
    >>> find_container(default_catalogue(), "mailer").width
    0.18
    """
    for container in catalogue:
        if container.name == name:
            return container
    names = ", ".join(c.name for c in catalogue)
    raise InputError(f"unknown container {name!r}; the catalogue has: {names}")
