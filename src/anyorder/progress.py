"""Progress on stderr for long runs: one updating line on a terminal, plain lines elsewhere (through tqdm)."""

from __future__ import annotations

import sys
from typing import Any, TextIO


class ProgressLine:
    """A callable that shows the latest progress event.

    On a terminal the line is a text-only tqdm bar rewritten in place (at most
    every ``min_interval`` seconds; the last event is shown when it closes); on a
    pipe or file each event that changes the text is one line (``tqdm.write``),
    so logs stay readable instead of filling with carriage returns.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> show = ProgressLine(out, min_interval=0)
    >>> show({"container": "M", "plans": 2, "planning": "1 counterexample"})
    >>> show.close()
    >>> out.getvalue()
    'container M | plans 2 | planning 1 counterexample\\n'
    """

    def __init__(self, stream: TextIO | None = None, min_interval: float = 0.1) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self.last_text = ""
        self.bar: Any = None

    @staticmethod
    def format(event: dict[str, Any]) -> str:
        """``key value | key value`` for every field but ``stage``."""
        return " | ".join(f"{k} {v}" for k, v in event.items() if k != "stage")

    def __call__(self, event: dict[str, Any]) -> None:
        from tqdm import tqdm

        text = self.format(event)
        if text == self.last_text:
            return
        self.last_text = text
        if not self.tty:
            tqdm.write(text, file=self.stream)
            self.stream.flush()
            return
        if self.bar is None:
            self.bar = tqdm(file=self.stream, bar_format="{desc}", mininterval=self.min_interval, leave=True,
                            dynamic_ncols=True)
        self.bar.set_description_str(text, refresh=False)
        self.bar.update(0)  # redraws only if min_interval has passed since the last redraw

    def close(self) -> None:
        """End the updating line (terminal only), showing the last event."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
