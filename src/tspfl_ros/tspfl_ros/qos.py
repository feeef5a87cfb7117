"""The QoS profiles of tspfl's topics, in one place.

- ``RELIABLE``: commands, states, markers, status (keep last 10).
- ``LATCHED``: what a late subscriber must still get (the robot
  description, the last plan): transient local, keep last 1.
- ``JOINT_STATES``: the simulator's /joint_states, keep last 1000 (2 s at
  500 Hz), so that slow reliable readers (the bringup's summary, a
  recorder) miss nothing in lockstep, where the loop runs faster than real
  time and a keep-last writer drops what a reader has not acknowledged.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)


def reliable(depth: int = 10) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE)


def latched(depth: int = 1) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def best_effort(depth: int = 10) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT)


RELIABLE = reliable()
LATCHED = latched()
JOINT_STATES = reliable(1000)
