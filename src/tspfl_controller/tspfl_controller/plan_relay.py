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
import subprocess
import sys
import threading
import time
from typing import Callable, Dict, Optional

from tspfl_ros.parameters import Param

#: the controller's parameter that chooses the relay (declared first, so
#: that the relay starts while the rest of the controller loads)
PARAM = Param('plan_relay', True, 'take /plan in a helper process (python '
              '-m tspfl_controller.plan_relay) and read it from a pipe: '
              'rclpy holds the interpreter while it takes a message, so a '
              'large plan taken in this process holds up the control loop '
              '(about 20 ms per MB on a busy machine); false = a subscription '
              'in this process')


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


#: bytes: the largest serialized plan the relay passes on (100,000 points
#: of a 64-joint chain fit; a larger one is skipped unread)
MAX_PLAN_BYTES = 1 << 30


class PlanRelay:
    """The helper process and the thread that reads its pipe into an
    intake (``plan_intake.PlanIntake``; the plans that come before
    :meth:`attach` wait for it): started again, and said so through
    ``log(text)``, if it ends while the controller runs."""

    def __init__(self, node_name: str, topic: str,
                 log: Callable[[str], None],
                 env: Optional[Dict[str, str]] = None):
        self.log = log
        self.env = env                  # the helper's (None: this one's)
        self.intake = None
        self._early = []
        self._lock = threading.Lock()
        self.argv = [sys.executable, '-m', 'tspfl_controller.plan_relay',
                     node_name, topic]
        self._closed = False
        self.proc = None
        # close() and the start of a helper exclude each other: a helper
        # started after close() looked would be left running, orphaned
        self._proc_lock = threading.Lock()
        self.starts = 0
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name='plan relay')
        self._thread.start()

    def _read(self, n: int) -> Optional[bytes]:
        data = self.proc.stdout.read(n)
        return data if data is not None and len(data) == n else None

    def _run(self) -> None:
        while True:
            with self._proc_lock:
                if self._closed:
                    return
                self.starts += 1
                self.proc = subprocess.Popen(
                    self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                    env=self.env)
            while not self._closed:
                head = self._read(8)
                if head is None:
                    break
                (size,) = struct.unpack('<Q', head)
                if size > MAX_PLAN_BYTES:
                    left = size
                    while left > 0 and self._read(min(left, 1 << 20)):
                        left -= min(left, 1 << 20)
                    self._hand(('refuse', f'a serialized plan of {size} '
                                          f'bytes, more than '
                                          f'{MAX_PLAN_BYTES}'))
                    continue
                raw = self._read(size)
                if raw is None:
                    break
                self._hand(('submit', raw))
            if self._closed:
                return
            code = self.proc.wait()
            self.log(f'the plan relay ended (exit code {code}): starting it '
                     f'again')
            time.sleep(1.0)     # (not a synchronisation: a restart's pace)

    def _hand(self, item) -> None:
        with self._lock:
            if self.intake is None:
                self._early.append(item)
                return
        getattr(self.intake, item[0])(item[1])

    def attach(self, intake) -> None:
        """Where plans go from now on (and those that came already)."""
        with self._lock:
            self.intake = intake
            early, self._early = self._early, []
        for what, x in early:
            getattr(intake, what)(x)

    def close(self) -> None:
        with self._proc_lock:
            self._closed = True
            proc = self.proc
        if proc is None:
            return
        try:
            proc.stdin.close()
            proc.terminate()
            proc.wait(timeout=2.0)
        except Exception:       # noqa: BLE001 (already gone, or stuck)
            proc.kill()


if __name__ == '__main__':
    main()
