"""One thread: the control loop's callback on a lean wait set, the rest on an executor.

rclpy's executor rebuilds its wait set from every entity of its nodes on
each spin, in Python, and wraps every callback in a Task and a coroutine:
with the parameter services, a few services, timers, a client and the QoS
event handlers of every publisher and subscription, a node costs a few
hundred microseconds per spin on these machines, more than a DDS round
trip's own share; even a bare node costs about 100 us, and a spin with a
timeout creates (and destroys) an rcl timer for it. The closed loop's
callback (the simulator's effort command, the controller's joint state)
therefore lives on a small "loop" node of its own, waited on by a
:class:`LoopSpinner`: one ``rclpy`` wait set built once for that node's
subscriptions and timers (and the SIGINT guard condition), as
``rclpy.wait_for_message`` does, refilled and waited on per cycle, the
messages taken and the callbacks called directly. The node with the
parameters, services, timers and the other subscriptions is spun by a
SingleThreadedExecutor in the same thread between loop callbacks, one ready
callback every ``rest_period`` of wall time (its callbacks are rare:
timers, services, plans, /clock), and so are the loop node's QoS event
handlers (incompatible QoS or type: rare too). Single-threaded throughout:
no locks, and a callback never runs while another does.

The wait set is rclpy's own (``rclpy.impl``, the extension its executor
and ``wait_for_message`` use), not the executor: besides its cost per spin,
a node taking a 500 Hz topic through ``SingleThreadedExecutor.spin_once``
grows by about 0.15 MB/min, where one wait set that takes every queued
message stays flat (``bench/soak_bench.py``).
"""

from __future__ import annotations

import inspect
import time
from contextlib import ExitStack

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.task import Task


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


def _takes_info(callback) -> bool:
    """Whether a subscription callback takes (message, info), as rclpy
    decides it: by the number of its parameters."""
    return len(inspect.signature(callback).parameters) == 2


class LoopSpinner:
    """Waits on the subscriptions and timers of one node with a wait set
    built once, and calls their callbacks directly (no Task, no coroutine,
    no per-spin rcl timer).

    The node's entities are taken when the spinner is made: create every
    subscription and timer of the loop node before. Subscription queues are
    drained (every message taken, in order) on each wake-up; a subscription
    callback may take the message alone or (message, info), as in rclpy.
    The node's waitables (the QoS event handlers of its subscriptions) are
    not on the hot wait set: :meth:`poll_waitables` serves them, called
    now and then. Use as a context manager (it holds the entities' handles,
    as rclpy's executor does while it waits, and releases them on exit).
    """

    def __init__(self, node: Node):
        self.context = node.context
        self.subscriptions = [
            (sub, sub.handle, sub.msg_type, sub.raw, sub.callback,
             _takes_info(sub.callback))
            for sub in node.subscriptions]
        self.timers = [(tmr, tmr.handle, tmr.callback) for tmr in node.timers]
        self.waitables = list(node.waitables)
        self._stack = ExitStack()
        self.sigint_gc = SignalHandlerGuardCondition(context=self.context)
        try:
            enter = self._stack.enter_context
            for _, handle, *_ in self.subscriptions:
                enter(handle)
            for _, handle, _ in self.timers:
                enter(handle)
            enter(self.sigint_gc.handle)
            enter(self.context.handle)
            self.wait_set = _rclpy.WaitSet(
                len(self.subscriptions), 1, len(self.timers), 0, 0, 0,
                self.context.handle)
            events = sum(w.get_num_entities().num_events
                         for w in self.waitables)
            self._events_wait_set = (_rclpy.WaitSet(
                0, 0, 0, 0, 0, events, self.context.handle)
                if self.waitables else None)
        except BaseException:
            self.close()
            raise
        self._sub_handles = [entry[1] for entry in self.subscriptions]
        self._timer_handles = [entry[1] for entry in self.timers]
        self._sigint_handle = self.sigint_gc.handle

    def __enter__(self) -> 'LoopSpinner':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()
        try:
            self.sigint_gc.destroy()
        except Exception:   # already destroyed, or the context is gone
            pass

    def spin_once(self, timeout_ns: int) -> bool:
        """Wait up to ``timeout_ns`` (-1: forever) for a message or a timer,
        take every message that came and call the callbacks. Returns whether
        anything ran. Raises ExternalShutdownException once the context is
        shut down (Ctrl-C raises KeyboardInterrupt as usual)."""
        ws = self.wait_set
        ws.clear_entities()
        for handle in self._sub_handles:
            ws.add_subscription(handle)
        for handle in self._timer_handles:
            ws.add_timer(handle)
        ws.add_guard_condition(self._sigint_handle)
        ws.wait(timeout_ns)
        if not self.context.ok():
            raise ExternalShutdownException()
        ran = False
        if self.timers:
            ready = ws.get_ready_entities('timer')
            if ready:
                for _, handle, callback in self.timers:
                    # is_timer_ready: rcl may report a cancelled timer
                    if handle.pointer in ready and handle.is_timer_ready():
                        handle.call_timer()
                        callback()
                        ran = True
        ready = ws.get_ready_entities('subscription')
        if ready:
            for _, handle, msg_type, raw, callback, with_info in \
                    self.subscriptions:
                if handle.pointer not in ready:
                    continue
                while True:
                    taken = handle.take_message(msg_type, raw)
                    if taken is None:
                        break
                    ran = True
                    if with_info:
                        callback(*taken)
                    else:
                        callback(taken[0])
        return ran

    def poll_waitables(self) -> None:
        """Serve the node's waitables (QoS events) that are ready now."""
        ws = self._events_wait_set
        if ws is None:
            return
        ws.clear_entities()
        for waitable in self.waitables:
            with waitable:
                waitable.add_to_wait_set(ws)
        ws.wait(0)
        for waitable in self.waitables:
            if waitable.is_ready(ws):
                data = waitable.take_data()
                task = Task(waitable.execute, (data,))
                task()
                task.result()       # raise what the callback raised


