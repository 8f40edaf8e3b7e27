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

import contextvars
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from anyorder.errors import TimeLimitReached

# The clock every time limit is measured on: wall seconds unless a cpu_clock() block says CPU seconds.
_CLOCK: ContextVar[Callable[[], float]] = ContextVar("anyorder_limit_clock", default=time.perf_counter)
# (absolute deadline on that clock, the limit in seconds it came from)
_DEADLINE: ContextVar[tuple[float, float] | None] = ContextVar("anyorder_planning_deadline", default=None)


def now() -> float:
    """The current reading of the clock that time limits are measured on.

    Wall seconds (``time.perf_counter``) by default; CPU seconds of this process inside :func:`cpu_clock`.

    Examples
    --------
    >>> from anyorder.deadline import now
    >>> now() <= now()
    True
    """
    return _CLOCK.get()()


@contextmanager
def cpu_clock() -> Iterator[None]:
    """Measure every time limit set inside the block in CPU seconds of this process, not wall seconds.

    A search under a CPU limit stops where it would on an idle machine, whatever the load, and
    still returns what it has (the attempts made, the calls spent).  Only limits set inside the
    block use it: a deadline is an instant on the clock it was made with.

    Examples
    --------
    >>> import time
    >>> from anyorder.deadline import cpu_clock, now
    >>> with cpu_clock():
    ...     before = now()
    ...     time.sleep(0.2)  # sleeping spends wall time, not CPU time
    ...     now() - before < 0.1
    True
    """
    token = _CLOCK.set(time.process_time)
    try:
        yield
    finally:
        _CLOCK.reset(token)


def deadline_after(seconds: float | None) -> float | None:
    """The instant, on the limit clock (:func:`now`), ``seconds`` from now (None: no limit).

    Examples
    --------
    >>> from anyorder.deadline import deadline_after, now
    >>> deadline_after(None) is None
    True
    >>> deadline_after(5.0) > now()
    True
    """
    return None if seconds is None else now() + seconds


def remaining(deadline: float | None) -> float | None:
    """Seconds left before ``deadline`` (None: no limit; never negative).

    Examples
    --------
    >>> from anyorder.deadline import deadline_after, remaining
    >>> remaining(None) is None
    True
    >>> 0.0 < remaining(deadline_after(5.0)) <= 5.0
    True
    """
    return None if deadline is None else max(0.0, deadline - now())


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
        candidate = (now() + seconds, seconds)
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
    return None if current is None else current[0] - now()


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
    if current is not None and now() >= current[0]:
        raise TimeLimitReached(current[1], stats)


@contextmanager
def interrupt_at(deadline: float | None, interrupt: Callable[[], object], poll: float = 0.05) -> Iterator[None]:
    """Call ``interrupt`` from a watcher thread once ``deadline`` passes on the caller's limit clock.

    For solvers in C that run with the GIL released and stop when told to (PySAT's
    ``interrupt``, CP-SAT's ``StopSearch``).  The watcher reads the clock of the block
    that opened it (CPU seconds inside :func:`cpu_clock`), so a CPU limit is not cut short
    by a busy machine as a wall-clock timer would be.  It looks at the clock every ``poll``
    seconds and, once the deadline has passed, calls ``interrupt`` again at each look until
    the block ends (a solver that was not yet running when first told does not miss it).

    Examples
    --------
    >>> import time
    >>> from anyorder.deadline import deadline_after, interrupt_at
    >>> told = []
    >>> with interrupt_at(deadline_after(0.05), lambda: told.append("stop")):
    ...     time.sleep(0.3)
    >>> told[0], "again" in told
    ('stop', False)
    >>> with interrupt_at(None, lambda: told.append("again")):
    ...     pass
    >>> "again" in told
    False
    """
    if deadline is None:
        yield
        return
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            left = remaining(deadline)
            if not left:
                interrupt()
            done.wait(min(left, poll) if left else poll)

    # A new thread starts with an empty context: run the watcher in a copy of this one, so it reads this clock.
    watcher = threading.Thread(target=contextvars.copy_context().run, args=(watch,), daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
