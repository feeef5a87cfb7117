"""sensor_msgs/JointState as serialized CDR, for the closed loop's two topics.

rclpy turns every message it takes into Python objects (a JointState with
its Header and Time, a list of names, three ``array.array``) and every
message it publishes back into C structures; for a 5-joint state that is
about 20 us a message taken and 10 us one published on these machines,
more than the simulator's command check and a fair share of a control
cycle. The simulator and the controller exchange one JointState each way
per cycle, always with the same joint names and sizes, and need only the
stamp and the numbers (as numpy arrays). So they take them serialized
(rclpy's ``raw=True`` subscriptions) and publish bytes (``Publisher.publish``
of ``bytes``): the same messages on the wire, read and written here.

Encoding, as rmw_fastrtps writes it: CDR (XCDR1), little endian: the
4-byte encapsulation header 00 01 00 00, then the fields in order, each
primitive aligned to its size counted from the end of that header; a
string is a uint32 length (with the NUL), the bytes and the NUL; a sequence
a uint32 count and its elements (doubles aligned to 8 when there are any).
rclpy's serializer leaves padding bytes uninitialized and may append a few
bytes after the last field: the reader skips padding and accepts trailing
bytes. Both classes check themselves against rclpy's own serialization
(:meth:`JointStateWriter.check`, :meth:`JointStateReader.check`); the nodes
use plain messages when a check fails (another RMW, another encoding).
"""

from __future__ import annotations

import struct
from typing import Optional, Sequence, Tuple

import numpy as np

from tspfl_ros.stamps import ns_of

_HEADER = b'\x00\x01\x00\x00'          # CDR_LE, no options
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


def _pad(offset: int, size: int) -> int:
    """offset (from the start of the buffer) aligned to ``size`` counted
    from the end of the encapsulation header."""
    return offset + (-(offset - 4) % size)


def encode_strings(names: Sequence[str]) -> bytes:
    """The CDR of a string sequence placed at an offset = 0 mod 4 (as every
    sequence count is): count, then each string aligned to 4."""
    out = bytearray(_U32.pack(len(names)))
    for name in names:
        data = name.encode() + b'\x00'
        out += b'\x00' * (-len(out) % 4) + _U32.pack(len(data)) + data
    return bytes(out)


class JointStateWriter:
    """A serialized JointState with fixed joint names, frame and array sizes,
    refilled per message: write into the arrays ``position``, ``velocity``
    and ``effort`` (float64 views of the buffer), then :meth:`pack` a stamp.
    """

    def __init__(self, names: Sequence[str], position: int = 0,
                 velocity: int = 0, effort: int = 0, frame_id: str = ''):
        self.names = list(names)
        self.frame_id = frame_id
        self.sizes = (position, velocity, effort)
        frame = frame_id.encode() + b'\x00'
        buf = bytearray(_HEADER + b'\x00' * 8 + _U32.pack(len(frame)) + frame)
        buf += b'\x00' * (_pad(len(buf), 4) - len(buf))
        buf += encode_strings(self.names)
        offsets = []
        for count in self.sizes:
            buf += b'\x00' * (_pad(len(buf), 4) - len(buf)) + _U32.pack(count)
            if count:
                buf += b'\x00' * (_pad(len(buf), 8) - len(buf))
            offsets.append(len(buf))
            buf += b'\x00' * (8 * count)
        self.buffer = buf
        self.position, self.velocity, self.effort = (
            np.frombuffer(buf, dtype='<f8', count=count, offset=offset)
            for count, offset in zip(self.sizes, offsets))

    def pack(self, stamp_ns: int) -> bytes:
        """The message, stamped ``stamp_ns`` (ns), with the arrays' values."""
        _STAMP.pack_into(self.buffer, 4, *divmod(stamp_ns, 1_000_000_000))
        return bytes(self.buffer)

    def check(self) -> bool:
        """Whether rclpy reads what this writes (sample values)."""
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        arrays = (self.position, self.velocity, self.effort)
        saved = [a.copy() for a in arrays]
        try:
            for k, a in enumerate(arrays):
                a[:] = np.arange(a.size) * np.pi + k - 1e-300
            stamp = 1_234_567_890_123_456_789
            m = deserialize_message(self.pack(stamp), JointState)
            return (ns_of(m.header.stamp) == stamp and m.header.frame_id == self.frame_id
                    and list(m.name) == self.names
                    and all(np.array(got).tobytes() == a.tobytes()
                            for got, a in zip((m.position, m.velocity,
                                               m.effort), arrays)))
        except Exception:      # e.g. a deserializer that refuses the bytes
            return False
        finally:
            for a, s in zip(arrays, saved):
                a[:] = s