def spin_loop_and_rest(loop: Node, rest: Node, *,
                       rest_period: float = 0.02) -> None:
    """Spin ``loop`` (its subscriptions and timers on a
    :class:`LoopSpinner`, waiting for them) and ``rest`` (an executor,
    polled every ``rest_period`` s for one ready callback; the loop node's
    QoS events are served then too) until the context shuts down. Raises
    what the executors raise (KeyboardInterrupt,
    ExternalShutdownException)."""
    context = rest.context
    other = SingleThreadedExecutor(context=context)
    other.add_node(rest)
    rest_ns = int(rest_period * 1e9)
    next_rest = 0
    try:
        with LoopSpinner(loop) as hot:
            while True:         # hot.spin_once raises once shut down
                now = time.monotonic_ns()
                if now >= next_rest:
                    next_rest = now + rest_ns
                    other.spin_once(timeout_sec=0.0)
                    hot.poll_waitables()
                    timeout = rest_ns
                else:
                    timeout = next_rest - now
                hot.spin_once(timeout)
    finally:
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
    except _rclpy.RCLError:
        if rclpy.ok():
            raise


def guard(callback, on_fault):
    """``callback`` with any unexpected error handed to ``on_fault(name,
    exc)`` (the node's safe state and its report) instead of ending the
    node. A service callback's response (the second argument, with
    ``success`` and ``message``) is answered ``success = False`` and the
    error."""
    def guarded(*args):
        try:
            return callback(*args)
        except Exception as exc:            # noqa: BLE001 (the node's net)
            on_fault(callback.__name__, exc)
            if len(args) == 2 and hasattr(args[1], 'success') \
                    and hasattr(args[1], 'message'):
                args[1].success = False
                args[1].message = (f'internal error: {type(exc).__name__}: '
                                   f'{exc}')
                return args[1]
            return None
    guarded.__name__ = callback.__name__
    return guarded


def run_node(label: str, make_node, spin, args=None) -> None:
    """The main() of every tspfl node, in the Jazzy idiom: init, build the
    node, spin until Ctrl-C or shutdown, then destroy and shut down.

    A ValueError while building (a bad parameter) is printed with ``label``
    and exits with status 2. ``node.destroy_node()`` ends whatever the node
    started (its loop's node, helper processes, threads).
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
            node.destroy_node()
        rclpy.try_shutdown()
