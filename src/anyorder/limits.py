"""The bounds every input is held to, checked before any work that grows with it.

Every file anyorder reads is untrusted: a size, a nesting depth or a count past
these limits is refused with one line (exit 2) before memory is spent on it.
``docs/guide.md`` lists them for users; change them here and only here.

Examples
--------
>>> MAX_JSON_DEPTH, MAX_ITEMS
(100, 200)
"""

from __future__ import annotations

import errno
import math
import os
import re
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from anyorder.errors import InputError

MiB = 1 << 20

#: Largest JSON file read (instance, items, catalogue, certificate, plan); bytes.
MAX_JSON_BYTES = 64 * MiB
#: Largest line of a JSON-lines file (dataset, results); bytes.
MAX_JSON_LINE_BYTES = 4 * MiB
#: Largest JSON-lines file (dataset, results); bytes.
MAX_JSONL_BYTES = 256 * MiB
#: Deepest nesting of arrays and objects in any JSON read (a QOP policy of n items nests about 2n + 4).
MAX_JSON_DEPTH = 100
#: Most items in one item set, after counts are expanded.
MAX_ITEMS = 200
#: Largest mesh file (an item's STL / OBJ / PLY, or a certificate's mesh file or embedded mesh bytes); bytes.
MAX_MESH_BYTES = 64 * MiB
#: Most vertices, and most faces, of one mesh.
MAX_MESH_ELEMENTS = 2_000_000
#: Largest extent of an item or a container, metres.
MAX_EXTENT = 10.0
#: Most heightmap cells of one container at the chosen resolution.
MAX_GRID_CELLS = 4_000_000
#: Metres per heightmap cell when none is given (5 mm): with MAX_GRID_CELLS it sets the largest default grid.
DEFAULT_RESOLUTION = 0.005
#: Most yaw angles per resting pose.
MAX_YAW_STEPS = 360
#: Largest DIMACS file; bytes.
MAX_DIMACS_BYTES = 64 * MiB
#: Most variables and most clauses of a DIMACS formula, and of their product (the reduction's work grows with it).
MAX_DIMACS_VARIABLES = 100_000
MAX_DIMACS_CLAUSES = 1_000_000
MAX_DIMACS_PRODUCT = 10_000_000
#: Largest variable of a DRUP proof line or a DIMACS clause.
MAX_LITERAL = 10_000_000
#: Most item sets in one dataset file.
MAX_DATASET_RECORDS = 1_000_000


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,127}")


def safe_name_problem(name: Any) -> str | None:
    """None if ``name`` can be a file name on its own (letters, digits, ``. _ + -``, no leading dot), else why not.

    Examples
    --------
    >>> safe_name_problem("5-0001") is None
    True
    >>> safe_name_problem("../../escaped")
    "'../../escaped' is not a safe name (letters, digits and . _ + - only, not starting with . or -)"
    """
    if isinstance(name, str) and _SAFE_NAME.fullmatch(name):
        return None
    return f"{name!r} is not a safe name (letters, digits and . _ + - only, not starting with . or -)"


