"""An rclpy node inside the test process that records topics, publishes and
calls services over real DDS, with every wait bounded.

Uses a private rclpy Context (as rclpy's own tests do), so nothing leaks
between tests; ``close()`` destroys the node and shuts the context down.
Import it inside a test or fixture: math tests must not import rclpy.
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)


def qos(depth: int = 1000, latched: bool = False) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


class Box(list):
    """The messages kept of one topic; ``received`` counts every message
    that came, also those dropped by ``keep`` (the list's length stops
    growing at ``keep``: count new arrivals with ``received``)."""
    received = 0

    def since(self, mark: int) -> list:
        """The kept messages that arrived after ``received`` was ``mark``."""
        return self[max(0, len(self) - (self.received - mark)):]


class Probe:
    def __init__(self, name: str = 'tspfl_test_probe'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages = defaultdict(Box)    # topic -> [msg, ...]
        self.publishers = {}

    def record(self, topic: str, msg_type, *, latched: bool = False,
               depth: int = 1000, keep: int = 0):
        """Keep every message on ``topic`` (the last ``keep`` if > 0)."""
        box = self.messages[topic]

        def on_msg(m):
            box.received += 1
            box.append(m)
            if keep and len(box) > keep:
                del box[0]
        self.node.create_subscription(msg_type, topic, on_msg,
                                      qos(depth, latched))
        return box

    def publisher(self, topic: str, msg_type, *, latched: bool = False):
        if topic not in self.publishers:
            self.publishers[topic] = self.node.create_publisher(
                msg_type, topic, qos(10, latched))
        return self.publishers[topic]

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.02, seconds))

    def wait_for(self, condition: Callable[[], object], timeout: float,
                 what: str, *, on_timeout: Callable[[], str] = None):
        """Spin until ``condition()`` is truthy; return its value. Raises
        AssertionError naming ``what`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value:
                return value
            if time.monotonic() > deadline:
                extra = on_timeout() if on_timeout else ''
                raise AssertionError(f'timed out after {timeout:.0f} s '
                                     f'waiting for {what}\n{extra}')
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        client = self.node.create_client(srv_type, name)
        try:
            self.wait_for(client.service_is_ready, timeout, f'service {name}')
            future = client.call_async(request)
            self.wait_for(future.done, timeout, f'the answer of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
