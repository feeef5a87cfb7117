"""When the controller re-plans, and when it stops trusting its law (no rclpy).

Plans ride the torque limits and the chain is chaotic (docs/design.md), so
tracking can be lost for good; the controller then asks the planner for a
new plan from the actual state. :class:`ReplanMonitor` decides when, from
the tracking error and the recent share of saturated control cycles. A
verified plan is tracked with large transient errors and much saturation
and still reaches its goal (the planner's closed-loop check accepts it so),
so the defaults fire only on a persistent, large error or on a window of
nothing but saturation: re-planning a plan that would have worked costs
planning time and often does worse.
:class:`RankWatch` tells a brief pass through rank loss of Jbar (every
straight pose of the (theta_com, r_com) task space, including the hanging
start and the upright goal, where the damped pseudo-inverse keeps the law
bounded) from a persistent one (the law no longer controls y: zero torque).
All times are sim time, in s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np


def thresholds_for(values, size: int) -> np.ndarray:
    """error_threshold for a task of ``size`` coordinates: one value for
    every coordinate; more values than coordinates, the first ``size``
    (the default's (theta_com, r_com) pair on a theta_com plan: its
    theta_com value); fewer, the last one repeated."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size >= size:
        return v[:size]
    return np.concatenate([v, np.full(size - v.size, v[-1])])


@dataclass(frozen=True)
class ReplanSettings:
    enabled: bool = True
    #: per task coordinate (unit_i; one value = every coordinate): re-plan
    #: when |y_d - y| stays above it for ``error_duration``; 0 = never for
    #: that coordinate
    error_threshold: Sequence[float] = (1.0, 0.15)
    error_duration: float = 0.3         # s
    #: re-plan when at least this share of the control cycles of the last
    #: ``window`` s saturated a joint (> 1 = never)
    saturation_fraction: float = 1.0
    window: float = 0.5                 # s
    min_interval: float = 2.0           # s between two requests
    max_attempts: int = 5               # requests per controller run

    def validate(self) -> 'ReplanSettings':
        thr = np.asarray(self.error_threshold, dtype=float).reshape(-1)
        if thr.size == 0 or not np.all(np.isfinite(thr)) or np.any(thr < 0):
            raise ValueError(f'replan.error_threshold: need finite values >= '
                             f'0, got {list(self.error_threshold)}')
        for name in ('saturation_fraction', 'window', 'min_interval',
                     'error_duration'):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f'replan.{name}: must be >= 0, got {x}')
        if self.max_attempts < 0:
            raise ValueError(f'replan.max_attempts: must be >= 0, got '
                             f'{self.max_attempts}')
        return self


class ReplanMonitor:
    """Feed :meth:`update` every control cycle; it returns a reason to
    re-plan, or None. A returned reason counts as an attempt."""

    def __init__(self, settings: ReplanSettings):
        self.settings = settings.validate()
        self.attempts = 0
        self.last_request: Optional[float] = None
        self._sat = deque()           # (t, saturated) within the window
        self._sat_count = 0
        self._over_since = None       # error above threshold since

    def restart_window(self) -> None:
        """Forget the error and saturation history (a new plan starts)."""
        self._sat.clear()
        self._sat_count = 0
        self._over_since = None

    def request(self, t: float, reason: str) -> Optional[str]:
        """A re-plan asked for by the caller (e.g. the chain left the
        hold's region): ``reason`` if re-planning is on and the attempts
        and ``min_interval`` allow one now (it counts as an attempt), else
        None."""
        s = self.settings
        if not s.enabled or self.attempts >= s.max_attempts:
            return None
        if self.last_request is not None and \
                t - self.last_request < s.min_interval:
            return None
        self.attempts += 1
        self.last_request = t
        return reason

    def saturated_share(self) -> float:
        return self._sat_count / len(self._sat) if self._sat else 0.0

    def update(self, t: float, error, saturated: bool) -> Optional[str]:
        s = self.settings
        self._sat.append((t, bool(saturated)))
        self._sat_count += bool(saturated)
        while self._sat and self._sat[0][0] < t - s.window:
            self._sat_count -= self._sat.popleft()[1]
        err = np.abs(np.asarray(error, dtype=float))
        thr = thresholds_for(s.error_threshold, err.size)
        over = (thr > 0) & (err > thr)
        if np.any(over):
            if self._over_since is None:
                self._over_since = t
        else:
            self._over_since = None
        if not s.enabled or self.attempts >= s.max_attempts:
            return None
        if self.last_request is not None and \
                t - self.last_request < s.min_interval:
            return None
        reason = None
        if self._over_since is not None and \
                t - self._over_since >= s.error_duration:
            i = int(np.argmax(over))
            reason = (f'tracking error {err[i]:.3g} > {thr[i]:.3g} in '
                      f'coordinate {i} for {t - self._over_since:.2f} s')
        elif (self._sat and t - self._sat[0][0] >= 0.999 * s.window
              and s.window > 0
              and self.saturated_share() >= s.saturation_fraction):
            reason = (f'saturated {100 * self.saturated_share():.0f}% of '
                      f'the last {s.window:g} s')
        if reason is not None:
            self.attempts += 1
            self.last_request = t
        return reason


class RankWatch:
    """sigma_min(Jbar) below ``threshold`` for longer than ``grace`` s and
    for at least ``min_cycles`` control cycles in a row (so that a jump of
    sim time between two cycles, e.g. a simulator catching up with the wall
    clock, does not count as time the law had to leave the rank loss)."""

    def __init__(self, threshold: float, grace: float, min_cycles: int = 1):
        self.threshold, self.grace = threshold, grace
        self.min_cycles = max(1, int(min_cycles))
        self.low_since: Optional[float] = None
        self.low_cycles = 0

    def reset(self) -> None:
        self.low_since = None
        self.low_cycles = 0

    def degenerate(self, t: float, sigma_min: float) -> bool:
        if sigma_min >= self.threshold:
            self.reset()
            return False
        if self.low_since is None:
            self.low_since = t
        self.low_cycles += 1
        return (t - self.low_since > self.grace
                and self.low_cycles > self.min_cycles)


def target_point(task, y_desired, radius_now: float):
    """World (x, y, z) of a polar task target, or None for other tasks.

    ``task`` is a PointPolar task space: angle = atan2(s, d), s = world y,
    d = -z. A task without the radius coordinate takes ``radius_now``.
    """
    coords = getattr(task, 'coords', None)
    if coords is None:
        return None
    values = dict(zip(coords, np.asarray(y_desired, dtype=float)))
    if 'angle' not in values:
        return None
    r = values.get('radius', radius_now)
    a = values['angle']
    return 0.0, float(r * math.sin(a)), float(-r * math.cos(a))