def check_readable(path: str | os.PathLike[str], what: str) -> os.stat_result:
    """The status of a file to be read, or a one-line refusal: missing, a folder, or not readable.

    Nothing is opened (a pipe is not read from, nor waited on), so the answer is immediate:
    the command line asks it of every input file while it parses its arguments.

    Parameters
    ----------
    path : path
    what : str
        Names the file in messages (``"items file"``).

    Raises
    ------
    InputError
        Missing, a folder, or not readable by this process.

    Examples
    --------
    >>> check_readable(os.devnull, "file").st_size
    0
    >>> check_readable("no-such-items.json", "items file")
    Traceback (most recent call last):
    anyorder.errors.InputError: items file 'no-such-items.json' does not exist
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
    if not os.access(p, os.R_OK):
        raise InputError(f"cannot read {what} {str(p)!r}: {os.strerror(errno.EACCES)}")
    return info


def read_capped(path: str | os.PathLike[str], what: str, cap: int, *, regular_only: bool = False) -> bytes:
    """The bytes of ``path``, refused past ``cap`` bytes (checked before reading, and while reading).

    Parameters
    ----------
    path : path
    what : str
        Names the file in messages (``"items file"``).
    cap : int
        Largest size accepted, bytes.
    regular_only : bool
        Refuse FIFOs, devices and sockets (for files a document names, not the user).

    Raises
    ------
    InputError
        Missing, unreadable, not a regular file (with ``regular_only``), or too large.

    Examples
    --------
    >>> import tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "f.txt")
    >>> _ = open(path, "w").write("hello")
    >>> read_capped(path, "file", 10)
    b'hello'
    >>> read_capped(path, "file", 3)
    Traceback (most recent call last):
    anyorder.errors.InputError: file ... is larger than the limit of 3 bytes
    """
    p = Path(path)
    info = check_readable(p, what)
    if regular_only and not stat.S_ISREG(info.st_mode):
        raise InputError(f"{what} {str(p)!r} is not a regular file")
    if stat.S_ISREG(info.st_mode) and info.st_size > cap:
        raise InputError(f"{what} {str(p)!r} is larger than the limit of {_size(cap)}")
    try:
        with open(p, "rb") as fh:
            data = fh.read(cap + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc.__class__.__name__}") from None
    if len(data) > cap:
        raise InputError(f"{what} {str(p)!r} is larger than the limit of {_size(cap)}")
    return data


def _size(n: int) -> str:
    return f"{n // MiB} MiB" if n >= MiB and n % MiB == 0 else f"{n} bytes"


def json_depth_error(data: Any, limit: int = MAX_JSON_DEPTH) -> str | None:
    """None if ``data`` nests at most ``limit`` arrays / objects deep, else the message (walked without recursion).

    Examples
    --------
    >>> json_depth_error([[1], {"a": [2]}]) is None
    True
    >>> json_depth_error([[[0]]], limit=2)
    'nested deeper than 2 levels'
    """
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


def one_line(problems: Sequence[str], what: str = "problems") -> str:
    """Several problems in one line: all of them when few, else the count and the first five.

    Examples
    --------
    >>> one_line(["entry 0: bad", "entry 2: worse"], "bad item entries")
    '2 bad item entries: entry 0: bad; entry 2: worse'
    >>> one_line(["only one"])
    'only one'
    """
    if len(problems) == 1:
        return problems[0]
    shown = "; ".join(problems[:5])
    more = f"; and {len(problems) - 5} more" if len(problems) > 5 else ""
    return f"{len(problems)} {what}: {shown}{more}"


def check_unique_positive(entries: Iterable[tuple[str, float]], twice: str, not_positive: str) -> None:
    """Refuse a repeated id or a mass that is not positive, in the order given.

    Parameters
    ----------
    entries : iterable of (id, mass)
    twice, not_positive : str
        The messages, as :meth:`str.format` templates over ``id`` (and ``mass``).

    Raises
    ------
    InputError
        At the first repeated id or non-positive (or NaN) mass.

    Examples
    --------
    >>> check_unique_positive([("a", 1.0), ("b", 2.0)], "{id!r} twice", "{id!r}: {mass}")
    >>> check_unique_positive([("a", 1.0), ("a", 2.0)], "{id!r} twice", "{id!r}: {mass}")
    Traceback (most recent call last):
    ...
    anyorder.errors.InputError: 'a' twice
    """
    seen: set[str] = set()
    for key, mass in entries:
        if key in seen:
            raise InputError(twice.format(id=key))
        seen.add(key)
        if not mass > 0:
            raise InputError(not_positive.format(id=key, mass=mass))


def check_grid(length: float, width: float, resolution: float, what: str) -> None:
    """Refuse a heightmap past :data:`MAX_GRID_CELLS` cells before it is allocated.

    Examples
    --------
    >>> check_grid(0.6, 0.4, 0.005, "a tote")
    >>> check_grid(1e6, 1.0, 0.005, "a hangar")
    Traceback (most recent call last):
    anyorder.errors.InputError: a hangar at 0.005 m cells needs 4e+10 heightmap cells, past the limit of 4000000
    >>> check_grid(0.3, 0.2, 1e-300, "a mailer")
    Traceback (most recent call last):
    anyorder.errors.InputError: a mailer at 1e-300 m cells needs inf heightmap cells, past the limit of 4000000
    """
    if not (math.isfinite(length) and math.isfinite(width)):
        raise InputError(f"{what} has no finite size")
    along, across = length / resolution - 1e-9, width / resolution - 1e-9
    if math.isfinite(along) and math.isfinite(across) and along * across <= 2 * MAX_GRID_CELLS:
        cells: float = math.ceil(along) * math.ceil(across)  # exact where the grid may fit
    else:
        cells = along * across  # a float (inf past its range), far past the limit: no integer to overflow
    if cells > MAX_GRID_CELLS:
        raise InputError(f"{what} at {resolution:g} m cells needs {cells:.3g} heightmap cells, past the limit of "
                         f"{MAX_GRID_CELLS}")
