"""Shared bits of the helper processes: import path and QoS profiles."""

import sys
from pathlib import Path

# make test/msg_samples.py importable from the helper scripts
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402


def qos(durability: str) -> QoSProfile:
    """Reliable, depth 1; 'transient_local' is the QoS planned for /plan."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1 if durability == 'transient_local' else 10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))
