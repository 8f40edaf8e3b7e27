"""The exceptions anyorder raises.

``InputError`` means the caller gave something malformed (the command line exits
with status 2 and a one-line message); ``Infeasible`` is a real answer: no plan,
no guarantee.
"""

from __future__ import annotations


class AnyorderError(Exception):
    """Base class of every error anyorder raises on purpose."""


class InputError(AnyorderError, ValueError):
    """Malformed input: an unknown item, a cyclic CDG, a bad file.

    Examples
    --------
    >>> from anyorder.errors import InputError
    >>> str(InputError("unknown item 'x' in CDG 2"))
    "unknown item 'x' in CDG 2"
    """


class Infeasible(AnyorderError):
    """A well-posed question whose answer is "no": nothing packs, nothing is certified.

    Parameters
    ----------
    reason : str
        What could not be done.
    counterexample : object, optional
        The witness (for example the arrival order the planner could not pack).
    """

    def __init__(self, reason: str, counterexample: object | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.counterexample = counterexample


class TimeLimitReached(AnyorderError):
    """A search ran out of its time budget before it could answer.

    The command line reports it on stderr and exits with status 3; the partial
    statistics ride along in ``stats``.
    """

    def __init__(self, seconds: float, stats: dict | None = None) -> None:
        super().__init__(f"time limit of {seconds:g} s reached before an answer")
        self.seconds = seconds
        self.stats = dict(stats or {})

    def __reduce__(self) -> tuple:  # crosses process pools with its fields, not its message
        return (type(self), (self.seconds, self.stats))


class OracleError(AnyorderError):
    """An oracle broke its contract (a plan that ignores the requested precedences or fixed poses)."""
