"""Messages for a person: warnings through :mod:`logging`, each once per run, one line each; plurals.

Code that notices something worth saying (a mesh replaced by its hull, a
candidate set skipped) calls :func:`notice` with a key naming the object; a
key already said in this process is not said again.  The messages go to the
``anyorder`` logger, which the command line prints as
``anyorder: warning: ...`` (clearing a progress line first).  A batch worker
collects its notices with :class:`collected` and hands them back with its
result; the parent says each one once (:func:`notice` again), so a run with
many worker processes or a Dask cluster prints each warning once, as one line.

Examples
--------
>>> with collected() as said:
...     notice("mesh:a", "the mesh of a was not closed")
...     notice("mesh:a", "the mesh of a was not closed")
>>> said
['the mesh of a was not closed']
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TextIO

LOGGER = logging.getLogger("anyorder")
_said: set[str] = set()


def notice(key: str, message: str) -> None:
    """Say ``message`` on the ``anyorder`` logger unless ``key`` was said already in this process.

    Examples
    --------
    >>> with collected() as said:
    ...     notice("k", "first"); notice("k", "again")
    >>> said
    ['first']
    """
    if key in _said:
        return
    _said.add(key)
    LOGGER.warning(message)


def new_run() -> None:
    """Forget what was said, so that the next run in this process says its warnings again.

    Examples
    --------
    >>> with collected() as said:
    ...     notice("r", "once"); new_run(); notice("r", "once")
    >>> said
    ['once', 'once']
    """
    _said.clear()


def plural(count: int, noun: str, nouns: str | None = None) -> str:
    """``"1 plan"``, ``"2 plans"``: a count with its noun in the right number.

    Examples
    --------
    >>> plural(1, "plan"), plural(20, "item set"), plural(2, "class", "classes")
    ('1 plan', '20 item sets', '2 classes')
    """
    return f"{count} {noun if count == 1 else (nouns or noun + 's')}"


def replay(messages: Iterable[str]) -> None:
    """Say messages collected elsewhere (a worker), each once per run.

    Examples
    --------
    >>> with collected() as said:
    ...     replay(["from a worker", "from a worker"])
    >>> said
    ['from a worker']
    """
    for message in messages:
        notice(message, message)


class _ListHandler(logging.Handler):
    def __init__(self, out: list[str]) -> None:
        super().__init__(logging.WARNING)
        self.out = out

    def emit(self, record: logging.LogRecord) -> None:
        self.out.append(record.getMessage())


@contextmanager
def collected(forget: bool = True) -> Iterator[list[str]]:
    """Collect the notices said inside the block instead of printing them.

    Parameters
    ----------
    forget : bool
        Start from an empty set of keys, so a worker reports what it notices
        even when it said it for an earlier task (the parent deduplicates).
    """
    out: list[str] = []
    handler = _ListHandler(out)
    saved_handlers, saved_propagate, saved_said = LOGGER.handlers[:], LOGGER.propagate, set(_said)
    if forget:
        _said.clear()
    LOGGER.handlers[:] = [handler]
    LOGGER.propagate = False
    try:
        yield out
    finally:
        LOGGER.handlers[:] = saved_handlers
        LOGGER.propagate = saved_propagate
        _said.clear()
        _said.update(saved_said)


class _LineHandler(logging.Handler):
    """``anyorder: warning: MESSAGE`` on its own line, clearing a progress line on a terminal."""

    def __init__(self, stream: TextIO | None = None) -> None:
        super().__init__(logging.WARNING)
        self.stream = stream

    def emit(self, record: logging.LogRecord) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        clear = "\r\033[K" if getattr(stream, "isatty", lambda: False)() else ""
        stream.write(f"{clear}anyorder: {record.levelname.lower()}: {record.getMessage()}\n")
        stream.flush()


def print_notices(stream: TextIO | None = None) -> None:
    """Print the ``anyorder`` logger's warnings as one line each on ``stream`` (default stderr).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> print_notices(out)
    >>> notice("doc-example", "something to say"); out.getvalue()
    'anyorder: warning: something to say\\n'
    >>> LOGGER.handlers.clear()
    """
    LOGGER.handlers[:] = [_LineHandler(stream)]
    LOGGER.propagate = False
    LOGGER.setLevel(logging.WARNING)
