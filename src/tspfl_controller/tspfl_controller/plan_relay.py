"""Takes /plan in a process of its own and hands the serialized plans to
the controller through a pipe.

rclpy holds the interpreter while it takes a message, for the whole copy
(about 20 ms per MB on a busy machine, half a second for a 100,000-point
plan): in the controller's process that would hold up the control loop
whatever thread did it. So the controller starts this helper
(``python -m tspfl_controller.plan_relay NODE TOPIC``: node
``<controller>_plan_relay`` on the controller's resolved plan topic)
and reads its standard output in a worker thread: each plan as an 8-byte
little-endian length and the bytes. The helper ends when its standard
input closes (the controller is gone) or on SIGINT/SIGTERM.
"""

from __future__ import annotations

import os
import struct
import sys
import threading


def main(argv=None) -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from tspfl_msgs.msg import SwingUpPlan
    from tspfl_ros.qos import LATCHED

    args = sys.argv[1:] if argv is None else argv
    name, topic = (args + ['controller_plan_relay', '/plan'][len(args):])[:2]
    rclpy.init(args=[])
    out = sys.stdout.buffer
    lock = threading.Lock()

    def on_plan(raw: bytes) -> None:
        with lock:
            out.write(struct.pack('<Q', len(raw)))
            out.write(raw)
            out.flush()

    def watch_stdin() -> None:
        try:
            while sys.stdin.buffer.read(1):
                pass
        finally:
            os._exit(0)         # the controller is gone

    threading.Thread(target=watch_stdin, daemon=True).start()
    node = Node(name, start_parameter_services=False, enable_rosout=False)
    node.create_subscription(SwingUpPlan, topic, on_plan, LATCHED, raw=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException, BrokenPipeError):
        pass
    finally:
        try:
            node.destroy_node()
            rclpy.try_shutdown()
        except Exception:       # noqa: BLE001 (shutting down anyway)
            pass


if __name__ == '__main__':
    main()
