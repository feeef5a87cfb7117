"""One planning request at a time, for the service and the action together
(no rclpy).

The service claims the slot for the length of its callback. An action goal
claims it when its goal callback accepts it, and holds it until its
execution ends; but rclpy can accept a goal and never execute it (when the
goal response cannot be sent: the client went away). Such a claim, still
pending (never started), lapses after ``grace`` seconds, so that the node
does not stay busy for ever.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Hashable, Optional


class BusySlot:
    def __init__(self, grace: float = 10.0,
                 clock: Callable[[], float] = time.monotonic):
        self.grace = float(grace)
        self.clock = clock
        self._lock = threading.Lock()
        self._owner: Optional[Hashable] = None
        self._pending_since: Optional[float] = None   # None: running

    def claim(self, owner: Hashable, *, pending: bool = False) -> bool:
        """Take the slot for ``owner`` if it is free (or held by a pending
        claim older than ``grace``). ``pending``: the owner will
        :meth:`start` later (an accepted goal)."""
        with self._lock:
            now = self.clock()
            lapsed = (self._pending_since is not None
                      and now - self._pending_since > self.grace)
            if self._owner is not None and not lapsed:
                return False
            self._owner = owner
            self._pending_since = now if pending else None
            return True

    def start(self, owner: Hashable) -> bool:
        """The pending claim of ``owner`` becomes a running one; False if
        it lapsed and another owner took the slot (or it was never held)."""
        with self._lock:
            if self._owner is not owner:
                return False
            self._pending_since = None
            return True

    def release(self, owner: Hashable) -> None:
        """Free the slot if ``owner`` holds it."""
        with self._lock:
            if self._owner is owner:
                self._owner, self._pending_since = None, None

    @property
    def busy(self) -> bool:
        with self._lock:
            return self._owner is not None
