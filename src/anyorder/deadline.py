"""A deadline for planner calls, set by the search that makes them.

The certifiers check their time limit between calls, but one call of the
geometric planner can run for a minute on a crowded box.  Inside
:func:`planning_deadline` a planner polls :func:`check_planning_deadline` as it
works and raises :class:`~anyorder.errors.TimeLimitReached` once the deadline
has passed, so a search stops close to its limit.  The deadline is never a
failure: a planner that runs out of time raises, it does not return a
``PlanFailure`` (which would claim the request cannot be packed).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from anyorder.errors import TimeLimitReached

# (absolute perf_counter deadline, the limit in seconds it came from)
_DEADLINE: ContextVar[tuple[float, float] | None] = ContextVar("anyorder_planning_deadline", default=None)


@contextmanager
def planning_deadline(seconds: float | None) -> Iterator[None]:
    """Planner calls made inside the block stop ``seconds`` from now (None: no new limit).

    Nested blocks keep the earlier deadline.

    Parameters
    ----------
    seconds : float or None
        Time left to the caller's limit.

    Examples
    --------
    >>> from anyorder.deadline import planning_deadline, check_planning_deadline
    >>> with planning_deadline(60.0):
    ...     check_planning_deadline()  # well within the minute: returns quietly
    >>> with planning_deadline(0.0):
    ...     try:
    ...         check_planning_deadline()
    ...     except Exception as exc:
    ...         print(type(exc).__name__)
    TimeLimitReached
    """
    outer = _DEADLINE.get()
    inner = outer
    if seconds is not None:
        candidate = (time.perf_counter() + seconds, seconds)
        inner = candidate if outer is None or candidate[0] < outer[0] else outer
    token = _DEADLINE.set(inner)
    try:
        yield
    finally:
        _DEADLINE.reset(token)


def seconds_left() -> float | None:
    """Seconds to the current planning deadline, None outside any.

    Examples
    --------
    >>> from anyorder.deadline import planning_deadline, seconds_left
    >>> seconds_left() is None
    True
    >>> with planning_deadline(10.0):
    ...     0 < seconds_left() <= 10.0
    True
    """
    current = _DEADLINE.get()
    return None if current is None else current[0] - time.perf_counter()


def check_planning_deadline(stats: dict | None = None) -> None:
    """Raise :class:`~anyorder.errors.TimeLimitReached` if the planning deadline has passed.

    Parameters
    ----------
    stats : dict, optional
        The planner's counts so far, carried by the exception.

    Examples
    --------
    >>> from anyorder.deadline import check_planning_deadline
    >>> check_planning_deadline()  # no deadline set: never raises
    """
    current = _DEADLINE.get()
    if current is not None and time.perf_counter() >= current[0]:
        raise TimeLimitReached(current[1], stats)
