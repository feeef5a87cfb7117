"""The serialized JointState of the closed loop (tspfl_ros.joint_state_cdr):
what the simulator and the controller write, rclpy reads as the message it
should be; what rclpy writes, they read to the same bits; and everything
else (other names, order or sizes, another encoding, truncated bytes) is
left to rclpy's deserializer, where the nodes' full checks run. The nodes
themselves with and without serialized I/O: test_controller_node.py."""

import math
import struct

import numpy as np
import pytest

NAMES = ['joint1', 'joint2', 'joint3', 'joint4', 'joint5']
ACT = NAMES[1:]


def msg(names, position=(), velocity=(), effort=(), stamp_ns=0,
        frame_id=''):
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    m.header.frame_id = frame_id
    m.name = list(names)
    m.position, m.velocity, m.effort = (
        [float(x) for x in a] for a in (position, velocity, effort))
    return m


def serialize(m):
    from rclpy.serialization import serialize_message
    return serialize_message(m)


def tricky_values(rng, n):
    """Doubles whose bits must survive: signed zeros, extremes, NaN, inf."""
    special = [0.0, -0.0, 5e-324, -1.7976931348623157e308, math.inf,
               -math.inf, math.nan, math.pi]
    return np.array([special[i % len(special)] if rng.random() < 0.3
                     else rng.normal() * 10.0 ** rng.integers(-300, 300)
                     for i in range(n)])


@pytest.mark.parametrize('names, sizes', [
    (NAMES, (5, 5, 5)),          # the simulator's /joint_states
    (ACT, (0, 0, 4)),            # the controller's /effort_command
    (['a'], (1, 0, 0)), (['a', 'bc', 'def', 'ghij'], (2, 3, 1)),
    ([], (0, 0, 0))])
def test_writer_output_is_the_message_rclpy_reads(names, sizes):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from tspfl_ros.joint_state_cdr import JointStateWriter
    w = JointStateWriter(names, *sizes)
    assert w.check()
    rng = np.random.default_rng(5)
    for stamp in (0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234):
        values = [tricky_values(rng, k) for k in sizes]
        w.position[:], w.velocity[:], w.effort[:] = values
        m = deserialize_message(w.pack(stamp), JointState)
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp
        assert m.header.frame_id == '' and list(m.name) == names
        for got, want in zip((m.position, m.velocity, m.effort), values):
            assert np.array(got).tobytes() == want.tobytes()
    # the size of rclpy's own serialization of the same message, or less
    # (rclpy's may end in a few bytes of slack)
    assert len(w.pack(0)) <= len(serialize(msg(names, *(
        np.zeros(k) for k in sizes))))


@pytest.mark.parametrize('names, sizes, frame_id', [
    (NAMES, (5, 5, 5), ''), (NAMES, (5, 5, 5), 'base_link'),
    (ACT, (0, 0, 4), ''), (ACT, (0, 0, 4), 'x'), (['a'], (1, 0, 0), 'ab')])
def test_reader_reads_what_rclpy_writes_bit_for_bit(names, sizes, frame_id):
    from tspfl_ros.joint_state_cdr import JointStateReader
    r = JointStateReader(names, *sizes)
    assert r.check()
    rng = np.random.default_rng(6)
    for stamp in (0, 2_000_000, 1_000_000_000, 98_765_432_109_876):
        values = [tricky_values(rng, k) for k in sizes]
        got = r.read(serialize(msg(names, *values, stamp_ns=stamp,
                                   frame_id=frame_id)))
        assert got is not None and got[0] == stamp
        for g, want in zip(got[1:], values):
            assert g.dtype == np.float64 and g.flags.writeable
            assert g.tobytes() == want.tobytes()


def test_reader_leaves_every_other_message_to_rclpy():
    from tspfl_ros.joint_state_cdr import JointStateReader, JointStateWriter
    r = JointStateReader(ACT, effort=4)
    good = serialize(msg(ACT, effort=[0.1, 0.2, 0.3, 0.4], stamp_ns=4_000_000))
    assert r.read(good) is not None
    others = [
        msg(ACT[::-1], effort=[0.1] * 4),                   # another order
        msg(ACT[:3], effort=[0.1] * 3),                     # a joint missing
        msg(ACT + ['joint1'], effort=[0.1] * 4 + [0.0]),    # a joint more
        msg(['joint2', 'joint2', 'joint4', 'joint5'], effort=[0.1] * 4),
        msg(['joint2', 'joint3', 'joint4', 'joint6'], effort=[0.1] * 4),
        msg(['joint2', 'joint3', 'joint4', 'joint55'], effort=[0.1] * 4),
        msg(ACT, effort=[0.1] * 3),                         # wrong length
        msg(ACT, effort=[0.1] * 5),
        msg(ACT, position=[0.0] * 4, effort=[0.1] * 4),     # positions too
        msg(ACT, velocity=[0.0], effort=[0.1] * 4),
        msg([], effort=[]),
    ]
    for m in others:
        assert r.read(serialize(m)) is None, list(m.name)
    # another encoding (big endian: encapsulation 00 00), truncations,
    # garbage: never a misread, never an exception
    assert r.read(b'\x00\x00' + good[2:]) is None
    w = JointStateWriter(ACT, effort=4)
    w.effort[:] = 1.0
    exact = w.pack(4_000_000)               # no slack after the last field
    assert r.read(exact) is not None
    for cut in range(len(exact)):           # any cut inside the message
        assert r.read(exact[:cut]) is None, cut
    assert r.read(b'') is None
    assert r.read(good[:4] + struct.pack('<iII', 0, 0, 10**9)) is None


def test_padding_and_trailing_bytes_do_not_matter():
    """rclpy leaves its padding bytes as they were in memory and may append
    slack: the reader reads the fields, wherever the padding holds what."""
    from tspfl_ros.joint_state_cdr import JointStateReader, JointStateWriter
    w = JointStateWriter(ACT, effort=4)
    w.effort[:] = [0.5, -1.0, 1.5, -2.0]
    clean = w.pack(6_000_000)
    r = JointStateReader(ACT, effort=4)
    want = r.read(clean)
    # the padding: after the empty frame_id's NUL and after each 'jointN'
    # NUL (the efforts start at 84, 8-aligned counted from the header's end)
    dirty = bytearray(clean)
    pads = [17, 18, 19] + [24 + 12 * k + 11 for k in range(4)]
    for i in pads:
        assert dirty[i] == 0
        dirty[i] = 0xd1
    got = r.read(bytes(dirty) + b'\x9d\x7f\x00\x00\x30\x40\xbc\xd1')
    assert got is not None and got[0] == want[0] == 6_000_000
    assert got[3].tobytes() == want[3].tobytes()
