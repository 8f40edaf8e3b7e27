"""Progress on stderr for long runs: one updating line on a terminal, plain lines elsewhere."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class ProgressLine:
    """A callable that shows the latest progress event.

    On a terminal the line is rewritten in place (at most ten times a second);
    on a pipe or file each event that changes the text is one line, so logs stay
    readable.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> show = ProgressLine(out, min_interval=0)
    >>> show({"container": "M", "plans": 2, "planning": "1 counterexample"})
    >>> out.getvalue()
    'container M | plans 2 | planning 1 counterexample\\n'
    """

    def __init__(self, stream: TextIO | None = None, min_interval: float = 0.1) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self.last_text = ""
        self.last_time = 0.0

    @staticmethod
    def format(event: dict[str, Any]) -> str:
        """``key value | key value`` for every field but ``stage``."""
        return " | ".join(f"{k} {v}" for k, v in event.items() if k != "stage")

    def __call__(self, event: dict[str, Any]) -> None:
        text = self.format(event)
        now = time.monotonic()
        if text == self.last_text or (self.tty and now - self.last_time < self.min_interval):
            return
        self.last_text, self.last_time = text, now
        if self.tty:
            self.stream.write("\r\033[K" + text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the updating line (terminal only)."""
        if self.tty and self.last_text:
            self.stream.write("\n")
            self.stream.flush()
