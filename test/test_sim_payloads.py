"""tspfl_ros.joint_state_cdr.parse_joint_state, the simulator's reader of
untrusted /effort_command bytes: every JointState rclpy writes is read as
rclpy reads it; anything else (cut, oversized, 4 G counts, bad strings,
another encoding, random bytes) raises MalformedMessage naming the
problem, never another exception and never a large allocation."""

import re
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from sim_payloads import good, nasty


def serialize(names, position=(), velocity=(), effort=(), stamp_ns=0,
              frame_id=''):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    m.header.frame_id = frame_id
    m.name = list(names)
    m.position, m.velocity, m.effort = (
        [float(x) for x in a] for a in (position, velocity, effort))
    return serialize_message(m)


@pytest.mark.parametrize('names, sizes, frame_id', [
    ([], (0, 0, 0), ''),
    (['joint2', 'joint3', 'joint4', 'joint5'], (0, 0, 4), ''),
    (['a', 'bb', 'ccc', 'dddd', 'é'], (5, 5, 5), 'base_link'),
    (['x'] * 3, (1, 0, 2), 'f'),
])
def test_reads_what_rclpy_writes(names, sizes, frame_id):
    from tspfl_ros.joint_state_cdr import parse_joint_state
    rng = np.random.default_rng(1)
    arrays = [rng.normal(size=k) for k in sizes]
    raw = serialize(names, *arrays, stamp_ns=1_234_567_890_123_456_789,
                    frame_id=frame_id)
    stamp, frame, got_names, *got = parse_joint_state(raw)
    assert stamp == 1_234_567_890_123_456_789 and frame == frame_id
    assert got_names == names
    for g, a in zip(got, arrays):
        assert g.tobytes() == a.tobytes()


def test_reads_big_endian_cdr():
    from tspfl_ros.joint_state_cdr import parse_joint_state
    raw = (b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 5) + struct.pack('>I', 1)
           + b'\x00\x00\x00\x00' + struct.pack('>I', 1) + struct.pack('>I', 2)
           + b'a\x00' + b'\x00\x00' + struct.pack('>III', 0, 0, 1)
           + struct.pack('>d', 1.5))
    assert parse_joint_state(raw)[:3] == (3_000_000_005, '', ['a'])
    assert parse_joint_state(raw)[5].tolist() == [1.5]


@pytest.mark.parametrize('label, raw', nasty(), ids=[n for n, _ in nasty()])
def test_nasty_payloads_are_refused_by_name(label, raw):
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    with pytest.raises(MalformedMessage) as exc:
        parse_joint_state(raw)
    assert str(exc.value)


def test_what_is_wrong_is_named():
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    payloads = dict(nasty())
    for label, words in [('4 G names', 'name: count 4294967295'),
                         ('4 G frame_id length', 'header.frame_id: count'),
                         ('4 G efforts', 'effort: count 4294967295'),
                         ('name not UTF-8', 'name[0]: not UTF-8'),
                         ('oversized', 'more than the 65536 allowed'),
                         ('unknown encapsulation', 'encapsulation 0007'),
                         ('header only', 'header stamp')]:
        with pytest.raises(MalformedMessage, match=re.escape(words)):
            parse_joint_state(payloads[label])


def test_every_cut_of_a_command_is_refused():
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    raw = good(4_000_000)
    assert parse_joint_state(raw)[5].tolist() == [0.1] * 4
    for cut in range(len(raw)):
        with pytest.raises(MalformedMessage):
            parse_joint_state(raw[:cut])


@seed(20261217)
@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=200))
def test_random_bytes_are_read_or_refused(raw):
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    try:
        got = parse_joint_state(raw)
    except MalformedMessage:
        return
    assert len(got) == 6


@seed(20261217)
@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 99), st.integers(0, 255)),
                min_size=1, max_size=6))
def test_corrupted_commands_are_read_as_rclpy_reads_them_or_refused(edits):
    """Bytes of a real command with some bytes changed: what the parser
    reads, rclpy reads the same; what it refuses is refused by name."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    raw = bytearray(serialize(['joint2', 'joint3'], effort=[0.5, -0.5],
                              frame_id='f'))
    for where, value in edits:
        raw[where % len(raw)] = value
    raw = bytes(raw)
    try:
        stamp, frame, names, pos, vel, eff = parse_joint_state(raw)
    except MalformedMessage:
        return
    m = deserialize_message(raw, JointState)
    assert (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.name) \
        == (stamp, names)
    assert np.array(m.effort).tobytes() == eff.tobytes()
