"""Rate-limited log lines, for complaints that a faulty or hostile publisher could repeat at any rate."""
from __future__ import annotations

import math
import time
from typing import Callable

LOG_PERIOD = 5.0  # s (steady clock): at most one line per period


class RateLimitedLog:
    """Pass lines to ``log`` at most once per ``period`` (steady) seconds; count what was held back."""

    def __init__(self, log: Callable[[str], None], period: float = LOG_PERIOD) -> None:
        self.log = log
        self.period = period
        self._last_line = -math.inf  # time.monotonic() of the last line
        self._held = 0  # lines held back since then

    def emit(self, line: str) -> None:
        """Log ``line`` (with the number held back since the last one) unless a line went out within a period."""
        now = time.monotonic()
        if now - self._last_line < self.period:
            self._held += 1
            return
        more = f" ({self._held} more like it since the last report)" if self._held else ""
        self.log(line + more)
        self._last_line = now
        self._held = 0