class JointStateReader:
    """Reads serialized JointStates that carry ``names`` (in that order)
    and arrays of the given sizes; anything else is left to rclpy.

    :meth:`read` returns (stamp ns, position, velocity, effort) as float64
    arrays (copies), or None when the bytes are not such a message (other
    names, order or sizes, another encoding, truncated): the caller then
    deserializes them with rclpy and takes its general path.
    """

    def __init__(self, names: Sequence[str], position: int = 0,
                 velocity: int = 0, effort: int = 0):
        self.names = list(names)
        self.encoded_names = [n.encode() for n in self.names]
        self.sizes = (position, velocity, effort)
        # the names as JointStateWriter writes them (zero padding): one
        # comparison instead of one per name for the tspfl nodes' messages
        self._names_block = encode_strings(self.names)

    def read(self, raw: bytes) -> Optional[Tuple[int, np.ndarray, np.ndarray,
                                                 np.ndarray]]:
        try:
            if raw[:4] != _HEADER:
                return None
            sec, nanosec = _STAMP.unpack_from(raw, 4)
            o = 16 + _U32.unpack_from(raw, 12)[0]       # after frame_id
            o += -o % 4
            block = self._names_block
            if raw[o:o + len(block)] == block:
                o += len(block)
            else:                   # other padding bytes, or other names
                (count,) = _U32.unpack_from(raw, o)
                o += 4
                if count != len(self.encoded_names):
                    return None
                for want in self.encoded_names:
                    o += -o % 4
                    (size,) = _U32.unpack_from(raw, o)
                    if size != len(want) + 1 or \
                            raw[o + 4:o + 3 + size] != want:
                        return None
                    o += 4 + size
            arrays = []
            for want in self.sizes:
                o += -o % 4
                (count,) = _U32.unpack_from(raw, o)
                o += 4
                if count != want:
                    return None
                if count:
                    o = _pad(o, 8)
                    if o + 8 * count > len(raw):
                        return None
                    arrays.append(np.frombuffer(raw, dtype='<f8', count=count,
                                                offset=o).astype(float))
                    o += 8 * count
                else:
                    arrays.append(np.empty(0))
        except (struct.error, ValueError):      # truncated
            return None
        return sec * 1_000_000_000 + nanosec, arrays[0], arrays[1], arrays[2]

    def check(self) -> bool:
        """Whether this reads what rclpy writes (sample values)."""
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = 1_234_567_890, 123_456_789
        m.header.frame_id = 'frame'
        m.name = self.names
        values = [np.arange(n) * np.pi + k - 1e-300
                  for k, n in enumerate(self.sizes)]
        m.position, m.velocity, m.effort = (v.tolist() for v in values)
        try:
            got = self.read(serialize_message(m))
        except Exception:
            return False
        return (got is not None and got[0] == 1_234_567_890_123_456_789
                and all(g.tobytes() == v.tobytes()
                        for g, v in zip(got[1:], values)))


class MalformedMessage(ValueError):
    """Bytes that are no serialized sensor_msgs/JointState; the text says
    what is wrong and where."""


#: encapsulation header -> (uint32, stamp, float64 dtype) of that byte order
_ENDIAN = {b'\x00\x00': (struct.Struct('>I'), struct.Struct('>iI'), '>f8'),
           b'\x00\x01': (_U32, _STAMP, '<f8')}           # CDR_BE, CDR_LE


