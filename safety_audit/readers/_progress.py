"""A one-line progress bar on stderr for long reads.

Nothing is drawn during the first half second, so short reads stay silent; then the line is
redrawn at most ten times a second and erased when the read ends.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]

_DELAY_S = 0.5
_INTERVAL_S = 0.1
_WIDTH = 30


class Progress:
    """Progress of one read, in any unit (messages here).

    Args:
        total: Units of the whole read.
        label: Shown before the bar.
        enabled: True to draw, False never, None to draw only when ``stream`` is a terminal.
        stream: Where to draw; stderr when None.
    """

    def __init__(
        self,
        total: int,
        label: str,
        enabled: bool | None = None,
        stream: TextIO | None = None,
    ) -> None:
        self._stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self._stream, "isatty", None)
            enabled = bool(isatty is not None and isatty())
        self._enabled = enabled and total > 0
        self._total = max(total, 1)
        self._label = label
        self._done = 0
        self._started = time.monotonic()
        self._next = self._started + _DELAY_S
        self._drawn = False

    @property
    def enabled(self) -> bool:
        """Whether anything may be drawn."""
        return self._enabled

    def advance(self, amount: int = 1) -> None:
        """Count ``amount`` more units done; redraw when it is time."""
        self._done += amount
        if self._enabled:
            now = time.monotonic()
            if now >= self._next:
                self._next = now + _INTERVAL_S
                self._draw(now)

    def _draw(self, now: float) -> None:
        fraction = min(self._done / self._total, 1.0)
        filled = round(fraction * _WIDTH)
        bar = "#" * filled + "-" * (_WIDTH - filled)
        line = f"\r{self._label} [{bar}] {fraction:4.0%} {now - self._started:5.1f} s"
        self._stream.write(line)
        self._stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Erase the bar if it was drawn."""
        if self._drawn:
            width = len(self._label) + _WIDTH + 20
            self._stream.write("\r" + " " * width + "\r")
            self._stream.flush()
            self._drawn = False
        self._enabled = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
