"""Read a rosbag2 MCAP bag, also one cut off mid-write (no rclpy).

:func:`read_bag` takes a bag directory (``metadata.yaml`` + the ``.mcap``
files it lists, or the directory's ``.mcap`` files when it has no
metadata.yaml) or a bare ``.mcap`` file. Messages are decoded with the
schemas stored in the bag itself (``mcap_ros2``'s dynamic ``ros2msg``
decoder), so any rosbag2 bag reads, not only ours, and no tspfl_msgs
import is needed.

Each file is read record by record from the start (``mcap.StreamReader``):
that works for a finished file and for one whose end is missing (a killed
writer that did not close it); reading stops at the first incomplete or
broken record, with a warning. For a finished file the MCAP summary
(Statistics) is checked against what was read. Problems a user should know
about are collected in :attr:`Bag.warnings`, never raised: only a path that
is not a bag at all raises :class:`BagReadError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Tuple

import yaml

MAGIC = b'\x89MCAP0\r\n'


class BagReadError(ValueError):
    """The path is not a readable bag (the message says why)."""


@dataclass
class TopicData:
    name: str
    type: str
    count: int = 0                       # messages read
    first_log_ns: Optional[int] = None
    last_log_ns: Optional[int] = None
    # decoded messages (only for the topics asked for): (log_ns, message)
    messages: List[Tuple[int, object]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        if self.count < 2:
            return 0.0
        return (self.last_log_ns - self.first_log_ns) * 1e-9

    @property
    def rate(self) -> float:
        """Messages per second of log (receive) time."""
        d = self.duration
        return (self.count - 1) / d if d > 0 else 0.0


@dataclass
class Bag:
    path: Path
    files: List[Path]
    topics: Dict[str, TopicData]
    metadata: Optional[dict]             # rosbag2_bagfile_information
    warnings: List[str] = field(default_factory=list)
    truncated: bool = False              # some file ended mid-record
    finished: Optional[bool] = None      # our recorder's mark; None: unknown
    summary_counts: Optional[Dict[str, int]] = None   # MCAP Statistics

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> Optional[int]:
        v = [t.first_log_ns for t in self.topics.values() if t.count]
        return min(v) if v else None

    @property
    def end_ns(self) -> Optional[int]:
        v = [t.last_log_ns for t in self.topics.values() if t.count]
        return max(v) if v else None

    @property
    def duration(self) -> float:
        if self.start_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def of_type(self, type_name: str) -> List[TopicData]:
        return [t for t in self.topics.values() if t.type == type_name]


def _bag_files(path: Path):
    """(files, metadata or None, bag path)."""
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_file():
        if path.name == 'metadata.yaml':
            return _bag_files(path.parent)
        with open(path, 'rb') as f:
            if f.read(8) != MAGIC:
                raise BagReadError(f'{path}: not an MCAP file (no MCAP magic)')
        return [path], None
    meta_path = path / 'metadata.yaml'
    metadata = None
    if meta_path.is_file():
        try:
            doc = yaml.safe_load(meta_path.read_text())
            metadata = doc['rosbag2_bagfile_information']
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagReadError(f'{meta_path}: not rosbag2 metadata '
                               f'({exc})') from None
        if metadata.get('storage_identifier') != 'mcap':
            raise BagReadError(
                f'{path}: storage {metadata.get("storage_identifier")!r}, '
                f'not mcap (only MCAP bags are read)')
        files = [path / p for p in metadata.get('relative_file_paths', [])]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagReadError(f'{path}: files listed in metadata.yaml are '
                               f'missing: {missing}')
        return files, metadata
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagReadError(f'{path}: neither metadata.yaml nor .mcap files')
    return files, None


def read_bag(path, decode: Optional[Iterable[str]] = None,
             decode_types: Iterable[str] = ()) -> Bag:
    """Read the bag at ``path``: every message is counted; the messages of
    the topics in ``decode`` and of the types in ``decode_types`` are
    decoded (``decode=None`` and no types: decode everything)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema, Statistics
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    files, metadata = _bag_files(path)
    bag = Bag(path=path, files=files, topics={}, metadata=metadata)
    want_topics = None if decode is None else set(decode)
    want_types = set(decode_types)
    decode_all = want_topics is None and not want_types
    factory = DecoderFactory()
    summary_counts: Dict[str, int] = {}
    have_summary = True
    for file in files:
        schemas: Dict[int, Schema] = {}
        channels: Dict[int, Tuple[TopicData, object]] = {}
        stats = None
        error = None
        try:
            with open(file, 'rb') as f:
                for record in StreamReader(f, record_size_limit=1 << 30
                                           ).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        if record.id in channels:
                            continue
                        schema = schemas.get(record.schema_id)
                        type_name = schema.name if schema else ''
                        topic = bag.topics.setdefault(
                            record.topic, TopicData(record.topic, type_name))
                        decoder = None
                        if decode_all or record.topic in (want_topics or ()) \
                                or type_name in want_types:
                            decoder = _decoder(factory, record, schema, bag)
                        channels[record.id] = (topic, decoder)
                    elif isinstance(record, Message):
                        entry = channels.get(record.channel_id)
                        if entry is None:
                            bag.warnings.append(
                                f'{file.name}: message on unknown channel '
                                f'{record.channel_id} skipped')
                            continue
                        topic, decoder = entry
                        _add(topic, record, decoder, bag)
                    elif isinstance(record, Statistics):
                        stats = record
        except (McapError, EOFError, ValueError, OSError, KeyError,
                IndexError) as exc:
            error = exc
        except Exception as exc:   # a corrupt chunk (e.g. zstd data error)
            error = exc
        if error is not None:
            bag.truncated = True
            bag.warnings.append(
                f'{file.name}: the file ends early or is damaged '
                f'({type(error).__name__}: {error or "end of data"}); '
                f'read up to there')
        if stats is None:
            have_summary = False
        else:
            for cid, n in stats.channel_message_counts.items():
                if cid in channels:
                    name = channels[cid][0].name
                    summary_counts[name] = summary_counts.get(name, 0) + n
    if have_summary:
        bag.summary_counts = summary_counts
    _check(bag)
    return bag