def _count(raw, size, u32, o, what, item):
    """(count, offset after it) of a sequence or string of ``item``-byte
    elements at ``o`` (aligned to 4), refused when it cannot fit."""
    o += -(o - 4) % 4
    if o + 4 > size:
        raise MalformedMessage(f'{what}: ends at byte {o} of {size}')
    (k,) = u32.unpack_from(raw, o)
    o += 4
    if k * item > size - o:
        raise MalformedMessage(f'{what}: count {k} does not fit in the '
                               f'{size - o} bytes left')
    return k, o


def _string(raw, size, u32, o, what):
    k, o = _count(raw, size, u32, o, what, 1)
    if k == 0:
        raise MalformedMessage(f'{what}: length 0 (no terminating NUL)')
    end = o + k - 1
    if raw[end] != 0:
        raise MalformedMessage(f'{what}: not NUL-terminated')
    data = bytes(raw[o:end])
    if 0 in data:
        raise MalformedMessage(f'{what}: a NUL inside the string')
    try:
        return data.decode('utf-8'), end + 1
    except UnicodeDecodeError:
        raise MalformedMessage(f'{what}: not UTF-8') from None


def parse_joint_state(raw, max_bytes: int = 1 << 16):
    """Any serialized JointState, checked as it is read: returns (stamp ns,
    frame_id, names, position, velocity, effort) (the arrays float64), or
    raises :class:`MalformedMessage`.

    Untrusted bytes: nothing is allocated before its size is checked
    against what is left of the buffer (a string or sequence count beyond
    the end is refused, not attempted), and buffers longer than
    ``max_bytes`` are refused unread. Strings must be NUL-terminated UTF-8
    without a NUL inside; little- and big-endian CDR are read; bytes after
    the last field are accepted (rclpy may append some).
    """
    size = len(raw)
    if size > max_bytes:
        raise MalformedMessage(f'{size} bytes, more than the {max_bytes} '
                               f'allowed')
    if size < 12:
        raise MalformedMessage(f'{size} bytes: shorter than the CDR '
                               f'encapsulation header and the header stamp')
    codec = _ENDIAN.get(bytes(raw[:2]))
    if codec is None:
        raise MalformedMessage(f'encapsulation {bytes(raw[:2]).hex()}: not '
                               f'plain CDR (00 00 or 00 01)')
    u32, stamp, f8 = codec
    sec, nanosec = stamp.unpack_from(raw, 4)
    frame_id, o = _string(raw, size, u32, 12, 'header.frame_id')
    k, o = _count(raw, size, u32, o, 'name', 5)   # (a string: 5 bytes or more)
    names = []
    for i in range(k):
        name, o = _string(raw, size, u32, o, f'name[{i}]')
        names.append(name)
    arrays = []
    for what in ('position', 'velocity', 'effort'):
        k, o = _count(raw, size, u32, o, what, 8)
        if k:
            o += -(o - 4) % 8
            if o + 8 * k > size:
                raise MalformedMessage(f'{what}: {k} values do not fit in '
                                       f'the {size - o} bytes left')
            arrays.append(np.frombuffer(raw, dtype=f8, count=k,
                                        offset=o).astype(float))
            o += 8 * k
        else:
            arrays.append(np.empty(0))
    return (sec * 1_000_000_000 + nanosec, frame_id, names, *arrays)


#: the largest serialized JointState :func:`joint_state_problem` passes
MAX_JOINT_STATE_BYTES = 1 << 20


def joint_state_problem(raw: bytes,
                        limit: int = MAX_JOINT_STATE_BYTES) -> Optional[str]:
    """Why ``raw`` is not a serialized sensor_msgs/JointState (None if it is
    one), by :func:`parse_joint_state`: a truncated message or a count of
    4 G is refused without allocating it (rclpy's deserializer would try)."""
    try:
        parse_joint_state(raw, max_bytes=limit)
    except MalformedMessage as exc:
        return str(exc)
    return None
