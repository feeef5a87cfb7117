"""One thread: the control loop's callback on an executor of its own, the rest on another.

The closed loop's callback (the simulator's effort command, the
controller's joint state) lives on a small "loop" node of its own, with
nothing else on it: no parameter services, no rosout, no /clock. Its
executor therefore waits on one subscription (and, in real time, one
timer), and a spin costs what rclpy's executor costs for a bare node. The
node with the parameters, services, timers and the other subscriptions is
spun by a second executor in the same thread between loop callbacks, one
ready callback every ``rest_period`` of wall time (its callbacks are rare:
timers, services, plans, /clock). Single-threaded throughout: no locks,
and a callback never runs while another does. Public rclpy API only.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter


def loop_node(name: str, context=None) -> Node:
    """A node for the loop callback only: no parameter services, no rosout,
    and no /clock subscription (a parameter file's ``/**: use_sim_time:
    true`` reaches this node too; it keeps no time of its own, and /clock
    would wake the loop for nothing)."""
    return Node(name, context=context, start_parameter_services=False,
                enable_rosout=False, parameter_overrides=[
                    Parameter('use_sim_time', Parameter.Type.BOOL, False)])


def serialized_codecs(node: Node, enabled: bool, reader, writer):
    """(reader, writer) of the loop's serialized JointState I/O
    (``joint_state_cdr``) when ``enabled`` and rclpy reads and writes
    JointState as they do; else (None, None), said once."""
    if not enabled:
        return None, None
    if reader.check() and writer.check():
        return reader, writer
    node.get_logger().warning('serialized_io: this RMW does not write '
                              'JointState as expected: using plain messages')
    return None, None


def subscribe_loop(loop: Node, msg_type, topic: str, qos, reader, on_raw,
                   on_message):
    """The loop's one subscription: serialized into ``on_raw`` when there is
    a ``reader``, else deserialized into ``on_message``."""
    if reader is not None:
        return loop.create_subscription(msg_type, topic, on_raw, qos,
                                        raw=True)
    return loop.create_subscription(msg_type, topic, on_message, qos)


def spin_loop_and_rest(loop: Node, rest: Node, *,
                       rest_period: float = 0.02) -> None:
    """Spin ``loop`` (waiting for its messages and timers) and ``rest``
    (polled every ``rest_period`` s for one ready callback) until the
    context shuts down. Raises what the executors raise
    (KeyboardInterrupt, ExternalShutdownException)."""
    context = rest.context
    hot = SingleThreadedExecutor(context=context)
    hot.add_node(loop)
    other = SingleThreadedExecutor(context=context)
    other.add_node(rest)
    rest_ns = int(rest_period * 1e9)
    next_rest = 0
    try:
        while context.ok():
            now = time.monotonic_ns()
            if now >= next_rest:
                next_rest = now + rest_ns
                other.spin_once(timeout_sec=0.0)
                timeout = rest_ns
            else:
                timeout = next_rest - now
            hot.spin_once(timeout_sec=timeout * 1e-9)
        raise ExternalShutdownException()
    finally:
        hot.shutdown(timeout_sec=0.1)
        other.shutdown(timeout_sec=0.1)


def spin_until_shutdown(spin, node) -> None:
    """``spin(node)`` until Ctrl-C, SIGTERM or shutdown, which all end it
    quietly: a signal shuts the context down, possibly while a callback
    publishes or the executor builds its wait set, and rcl then raises
    RCLError ("context is not valid"); any other error is raised."""
    try:
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():      # an error of a live context is a real one
            raise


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
        spin_until_shutdown(spin, node)
    except ValueError as exc:
        print(f'{label}: {exc}', flush=True)
        raise SystemExit(2)
    finally:
        if node is not None:
            (close or Node.destroy_node)(node)
        rclpy.try_shutdown()
