"""Time stamps and durations as integer nanoseconds (no rclpy).

Sim time is kept in integer nanoseconds everywhere, so that a period of
2 ms stays exactly 2 ms after any number of steps; these convert to and
from builtin_interfaces Time and Duration (or anything with ``sec`` and
``nanosec``).
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration, Time

NS = 1_000_000_000


def ns_of(stamp) -> int:
    """Time or Duration (``sec``, ``nanosec``) -> integer ns."""
    return stamp.sec * NS + stamp.nanosec


def seconds_of(stamp) -> float:
    """Time or Duration -> s."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_of(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


def set_stamp(stamp, ns: int) -> None:
    """Refill a Time in place (messages built once and reused)."""
    stamp.sec, stamp.nanosec = divmod(ns, NS)


def duration_of(seconds: float) -> Duration:
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // NS, nanosec=ns % NS)
