"""Arrays computed from a mesh alone, kept on disk between runs.

Some answers depend only on an item's solid and take seconds to compute: the
resting poses of a scanned object, the convex decomposition a physics replay
collides.  They are kept as ``.npz`` files under ``$ANYORDER_CACHE`` (default
``~/.cache/anyorder``; ``none`` turns the cache off), named by a SHA-256 of
everything the answer depends on, so a changed mesh or setting never reads an
old answer.  A file is written whole or not at all (a temporary name, then a
rename), so runs side by side can share the cache; a file that cannot be read
is computed again, and a cache that cannot be written only costs time.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np


def cache_file(kind: str, key: bytes) -> Path | None:
    """The file that holds the answer of ``kind`` for ``key``, or None when the cache is off.

    Parameters
    ----------
    kind : str
        A folder per kind of answer (``"resting"``, ``"collision"``).
    key : bytes
        Everything the answer depends on (mesh arrays, settings, a format version).

    Examples
    --------
    >>> import os, tempfile
    >>> previous = os.environ.get("ANYORDER_CACHE")
    >>> os.environ["ANYORDER_CACHE"] = "none"
    >>> cache_file("resting", b"key") is None
    True
    >>> os.environ["ANYORDER_CACHE"] = tempfile.mkdtemp()
    >>> cache_file("resting", b"key").parent.name
    'resting'
    >>> _ = os.environ.pop("ANYORDER_CACHE") if previous is None else os.environ.update(ANYORDER_CACHE=previous)
    """
    root = os.environ.get("ANYORDER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "anyorder")
    if root.lower() == "none":
        return None
    return Path(root) / kind / f"{hashlib.sha256(key).hexdigest()}.npz"


def mesh_cache_file(kind: str, vertices: np.ndarray, faces: np.ndarray, settings: str,
                    *arrays: np.ndarray) -> Path | None:
    """:func:`cache_file` for an answer computed from a mesh: keyed by its vertices, faces, ``arrays``, ``settings``.

    The key is the bytes of ``vertices`` as C-ordered float64, ``faces`` as C-ordered int64, each of
    ``arrays`` as C-ordered float64, then ``settings``; a caller puts into ``settings`` whatever else the
    answer depends on (a format version, tolerances, the arrays' shapes).

    Examples
    --------
    >>> import os, tempfile
    >>> previous = os.environ.get("ANYORDER_CACHE")
    >>> os.environ["ANYORDER_CACHE"] = tempfile.mkdtemp()
    >>> square = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    >>> first = mesh_cache_file("maps", square, np.array([[0, 1, 2]]), "v1")
    >>> first == mesh_cache_file("maps", square.tolist(), [[0, 1, 2]], "v1"), first == mesh_cache_file("maps", square, [[0, 1, 2]], "v2")
    (True, False)
    >>> _ = os.environ.pop("ANYORDER_CACHE") if previous is None else os.environ.update(ANYORDER_CACHE=previous)
    """
    parts = [np.ascontiguousarray(vertices, dtype=np.float64).tobytes(), np.ascontiguousarray(faces, dtype=np.int64).tobytes()]
    parts += [np.ascontiguousarray(extra, dtype=np.float64).tobytes() for extra in arrays]
    return cache_file(kind, b"".join(parts) + settings.encode())


def load_arrays(path: Path | None) -> dict[str, np.ndarray] | None:
    """The arrays kept in ``path``, or None when there is no readable file.

    Examples
    --------
    >>> load_arrays(None) is None
    True
    """
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # a damaged file is computed again
        return None


def save_arrays(path: Path | None, **arrays: Any) -> None:
    """Keep ``arrays`` in ``path``, whole or not at all; a cache that cannot be written is skipped.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> target = Path(tempfile.mkdtemp()) / "kind" / "answer.npz"
    >>> save_arrays(target, values=np.arange(3))
    >>> load_arrays(target)["values"].tolist()
    [0, 1, 2]
    """
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f".{os.getpid()}.partial.npz")
        np.savez(partial, **arrays)
        os.replace(partial, path)
    except OSError:
        pass
