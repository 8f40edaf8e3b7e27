"""The checker's own bounds on what it reads, and its own bounded JSON reader.

A certificate is untrusted input, so every size that sizes the checker's work is held to a
limit before the work. These numbers equal those of :mod:`anyorder.limits` on purpose, but
are defined here, as is the reader: the checker imports nothing of the package but the plain
data types (:mod:`anyorder.model`, :mod:`anyorder.errors`), so that no input handling shared
with the solvers stands between a certificate and its verdict.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from anyorder.errors import InputError

MiB = 1024 * 1024
#: Largest certificate file, bytes.
MAX_CERTIFICATE_BYTES = 64 * MiB
#: Deepest nesting of arrays and objects in a certificate.
MAX_JSON_DEPTH = 100
#: Largest mesh file, or embedded mesh bytes, of one item; bytes.
MAX_MESH_BYTES = 64 * MiB
#: Most vertices, and most faces, of one mesh.
MAX_MESH_ELEMENTS = 2_000_000
#: Largest absolute literal, clause id or hint in a proof line.
MAX_LITERAL = 10_000_000


def _size(n: int) -> str:
    return f"{n // MiB} MiB" if n >= MiB and n % MiB == 0 else f"{n} bytes"


def _depth_problem(data: Any, limit: int) -> str | None:
    """None if ``data`` nests at most ``limit`` arrays / objects deep (walked without recursion)."""
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            children: Any = value.values()
        elif isinstance(value, list):
            children = value
        else:
            continue
        if depth > limit:
            return f"nested deeper than {limit} levels"
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return None


def read_bounded_json(path: str | Path, what: str = "certificate") -> Any:
    """Parse a JSON file held to :data:`MAX_CERTIFICATE_BYTES` and :data:`MAX_JSON_DEPTH`.

    Every failure is one :class:`~anyorder.errors.InputError` naming the file and the problem;
    only regular files are read (no FIFO or device can hang or flood the checker).

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "c.json")
    >>> _ = open(path, "w").write('{"format": "x"}')
    >>> read_bounded_json(path)
    {'format': 'x'}
    >>> _ = open(path, "w").write("[" * 1000 + "]" * 1000)
    >>> read_bounded_json(path)
    Traceback (most recent call last):
    anyorder.errors.InputError: ... is not valid JSON: nested deeper than 100 levels
    """
    p = Path(path)
    try:
        info = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} {str(p)!r} does not exist") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc.__class__.__name__}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(f"{what} {str(p)!r} is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(f"{what} {str(p)!r} is not a regular file")
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CERTIFICATE_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc.__class__.__name__}") from None
    if len(raw) > MAX_CERTIFICATE_BYTES:
        raise InputError(f"{what} {str(p)!r} is larger than the limit of {_size(MAX_CERTIFICATE_BYTES)}")
    where = repr(str(p))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{where} is not UTF-8 text (byte {exc.start})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:  # deeper than the interpreter's own limit: certainly past ours
        raise InputError(f"{where} is not valid JSON: nested deeper than {MAX_JSON_DEPTH} levels") from None
    problem = _depth_problem(data, MAX_JSON_DEPTH)
    if problem is not None:
        raise InputError(f"{where} is not valid JSON: {problem}")
    return data
