"""A progress bar on stderr for the commands that work through many frames (``solve`` batches, ``track``).

Drawn only when stderr is a terminal and the output is not ``--json`` (:func:`progress_for`); otherwise every
call is a no-op, so a log or a pipe never holds carriage returns. Plain text, no dependency: ``[#####.....] 5/21
name``. :meth:`Progress.clear` wipes the line before other output is printed to the same terminal.
"""

from __future__ import annotations

import sys
from typing import TextIO


class Progress:
    """``progress(done, total, label)`` redraws the bar; ``clear()`` wipes it; ``enabled`` False draws nothing."""

    def __init__(self, enabled: bool, stream: TextIO | None = None, width: int = 30) -> None:
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self._last: tuple[int, str] | None = None

    def __call__(self, done: int, total: int, label: str = "") -> None:
        if not self.enabled:
            return
        filled = self.width * done // max(total, 1)
        if self._last == (filled, label) and done != total:
            return
        self._last = (filled, label)
        text = f"[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}"
        if label:
            text += f" {label}"
        self.stream.write(f"\r\033[K{text}")
        if done >= total:
            self.stream.write("\n")
            self._last = None
        self.stream.flush()

    def clear(self) -> None:
        """Wipes the bar's line (before printing a result to the same terminal)."""
        if self.enabled and self._last is not None:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self._last = None


def progress_for(json_output: bool, n_items: int = 2) -> Progress:
    """A :class:`Progress` enabled only for several items, without ``--json``, when stderr is a terminal."""
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    return Progress(enabled=tty and not json_output and n_items > 1)