def _decoder(factory, channel, schema, bag):
    if schema is None or channel.message_encoding != 'cdr':
        bag.warnings.append(f'{channel.topic}: no schema or not cdr: '
                            f'counted, not decoded')
        return None
    try:
        return factory.decoder_for(channel.message_encoding, schema)
    except Exception as exc:   # a schema this decoder cannot parse
        bag.warnings.append(f'{channel.topic} ({schema.name}): schema not '
                            f'decodable ({exc}): counted only')
        return None


def _add(topic: TopicData, record, decoder, bag: Bag):
    t = record.log_time
    topic.count += 1
    if topic.first_log_ns is None or t < topic.first_log_ns:
        topic.first_log_ns = t
    if topic.last_log_ns is None or t > topic.last_log_ns:
        topic.last_log_ns = t
    if decoder is not None:
        try:
            topic.messages.append((t, decoder(record.data)))
        except Exception as exc:  # one bad message must not end the review
            if not getattr(topic, '_warned', False):
                bag.warnings.append(f'{topic.name}: a message failed to '
                                    f'decode ({exc}); skipped')
                topic._warned = True


def _check(bag: Bag):
    meta = bag.metadata
    if meta is not None:
        custom = meta.get('custom_data') or {}
        state = custom.get('tspfl.recorder') if isinstance(custom, dict) \
            else None
        if state is not None:
            bag.finished = state == 'finished'
            if state == 'recording':
                bag.warnings.append(
                    'the recorder did not finish this bag (it was killed or '
                    'is still running): reviewed up to its last checkpoint, '
                    f'{_fmt_end(bag)}; up to flush_period (1 s) before the '
                    f'end of the run can be missing')
            elif state == 'failed':
                bag.warnings.append('the recorder stopped on a write error '
                                    '(disk full?): the bag ends there')
        listed = {t['topic_metadata']['name']: t['message_count']
                  for t in meta.get('topics_with_message_count', [])}
        read = {t.name: t.count for t in bag.topics.values()}
        diff = {k: (listed.get(k, 0), read.get(k, 0))
                for k in set(listed) | set(read)
                if listed.get(k, 0) != read.get(k, 0)}
        if diff:
            bag.warnings.append(
                'metadata.yaml counts differ from the messages in the MCAP '
                '(topic: listed, read): ' + ', '.join(
                    f'{k}: {a}, {b}' for k, (a, b) in sorted(diff.items())))
    if bag.summary_counts is not None:
        read = {t.name: t.count for t in bag.topics.values()}
        if {k: v for k, v in bag.summary_counts.items() if v} != \
                {k: v for k, v in read.items() if v}:
            bag.warnings.append('the MCAP summary counts differ from the '
                                'messages read')
    elif not bag.truncated:
        bag.warnings.append('an MCAP file has no summary (Statistics)')


def _fmt_end(bag: Bag) -> str:
    if bag.end_ns is None:
        return 'no messages'
    return f'{bag.message_count} messages over {bag.duration:.2f} s'
