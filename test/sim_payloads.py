"""Nasty /effort_command payloads: serialized bytes that are no
sensor_msgs/JointState (for test_sim_payloads.py and test_sim_faults.py).
Each entry: (label, bytes)."""

import struct

HEADER = b'\x00\x01\x00\x00'
BIG = 0xFFFFFFFF                # a 4 G count


def u32(x):
    return struct.pack('<I', x)


def good(stamp_ns=0, effort=(0.1, 0.1, 0.1, 0.1),
         names=('joint2', 'joint3', 'joint4', 'joint5')):
    """A well-formed command, as bytes (the writer's layout)."""
    from tspfl_ros.joint_state_cdr import JointStateWriter
    w = JointStateWriter(list(names), effort=len(effort))
    w.effort[:] = effort
    return w.pack(stamp_ns)


def nasty():
    stamp = struct.pack('<iI', 0, 0)
    frame = u32(1) + b'\x00' + b'\x00' * 3          # '' and padding
    names_one = u32(1) + u32(7) + b'joint2\x00' + b'\x00'
    ok = good()
    return [
        ('one byte', b'\x00'),
        ('header only', HEADER),
        ('header and half a stamp', HEADER + b'\x00\x00\x00'),
        ('header and stamp', HEADER + stamp),
        ('4 G frame_id length', HEADER + stamp + u32(BIG) + b'abc'),
        ('frame_id without NUL', HEADER + stamp + u32(4) + b'abcd' + u32(0)),
        ('frame_id of length 0', HEADER + stamp + u32(0) + u32(0) * 4),
        ('4 G names', HEADER + stamp + frame + u32(BIG)),
        ('4 G name length', HEADER + stamp + frame + u32(1) + u32(BIG)),
        ('name not UTF-8', HEADER + stamp + frame + u32(1) + u32(3)
         + b'\xff\xfe\x00' + b'\x00' + u32(0) * 3),
        ('4 G positions', HEADER + stamp + frame + names_one + u32(BIG)),
        ('4 G efforts', HEADER + stamp + frame + names_one + u32(0) * 2
         + u32(BIG) + b'\x00' * 16),
        ('efforts cut short', ok[:-5]),
        ('every field cut', ok[:len(ok) // 2]),
        ('big-endian header on little-endian data', b'\x00\x00' + ok[2:]),
        ('unknown encapsulation', b'\x00\x07' + ok[2:]),
        ('XCDR2 encapsulation', b'\x00\x07\x00\x00' + ok[4:]),
        ('oversized', HEADER + b'\x00' * 70_000),
        ('all ones', b'\xff' * 64),
    ]
