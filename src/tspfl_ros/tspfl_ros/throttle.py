"""Log lines that a flood cannot multiply (no rclpy).

Refusals of outside input (a malformed command, plan or message) are
counted and logged at most once per key every ``period`` s, each line
saying how many like it were swallowed since the last one.

rclpy's loggers fix the severity of each call site (file and line): one
``ThrottledLog`` per severity, each given a ``log`` written on a line of
its own in the caller (``lambda text: logger.warning(text)``), keeps a
warning and an error from sharing the line here.
"""

from __future__ import annotations

import math
import time


class ThrottledLog:
    def __init__(self, log, period: float, clock=time.monotonic):
        """``log(text)``: where a line goes (e.g. a logger's warning)."""
        self.log, self.period, self.clock = log, period, clock
        self.last, self.swallowed = {}, {}

    def __call__(self, key: str, text: str) -> bool:
        """Log ``text`` unless ``key`` was logged less than ``period`` s
        ago; returns whether it was logged."""
        now = self.clock()
        if now - self.last.get(key, -math.inf) >= self.period:
            more = self.swallowed.pop(key, 0)
            self.log(text + (f' ({more} more like it since the last report)'
                             if more else ''))
            self.last[key] = now
            return True
        self.swallowed[key] = self.swallowed.get(key, 0) + 1
        return False
