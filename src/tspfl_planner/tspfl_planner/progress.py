"""Progress of one planning request, as the planner reports it (no rclpy).

``planning.plan_swing_up(..., progress=f)`` calls ``f(PlanProgress(...))``
from the planning thread: after every piece of children in the search
(several times a second, more often than anyone needs), and when the plan's
checks and its feedback design begin. A refinement stage reports with
phase 'refinement' and its iteration, constraint violation and cost.

:class:`ProgressRelay` turns these calls into a steady stream for a
publisher: the latest report, sent every ``period`` seconds with its
elapsed time brought up to date (so the stream keeps its rate while one
step of the planner, a check say, runs for seconds), and at once when the
phase changes.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from typing import Callable, Optional

#: phase names, in the order a request runs through them
PHASES = ('search', 'refinement', 'checks', 'feedback_design')

NAN = math.nan


@dataclass(frozen=True)
class PlanProgress:
    """Where a planning request is. Units as in PlanSwingUp.action's
    feedback; NaN (floats) or 0 (counts): not known (yet)."""
    phase: str                          # one of PHASES
    depth: int = 0                      # search depth being evaluated
    depth_limit: int = 0                # D
    best_metric: float = NAN            # least metric of this depth's leaves
    goal_distance: float = NAN          # rad, least |theta_com - pi| of them
    children_simulated: int = 0         # by this attempt's search so far
    iteration: int = 0                  # refinement iteration
    iteration_limit: int = 0            # its cap (0: none known)
    constraint_violation: float = NAN   # refinement's largest violation
    cost: float = NAN                   # refinement's objective
    elapsed: float = 0.0                # s since the request began planning
    attempt: int = 1                    # search attempt (1 first)

    def __post_init__(self):
        if self.phase not in PHASES:
            raise ValueError(f'phase: must be one of {PHASES}, got '
                             f'{self.phase!r}')

    @property
    def fraction(self) -> Optional[float]:
        """How far the phase is against its known total, in [0, 1], or None
        (no total: the depth limit in the search, the iteration cap in the
        refinement)."""
        if self.phase == 'search' and self.depth_limit > 0:
            return min(1.0, max(0, self.depth) / self.depth_limit)
        if self.phase == 'refinement' and self.iteration_limit > 0:
            return min(1.0, max(0, self.iteration) / self.iteration_limit)
        return None


ProgressHook = Callable[[PlanProgress], None]


def report(progress: Optional[ProgressHook], **fields) -> None:
    """``progress(PlanProgress(**fields))`` when a hook is given."""
    if progress is not None:
        progress(PlanProgress(**fields))


class Cancelled(Exception):
    """``should_stop()`` said stop: raised by the plan's checks and its
    feedback design (the search ends with stop_reason 'cancelled'
    instead); the message says where, e.g. 'during the segment check'."""


def poll(should_stop, where: str) -> None:
    """Raise :class:`Cancelled` (``where``) when ``should_stop()`` is true."""
    if should_stop is not None and should_stop():
        raise Cancelled(where)


def cancel_message(elapsed: float, last: Optional[PlanProgress],
                   message: str) -> str:
    """'cancelled after 1.84 s, in the search at depth 12' (or 'during the
    closed-loop check', ...: where the planner said it stopped)."""
    if message.startswith('cancelled'):
        said = message[len('cancelled'):].strip()
        if not said and last is not None and last.phase == 'search':
            said = f'in the search at depth {last.depth}'
    else:
        said = f'({message})' if message else ''
    return f'cancelled after {elapsed:.2f} s' + (f', {said}' if said else '')


class ProgressRelay:
    """Planner thread -> ``send``: keeps the latest report; ``tick()`` (called
    by a pump thread, see :meth:`running`) sends it once a ``period`` has
    passed since the last send, or at once when its phase differs from the
    last one sent. What is sent carries the elapsed time since the relay
    started."""

    def __init__(self, send: Callable[[PlanProgress], None], *,
                 period: float = 0.25,
                 clock: Callable[[], float] = time.monotonic):
        if not (period > 0):
            raise ValueError(f'period: must be > 0 s, got {period!r}')
        self.send = send
        self.period = float(period)
        self.clock = clock
        self.start = clock()
        self._latest: Optional[PlanProgress] = None
        self._sent_phase: Optional[str] = None
        self._sent_at = -math.inf
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self.sent = 0

    def __call__(self, p: PlanProgress) -> None:
        """The planner's hook: cheap, never blocks on the publisher."""
        with self._lock:
            self._latest = p
            changed = p.phase != self._sent_phase
        if changed:
            self._wake.set()

    @property
    def latest(self) -> Optional[PlanProgress]:
        """The last report the planner made (None: none yet)."""
        with self._lock:
            return self._latest

    def tick(self) -> bool:
        """Send the latest report if it is due; True if one was sent."""
        now = self.clock()
        with self._lock:
            p = self._latest
            if p is None:
                return False
            due = (p.phase != self._sent_phase
                   or now - self._sent_at >= self.period)
            if not due:
                return False
            self._sent_phase, self._sent_at = p.phase, now
        self.send(replace(p, elapsed=now - self.start))
        self.sent += 1
        return True

    def running(self):
        """A context manager: a daemon thread ticks the relay (at a quarter
        of its period) until the block ends."""
        return _Pump(self)


class _Pump:
    def __init__(self, relay: ProgressRelay):
        self.relay = relay
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name='progress-relay')

    def _run(self):
        step = self.relay.period / 4.0
        while not self._stop.is_set():
            try:
                self.relay.tick()
            except Exception:   # a publisher gone at shutdown: stop quietly
                return
            self.relay._wake.wait(step)
            self.relay._wake.clear()

    def __enter__(self):
        self._thread.start()
        return self.relay

    def __exit__(self, *exc):
        self._stop.set()
        self.relay._wake.set()
        self._thread.join(timeout=5.0)
        return False
