"""The recorder node: every tspfl topic into a rosbag2-compatible MCAP bag.

    tspfl_record [-o DIR] [--all] [TOPIC[:pkg/msg/Type] ...] [--ros-args ...]
    ros2 run tspfl_recording tspfl_record -o DIR        (full ROS 2 install)

Subscribes to the suite's topics (:data:`SUITE_TOPICS`) and to the topics
of the ``topics`` parameter, takes the messages serialized (``raw=True``:
the CDR bytes as they came over DDS, never deserialized), and writes them
with :class:`tspfl_recording.bag_writer.BagWriter` as ``DIR/metadata.yaml`` +
``DIR/<basename>_0.mcap`` (docs/design.md, "The bag format").

- log_time: the DDS receive time of the message (``received_timestamp`` of
  its message info, system clock, ns since the epoch), kept non-decreasing
  per topic; publish_time: the message's own stamp (read from the CDR bytes
  at offset 4) when its type starts with ``std_msgs/Header`` or
  ``builtin_interfaces/Time`` (/joint_states, /sim/true_joint_states,
  /effort_command, /clock, /plan, /controller_state, /sim/status,
  /task_target: sim time), else the
  receive time (/robot_description, /markers).
- QoS: each subscription is compatible with the suite's publishers
  (reliable; transient-local, so late-joining, for /plan and
  /robot_description) with a deep reader queue (``queue_depth``) so that a
  moment of CPU starvation does not drop messages; the QoS written to the
  bag is what the publishers offered (discovered when a topic's first
  message arrives).
- Matches: ``tspfl_record: matched <topic>: <n> publisher(s)`` on stdout
  when a topic has more matched publishers than the recorder last said
  (looked at every ``discovery_period``): from then on their messages are
  recorded (a volatile reader misses what was published before its side
  of the match).
- Drops: every message carries its publisher's sequence number; for a topic
  with one publisher the recorder counts the gaps (messages that publisher
  sent after the recorder matched it and the recorder never got) and
  reports them at the end, with the count recorded.
- Crash safety: a checkpoint at least every ``flush_period`` s (1.0) makes
  everything received so far a finished bag on disk; SIGINT and SIGTERM
  finish the bag (summary, metadata.yaml); after SIGKILL the bag holds
  everything up to its last checkpoint.
- Write errors (disk full, unwritable, file size limit): the node logs the
  error, stops recording (unsubscribes), keeps the bag as of its last
  checkpoint, stays up doing nothing until it is stopped, and exits 1. A
  bag that cannot be created at all: error message, exit 2.

Exit codes: 0 finished bag, 1 recording failed on the way, 2 no bag.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Dict, List, Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from tspfl_recording import bag_format as bf
from tspfl_recording.bag_writer import BagWriteError, BagWriter
from tspfl_recording.recorder_parameters import PARAMS
from tspfl_ros import qos
from tspfl_ros.parameters import declare
from tspfl_ros.spinning import spin_until_shutdown

#: topic -> (type, durability) of every topic of the suite
SUITE_TOPICS = {
    '/joint_states': ('sensor_msgs/msg/JointState', 'volatile'),
    # (the simulator sends it only when its robot is imperfect)
    '/sim/true_joint_states': ('sensor_msgs/msg/JointState', 'volatile'),
    '/clock': ('rosgraph_msgs/msg/Clock', 'volatile'),
    '/robot_description': ('std_msgs/msg/String', 'transient_local'),
    '/markers': ('visualization_msgs/msg/MarkerArray', 'volatile'),
    '/effort_command': ('sensor_msgs/msg/JointState', 'volatile'),
    '/plan': ('tspfl_msgs/msg/SwingUpPlan', 'transient_local'),
    '/controller_state': ('tspfl_msgs/msg/ControllerState', 'volatile'),
    '/task_target': ('geometry_msgs/msg/PointStamped', 'volatile'),
    '/sim/status': ('tspfl_msgs/msg/SimulatorStatus', 'volatile'),
}

_IGNORED = ('/rosout', '/parameter_events')

#: printed (with the topic) when a topic's first message is in the bag
FIRST_MESSAGE = 'tspfl_record: first message on'
#: printed (with the topic and the count) when more publishers of a topic
#: have matched the recorder's subscription than it last said: what they
#: publish from then on is recorded
MATCHED = 'tspfl_record: matched'


def default_output(suffix: str = '') -> Path:
    stamp = datetime.now().strftime('%Y-%m-%d_%H-%M-%S')
    return Path('bags') / (stamp + (f'_{suffix}' if suffix else ''))


def message_class(type_name: str):
    pkg, name = bf.split_type(type_name)
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise bf.DefinitionError(f'{pkg}/msg/{name}: no Python message '
                                 f'class') from None


def take_queued(sub, raw: bool, limit: int, stop=lambda: False):
    """Up to ``limit`` messages already queued on a subscription, taken
    without the executor (what ``rclpy.wait_for_message`` does), as
    (message, info); ``sub`` is a subscription or a callable returning the
    current one. Ends when the queue is empty or ``stop()`` is true (looked
    at before each take)."""
    for _ in range(limit):
        if stop():
            return
        s = sub() if callable(sub) else sub
        with s.handle:
            taken = s.handle.take_message(s.msg_type, raw)
        if taken is None:
            return
        yield taken


@dataclass
class _Sequence:
    """Publisher sequence numbers seen on a topic."""
    first: Optional[int] = None
    last: Optional[int] = None
    gaps: int = 0          # numbers skipped while one publisher was matched
    restarts: int = 0      # a number not above the last one: another
                           # publisher, or one restarted

    def add(self, seq, single_publisher: bool):
        if seq is None or seq <= 0:
            return
        if self.last is None:
            self.first = self.last = seq
            return
        if seq > self.last:
            if single_publisher:
                self.gaps += seq - self.last - 1
        else:
            self.restarts += 1
        self.last = seq


class _Channel:
    def __init__(self, name, type_name, sub):
        self.name, self.type = name, type_name
        self.sub = sub
        self.topic = None          # BagWriter.Topic, at the first message
        self.seq = _Sequence()
        self.received = 0
        self.publishers = 1        # matched publishers, looked up now and then
        self.said_matched = 0      # the count of the last MATCHED line
        self.type_checked = False  # a type mismatch was reported


class RecorderNode(Node):

    def __init__(self, *, cli_output: str = '', cli_topics=(),
                 cli_all: Optional[bool] = None, **kwargs):
        # Every entity of a node is re-added to the executor's wait set on
        # each wake-up, in Python: no parameter services, and no QoS event
        # handlers per subscription (below), keep that cost down at 1 kHz.
        kwargs.setdefault('start_parameter_services', False)
        super().__init__('recorder', **kwargs)
        self.params = p = declare(self, PARAMS)   # ValueError: main() says it
        output = cli_output or p['output']
        self.output = Path(output) if output else default_output()
        self.channels: Dict[str, _Channel] = {}
        self.wanted: Dict[str, Optional[str]] = {}   # name -> type or None
        for spec in list(p['topics']) + list(cli_topics):
            spec = spec.strip()
            if not spec:
                continue
            name, _, type_name = spec.partition(':')
            if not name.startswith('/'):
                name = '/' + name
            self.wanted[name] = type_name or None
        self.all_topics = p['all_topics'] if cli_all is None else cli_all
        self.failed: Optional[str] = None
        self.started_wall = time.time()
        # raises BagWriteError / ValueError: main() reports it
        self.bag = BagWriter(self.output, chunk_size=p['chunk_size'],
                             compression=p['compression'],
                             flush_period=p['flush_period'])
        if p['record_suite']:
            for name, (type_name, durability) in SUITE_TOPICS.items():
                self.wanted.setdefault(name, type_name)
                self._subscribe(name, self.wanted[name],
                                durability if self.wanted[name] == type_name
                                else None)
        for name, type_name in list(self.wanted.items()):
            if type_name and name not in self.channels:
                self._subscribe(name, type_name, None)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flush_timer = self.create_timer(
            max(0.05, p['flush_period'] / 4), self._on_flush_timer,
            clock=steady)
        self.discovery_timer = self.create_timer(
            p['discovery_period'], self._discover, clock=steady)
        self._discover()
        pending = sorted(n for n in self.wanted if n not in self.channels)
        self.get_logger().info(
            f'recording to {self.output} ({len(self.channels)} topics'
            + (f'; waiting for {", ".join(pending)}' if pending else '')
            + (', and any other topic that appears' if self.all_topics
               else '') + ')')
        print(f'tspfl_record: recording to {self.output}', flush=True)

    # -- subscriptions ------------------------------------------------------------
    def _qos(self, durability: str, reliable: bool = True) -> QoSProfile:
        """Compatible with the publishers: transient-local keeps the last
        10 (late joining), volatile a ``queue_depth`` deep reader queue."""
        if durability == 'transient_local':
            profile = qos.latched(10)
            if not reliable:
                profile.reliability = ReliabilityPolicy.BEST_EFFORT
            return profile
        depth = int(self.params['queue_depth'])
        return qos.reliable(depth) if reliable else qos.best_effort(depth)

    def _subscribe(self, name: str, type_name: str,
                   durability: Optional[str]) -> None:
        """Subscribe with ``durability`` (None: adapt to the publishers the
        graph shows, as rosbag2 does: transient-local if all of them are,
        best-effort if any is)."""
        try:
            type_name = bf.full_type(type_name)
            cls = message_class(type_name)
            bf.message_definition(type_name)     # complete, or refuse now
        except bf.DefinitionError as exc:
            self.get_logger().error(f'not recording {name}: {exc}')
            self.wanted.pop(name, None)
            return
        reliable = True
        if durability is None:
            infos = self.get_publishers_info_by_topic(name)
            durs = {int(i.qos_profile.durability) for i in infos}
            rels = {int(i.qos_profile.reliability) for i in infos}
            durability = ('transient_local' if infos and durs == {
                int(DurabilityPolicy.TRANSIENT_LOCAL)} else 'volatile')
            reliable = int(ReliabilityPolicy.BEST_EFFORT) not in rels
        channel = _Channel(name, type_name, None)
        channel.sub = self.create_subscription(
            cls, name, lambda data, info, c=channel: self._on_message(
                c, data, info),
            self._qos(durability, reliable), raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                use_default_callbacks=False))
        self.channels[name] = channel

    def _discover(self) -> None:
        if self.failed:
            return
        for channel in self.channels.values():
            channel.publishers = channel.sub.get_publisher_count()
            if channel.publishers > channel.said_matched:
                print(f'{MATCHED} {channel.name}: {channel.publishers} '
                      f'publisher(s)', flush=True)
            channel.said_matched = channel.publishers
        missing = [n for n, t in self.wanted.items()
                   if n not in self.channels]
        silent = [c for c in self.channels.values()
                  if c.received == 0 and not c.type_checked]
        if not missing and not self.all_topics and not silent:
            return
        # a topic subscribed with the suite's type whose publishers offer
        # another type matches none of them: say so, once
        for c in silent:
            types = {i.topic_type for i in
                     self.get_publishers_info_by_topic(c.name)}
            if types and c.type not in types:
                c.type_checked = True
                self.get_logger().warning(
                    f'not recording {c.name}: its publishers offer '
                    f'{sorted(types)}, the recorder subscribed {c.type}')
        if not missing and not self.all_topics:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self.channels or name in _IGNORED:
                continue
            if name in self.wanted or self.all_topics:
                if not self.get_publishers_info_by_topic(name):
                    continue          # only subscribers so far
                if len(types) != 1:
                    self.get_logger().warning(
                        f'not recording {name}: several types {types}')
                    self.wanted.pop(name, None)
                    continue
                want = self.wanted.get(name)
                if want and bf.full_type(want) != types[0]:
                    self.get_logger().warning(
                        f'{name}: publishers offer {types[0]}, not {want}')
                    continue
                self._subscribe(name, types[0], None)
                if name in self.channels:
                    self.get_logger().info(f'recording {name} '
                                           f'({types[0]})')

    # -- messages -------------------------------------------------------------------
    #: messages taken directly after one callback (see _on_message)
    DRAIN = 500

    def _on_message(self, channel: _Channel, data: bytes, info) -> None:
        """One message, then whatever else that subscription has queued.

        rclpy's executor costs a few hundred microseconds per callback on
        these machines (it rebuilds its wait set every time), too much at
        1 kHz on a loaded CPU. So one callback drains the subscription's
        queue with ``take_message`` (what ``rclpy.wait_for_message`` does),
        up to DRAIN messages: a backlog costs one executor round trip."""
        self._record(channel, data, info)
        self._drain(channel)

    def _drain(self, channel: _Channel) -> int:
        """Up to DRAIN queued messages of ``channel`` into the bag; how many."""
        taken = 0
        for data, info in take_queued(
                lambda: channel.sub, True, self.DRAIN,
                stop=lambda: channel.sub is None or bool(self.failed)):
            self._record(channel, data, info)
            taken += 1
        return taken

    def _record(self, channel: _Channel, data: bytes, info) -> None:
        if self.failed:
            return
        log_ns = info.get('received_timestamp') or time.time_ns()
        channel.received += 1
        channel.seq.add(info.get('publication_sequence_number'),
                        channel.publishers == 1)
        try:
            if channel.topic is None:
                channel.topic = self.bag.add_topic(
                    channel.name, channel.type, self._offered_qos(channel))
                # (a launcher waits for this line before it starts the run)
                print(f'{FIRST_MESSAGE} {channel.name}', flush=True)
            self.bag.write(channel.topic, data, log_ns)
            if self.bag.checkpoint_due():
                self._checkpoint()
        except BagWriteError as exc:
            self._stop_recording(str(exc))

    def _offered_qos(self, channel: _Channel) -> List[dict]:
        infos = self.get_publishers_info_by_topic(channel.name)
        if infos:
            return [bf.qos_dict(i.qos_profile) for i in infos]
        return [bf.qos_dict(channel.sub.qos_profile)]

    def _on_flush_timer(self) -> None:
        if self.failed:
            return
        # What a drain left queued (it stops at DRAIN) may never wake the
        # executor again once the publisher has gone quiet: the wait set
        # reports new data, not data still queued. Take it here too.
        for channel in list(self.channels.values()):
            while channel.sub is not None and \
                    self._drain(channel) == self.DRAIN:
                pass
        if self.bag.checkpoint_due():
            try:
                self._checkpoint()
            except BagWriteError as exc:
                self._stop_recording(str(exc))

    def _checkpoint(self) -> None:
        self.bag.checkpoint()
        if self.params['log_checkpoints']:
            self.get_logger().info(
                f'checkpoint {self.bag.stats.checkpoints}: '
                f'{self.bag.saved_count} messages on disk ('
                + ', '.join(f'{c.name} {c.topic.saved}'
                            for c in self.channels.values() if c.topic)
                + ')')

    def _stop_recording(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(f'RECORDING STOPPED: {reason}')
        for channel in self.channels.values():
            if channel.sub is not None:
                self.destroy_subscription(channel.sub)
                channel.sub = None
        self.flush_timer.cancel()
        self.discovery_timer.cancel()

    # -- the end ------------------------------------------------------------------------
    def finish(self) -> int:
        """Close the bag; print the per-topic report; the exit code."""
        if not self.failed:
            try:
                self.bag.close()
            except BagWriteError as exc:
                self.failed = str(exc)
        print(self.report(), flush=True)
        return 1 if self.failed else 0

    def report(self) -> str:
        lines = [f'tspfl_record: bag {self.output}: '
                 + ('FAILED: ' + self.failed if self.failed else
                    f'finished, {self.bag.saved_count} messages')]
        for c in sorted(self.channels.values(), key=lambda c: c.name):
            saved = c.topic.saved if c.topic else 0
            s = c.seq
            published = (f', publisher sequence {s.first}..{s.last}'
                         if s.first is not None else '')
            lines.append(
                f'  {c.name}: received {c.received}, in the bag {saved}'
                f'{published}, gaps {s.gaps}'
                + (f', {s.restarts} sequence restarts' if s.restarts else ''))
        lines.append(f'  checkpoints {self.bag.stats.checkpoints}, longest '
                     f'{1e3 * self.bag.stats.max_seconds:.1f} ms, '
                     f'{self.bag.stats.bytes_on_disk} bytes')
        return '\n'.join(lines)


def parse_cli(argv: List[str]):
    ap = argparse.ArgumentParser(
        prog='tspfl_record',
        description='Record the tspfl topics to a rosbag2 MCAP bag '
                    '(Ctrl-C finishes it). ROS parameters (output, topics, '
                    'flush_period, ...) also work after --ros-args.')
    ap.add_argument('-o', '--output', default='',
                    help='bag directory to create (default: '
                         'bags/<date-time>)')
    ap.add_argument('-a', '--all', action='store_true', default=None,
                    help='also record every other topic that appears')
    ap.add_argument('topics', nargs='*',
                    help='extra topics, NAME or NAME:pkg/msg/Type')
    return ap.parse_args(argv)


def main(argv=None) -> int:
    argv = sys.argv if argv is None else argv
    # Past a file size limit, write() should fail (EFBIG, handled like a
    # full disk) rather than SIGXFSZ killing the process with the bag open.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    args_ros = rclpy.utilities.remove_ros_args(argv)
    cli = parse_cli(args_ros[1:])
    rclpy.init(args=argv)
    node = None
    code = 2
    try:
        try:
            node = RecorderNode(cli_output=cli.output, cli_topics=cli.topics,
                                cli_all=cli.all)
        except (BagWriteError, ValueError) as exc:
            print(f'tspfl_record: ERROR: {exc}', file=sys.stderr, flush=True)
            return 2
        spin_until_shutdown(rclpy.spin, node)
        code = node.finish()
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
