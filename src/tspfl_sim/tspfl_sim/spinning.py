"""One thread, two executors: the control loop's callback and everything else.

rclpy's executor rebuilds its wait set from every entity of its nodes on
each spin, in Python: with the parameter services, a few services, timers,
a client and the QoS event handlers of every publisher and subscription, a
node costs a few hundred microseconds per spin on these machines, more than
a DDS round trip's own share. The closed loop's callback (the simulator's
effort command, the controller's joint state) therefore lives on a small
"loop" node of its own, spun by its own SingleThreadedExecutor; the node
with the parameters, services, timers and the other subscriptions is spun
in the same thread between loop callbacks, one ready callback every
``rest_period`` of wall time (its callbacks are rare: timers, services,
plans, /clock). Single-threaded throughout: no locks, and a callback never
runs while another does.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node


def loop_node(name: str, context=None) -> Node:
    """A node for the loop callback only: no parameter services, no rosout."""
    return Node(name, context=context, start_parameter_services=False,
                enable_rosout=False)


def spin_loop_and_rest(loop: Node, rest: Node, *,
                       rest_period: float = 0.02) -> None:
    """Spin ``loop`` (waiting for its callbacks) and ``rest`` (polled every
    ``rest_period`` s for one ready callback) until the context shuts
    down. Raises what the executors raise (KeyboardInterrupt,
    ExternalShutdownException)."""
    context = rest.context
    hot = SingleThreadedExecutor(context=context)
    hot.add_node(loop)
    other = SingleThreadedExecutor(context=context)
    other.add_node(rest)
    next_rest = 0.0
    try:
        while rclpy.ok(context=context):
            hot.spin_once(timeout_sec=rest_period)
            now = time.monotonic()
            if now >= next_rest:
                next_rest = now + rest_period
                other.spin_once(timeout_sec=0.0)
    finally:
        hot.shutdown(timeout_sec=0.1)
        other.shutdown(timeout_sec=0.1)


def run_node(label: str, make_node, spin, close=None, args=None) -> None:
    """The main() of every tspfl node, in the Jazzy idiom: init, build the
    node, spin until Ctrl-C or shutdown, then destroy and shut down.

    A ValueError while building (a bad parameter) is printed with ``label``
    and exits with status 2. ``close(node)`` destroys the node (default:
    ``node.destroy_node()``).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # Ctrl-C shuts the context down, possibly while a callback publishes
        if rclpy.ok():
            raise
    except ValueError as exc:
        print(f'{label}: {exc}', flush=True)
        raise SystemExit(2)
    finally:
        if node is not None:
            (close or Node.destroy_node)(node)
        rclpy.try_shutdown()
