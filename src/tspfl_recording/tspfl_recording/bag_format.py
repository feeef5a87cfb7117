"""What a rosbag2 (Jazzy) MCAP bag holds, as plain data (no rclpy).

Everything here follows docs/design.md, "The bag format" (its numbered
points in brackets):

- :func:`message_definition`: the ``ros2msg`` schema text of a type, the
  root ``.msg`` file verbatim, then every nested type once, depth-first,
  dependencies visited sorted by name, each after a line of 80 ``=`` and
  ``MSG: pkg/Type`` [3]. The ``.msg`` files are read from
  ``<prefix>/share/<pkg>/msg/<Type>.msg``, found through ament_index_python.
- :func:`type_hash`: the REP-2011 ``RIHS01_`` hash from
  ``<prefix>/share/<pkg>/msg/<Type>.json`` [6].
- :func:`qos_dict`, :func:`qos_yaml`: ``offered_qos_profiles`` with all
  nine keys and the Jazzy (version 9) string values [4].
- :func:`bag_metadata`: the ``rosbag2_bagfile_information`` mapping of
  ``metadata.yaml`` version 9 (also the ``serialized_metadata`` of the
  optional ``rosbag2`` MCAP metadata record) [5].
- :func:`stamp_offset`: whether a type starts with a stamp
  (``std_msgs/Header`` or ``builtin_interfaces/Time``), so the recorder can
  read it from the CDR bytes without deserializing.
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence

import yaml

#: field types that are not messages (rosidl primitives, [3])
PRIMITIVES = frozenset(
    'bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 '
    'int64 uint64 string wstring'.split())

SEPARATOR = '=' * 80
INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807     # RMW_DURATION_INFINITE
INFINITE_NS = INFINITE_SEC * 1_000_000_000 + INFINITE_NSEC
EMPTY_BAG_START = 9223372036854775807                   # starting_time of an empty bag
METADATA_VERSION = 9                                    # Jazzy


class DefinitionError(LookupError):
    """A message type (or one it nests) has no .msg file to read."""


def split_type(type_name: str):
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise DefinitionError(f'{type_name!r}: not a message type name '
                          f'(expected pkg/msg/Type)')


def full_type(type_name: str) -> str:
    pkg, name = split_type(type_name)
    return f'{pkg}/msg/{name}'


def _share_dirs(pkg: str) -> List[Path]:
    from ament_index_python.packages import (PackageNotFoundError,
                                             get_package_share_directory)
    try:
        return [Path(get_package_share_directory(pkg))]
    except PackageNotFoundError:
        raise DefinitionError(
            f'package {pkg!r} not found in the ament index (is '
            f'AMENT_PREFIX_PATH set? source .venv/bin/activate)') from None


def msg_file(type_name: str, suffix: str = '.msg') -> Path:
    pkg, name = split_type(type_name)
    for share in _share_dirs(pkg):
        path = share / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    raise DefinitionError(f'{pkg}/msg/{name}: no {name}{suffix} in '
                          f'{_share_dirs(pkg)[0] / "msg"}')


_BOUND = re.compile(r'(<=\d+)?(\[[^\]]*\])?$')


def _field_type_names(text: str):
    """The type of each field of one .msg text, in order, as written;
    comments, blank lines and constants left out."""
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        ftype, rest = parts
        if '=' in rest.split(None, 1)[0] or re.match(r'^[A-Za-z0-9_]+\s*=',
                                                       rest):
            continue                                 # a constant
        yield ftype


def _field_types(text: str, pkg: str) -> List[str]:
    """The message types ('pkg/Type', as rosbag2 names them) of the fields
    of one .msg text; constants and primitives left out."""
    out = []
    for ftype in _field_type_names(text):
        base = _BOUND.sub('', ftype)
        base = re.sub(r'<=\d+$', '', base)           # bounded string
        if base in PRIMITIVES:
            continue
        if '/' in base:
            dpkg, dname = split_type(base)
            out.append(f'{dpkg}/{dname}')
        else:
            out.append(f'{pkg}/{base}')
    return out


def message_definition(type_name: str) -> str:
    """The full ros2msg schema text of ``type_name`` ([3]): the root .msg
    verbatim, then each nested type once (first occurrence wins),
    depth-first, dependencies in sorted order."""
    pkg, name = split_type(type_name)
    root = msg_file(type_name).read_text()
    seen = {f'{pkg}/{name}'}
    parts = [root]

    def visit(text: str, text_pkg: str):
        for dep in sorted(set(_field_types(text, text_pkg))):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = msg_file(dep).read_text()
            parts.append(f'\n{SEPARATOR}\nMSG: {dep}\n{dep_text}')
            visit(dep_text, split_type(dep)[0])

    visit(root, pkg)
    return ''.join(parts)


def type_hash(type_name: str) -> str:
    """'RIHS01_<64 hex>' of ``type_name`` from its .json, or '' when there
    is no .json or no entry for it ([6])."""
    try:
        path = msg_file(type_name, '.json')
    except DefinitionError:
        return ''
    try:
        entries = json.loads(path.read_text()).get('type_hashes', [])
    except (OSError, ValueError):
        return ''
    want = full_type(type_name)
    for entry in entries:
        if entry.get('type_name') == want:
            return str(entry.get('hash_string', ''))
    return ''


def stamp_offset(definition: str) -> Optional[int]:
    """Byte offset of a leading (sec int32, nanosec uint32) stamp in the CDR
    data of a message with this schema text, or None.

    A message whose first field is ``std_msgs/Header`` (stamp first) or
    ``builtin_interfaces/Time`` carries its stamp right after the 4-byte
    encapsulation header: offset 4, 4-byte aligned.
    """
    root = definition.split(f'\n{SEPARATOR}\n', 1)[0]
    first = next(_field_type_names(root), None)
    return 4 if first in ('std_msgs/Header', 'std_msgs/msg/Header', 'Header',
                          'builtin_interfaces/Time',
                          'builtin_interfaces/msg/Time') else None


_LE, _BE = struct.Struct('<iI'), struct.Struct('>iI')


def read_stamp(data: bytes, offset: int) -> Optional[int]:
    """The stamp at ``offset`` of CDR ``data`` in ns, or None if the data is
    too short or the stamp invalid. The byte order comes from the
    encapsulation header (00 01: little endian, 00 00: big endian)."""
    if len(data) < offset + 8:
        return None
    sec, nsec = (_LE if data[1] & 1 else _BE).unpack_from(data, offset)
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


# -- QoS ([4]) -----------------------------------------------------------------

_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort',
                3: 'unknown', 4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile',
               3: 'unknown', 4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}


def _duration(ns: int) -> Dict[str, int]:
    if ns >= INFINITE_NS:
        return {'sec': INFINITE_SEC, 'nsec': INFINITE_NSEC}
    return {'sec': int(ns // 1_000_000_000), 'nsec': int(ns % 1_000_000_000)}


def _policy(value) -> int:
    return int(getattr(value, 'value', value))


def qos_dict(profile) -> dict:
    """An rclpy QoSProfile (e.g. a discovered publisher's) as one entry of
    ``offered_qos_profiles``: all nine keys, Jazzy string values."""
    return {
        'history': _HISTORY.get(_policy(profile.history), 'unknown'),
        'depth': int(profile.depth),
        'reliability': _RELIABILITY.get(_policy(profile.reliability),
                                        'unknown'),
        'durability': _DURABILITY.get(_policy(profile.durability), 'unknown'),
        'deadline': _duration(profile.deadline.nanoseconds),
        'lifespan': _duration(profile.lifespan.nanoseconds),
        'liveliness': _LIVELINESS.get(_policy(profile.liveliness), 'unknown'),
        'liveliness_lease_duration': _duration(
            profile.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(
            profile.avoid_ros_namespace_conventions),
    }


class _Dumper(getattr(yaml, 'CSafeDumper', yaml.SafeDumper)):
    """Safe YAML (libyaml when present) without anchors and aliases."""

    def ignore_aliases(self, data):
        return True


def dump_yaml(data) -> str:
    """Block-style YAML, keys in insertion order, no aliases."""
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False,
                     sort_keys=False)


def qos_yaml(profiles: Sequence[dict]) -> str:
    """The channel-metadata form of ``offered_qos_profiles``: the list as a
    YAML block string ('[]' when empty)."""
    if not profiles:
        return '[]'
    return dump_yaml(list(profiles)).rstrip('\n')


# -- metadata.yaml ([5]) ---------------------------------------------------------

def bag_metadata(*, topics: Iterable[dict], files: Iterable[dict],
                 custom_data: Optional[Dict[str, str]] = None) -> dict:
    """The ``rosbag2_bagfile_information`` mapping (version 9).

    topics: dicts with name, type ('pkg/msg/Type'), qos (list of
    qos_dict), type_hash, count. files: dicts with path (bare file name),
    start_ns, end_ns (min and max log_time, None if no message), count.
    """
    topics, files = list(topics), list(files)
    starts = [f['start_ns'] for f in files if f['count']]
    ends = [f['end_ns'] for f in files if f['count']]
    start = min(starts) if starts else EMPTY_BAG_START
    duration = (max(ends) - start) if starts else 0

    def file_entry(f):
        return {'path': f['path'],
                'starting_time': {'nanoseconds_since_epoch':
                                  int(f['start_ns']) if f['count']
                                  else EMPTY_BAG_START},
                'duration': {'nanoseconds': int(f['end_ns'] - f['start_ns'])
                             if f['count'] else 0},
                'message_count': int(f['count'])}

    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration)},
        'starting_time': {'nanoseconds_since_epoch': int(start)},
        'message_count': int(sum(t['count'] for t in topics)),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t['name'],
                'type': t['type'],
                'serialization_format': 'cdr',
                'offered_qos_profiles': list(t['qos']),
                'type_description_hash': t['type_hash'],
            }, 'message_count': int(t['count'])} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': [file_entry(f) for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': 'jazzy',
    }


def metadata_yaml(info: dict, info_yaml: Optional[str] = None) -> str:
    """metadata.yaml text: the mapping under ``rosbag2_bagfile_information``
    (``info_yaml``: ``dump_yaml(info)`` if already at hand)."""
    if info_yaml is None:
        info_yaml = dump_yaml(info)
    return 'rosbag2_bagfile_information:\n' + ''.join(
        '  ' + line + '\n' for line in info_yaml.splitlines())
