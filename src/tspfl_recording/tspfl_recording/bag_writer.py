"""Write a rosbag2-compatible MCAP bag directory, crash-safe (no rclpy).

    <dir>/metadata.yaml           rosbag2 metadata, version 9
    <dir>/<dir basename>_0.mcap   profile ros2, ros2msg schemas, cdr channels

The MCAP is written by ``mcap.writer.Writer`` (chunked, zstd, message
indexes, statistics, summary with offsets) into a :class:`_CheckpointFile`,
which keeps what the writer produced in memory until a *checkpoint*.

Checkpoints (every ``flush_period`` s of wall time while messages arrive,
and at :meth:`BagWriter.close`): the chunk in progress is closed, and the new
chunk, its message indexes and a complete end of file (a ``rosbag2``
metadata record, DataEnd, the summary section with schemas, channels,
Statistics and chunk indexes, summary offsets, Footer, magic) are written
with one ``pwrite`` at the end of the data section, over the previous end of
file. Then ``metadata.yaml`` is replaced (written to a temporary file and
renamed) with one that describes exactly the checkpointed messages. So
between checkpoints the files on disk are always a finished bag: a recorder
killed with SIGKILL leaves a bag that rosbags, rosbag2 and Foxglove open,
holding everything up to its last checkpoint. What is lost is what arrived
after it: at most ``flush_period`` s (plus the time a checkpoint takes).
The one unsafe moment is the ``pwrite`` itself (well under a millisecond per
checkpoint): a kill that lands inside it can leave a torn end of file; the
chunks before it are intact and the review command still reads them (it
falls back to reading the records in order).

A write error (disk full, file size limit, I/O error) raises
:class:`BagWriteError`; the writer then puts back the last good end of file
(its blocks are already allocated, so this needs no new space) and refuses
further writes: the bag stays a finished bag up to its last checkpoint.

``metadata.yaml``'s ``custom_data`` says ``tspfl.recorder: recording`` until
the bag is closed, then ``finished`` (and after a write error ``failed``), so
a reader can tell a bag cut off by a kill.
"""

from __future__ import annotations

import copy
import errno
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from mcap.writer import CompressionType, Writer

from tspfl_recording import bag_format as bf

LIBRARY = 'tspfl_bringup recorder (mcap-python writer)'


class BagWriteError(OSError):
    """The bag cannot be written (the message says where and why)."""

    def __str__(self):
        return self.strerror or super().__str__()


class _OffsetBuffer:
    """Collects bytes as if they were written at ``base`` onwards."""

    def __init__(self, base: int):
        self.base = base
        self.buf = bytearray()

    def write(self, b):
        self.buf += b
        return len(b)

    def tell(self):
        return self.base + len(self.buf)

    def flush(self):
        pass


class _CheckpointFile:
    """The stream the mcap Writer writes to (write, tell, flush: not an
    io.RawIOBase, which the Writer would wrap in a BufferedWriter); bytes
    reach the file only at :meth:`checkpoint` (see the module docstring)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0                 # file offset of the end of the data
        self.pending = bytearray()   # written by the Writer, not yet on disk
        self.tail = b''              # the end of file on disk after pos

    def write(self, b):
        self.pending += b
        return len(b)

    def tell(self):
        return self.pos + len(self.pending)

    def flush(self):
        pass                         # the disk is written at checkpoints only

    def _pwrite_all(self, data, offset: int):
        view = memoryview(data)
        while view:
            n = os.pwrite(self.fd, view, offset)
            if n <= 0:
                raise OSError(errno.EIO, 'short write')
            view, offset = view[n:], offset + n

    def checkpoint(self, tail: bytes) -> None:
        """Write the pending data and the end of file ``tail`` after it."""
        old_end = self.pos + len(self.tail)
        data = bytes(self.pending) + tail
        try:
            self._pwrite_all(data, self.pos)
            new_end = self.pos + len(data)
            if new_end < old_end:
                os.ftruncate(self.fd, new_end)
        except OSError:
            self.restore()
            raise
        self.pos += len(self.pending)
        self.pending.clear()
        self.tail = tail

    def restore(self) -> None:
        """After a failed write: put back the last good end of file."""
        try:
            os.ftruncate(self.fd, self.pos + len(self.tail))
            self._pwrite_all(self.tail, self.pos)
        except OSError:
            pass

    def close(self):
        if self.fd >= 0:
            try:
                os.close(self.fd)
            finally:
                self.fd = -1


@dataclass
class Topic:
    """One channel of the bag."""
    name: str
    type: str                        # pkg/msg/Type
    qos: List[dict]                  # offered_qos_profiles entries
    type_hash: str
    channel_id: int
    stamp_offset: Optional[int]
    count: int = 0                   # messages written (checkpointed or not)
    saved: int = 0                   # messages on disk at the last checkpoint
    last_log_ns: int = 0
    first_stamp_ns: Optional[int] = None
    last_stamp_ns: Optional[int] = None


@dataclass
class _Span:
    count: int = 0
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None

    def add(self, t: int):
        self.count += 1
        self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
        self.end_ns = t if self.end_ns is None else max(self.end_ns, t)


@dataclass
class CheckpointStats:
    checkpoints: int = 0
    last_wall: float = 0.0
    max_seconds: float = 0.0        # longest checkpoint (wall s)
    bytes_on_disk: int = 0
    extra: Dict[str, str] = field(default_factory=dict)


class BagWriter:
    """A bag directory being recorded.

    ``BagWriter(path)`` creates ``path`` (it must not exist, like rosbag2)
    and its MCAP; :meth:`add_topic`, :meth:`write`, :meth:`checkpoint`
    (when :meth:`checkpoint_due`), :meth:`close`. Errors creating the bag
    or writing it raise :class:`BagWriteError`.
    """

    def __init__(self, path, *, chunk_size: int = 1024 * 1024,
                 compression: str = 'zstd', flush_period: float = 1.0):
        self.path = Path(path)
        if compression not in ('zstd', 'lz4', 'none'):
            raise ValueError(f"compression: 'zstd', 'lz4' or 'none', got "
                             f"{compression!r}")
        if not (flush_period > 0):
            raise ValueError(f'flush_period: must be > 0 s, got {flush_period}')
        self.flush_period = float(flush_period)
        if self.path.exists():
            raise BagWriteError(
                errno.EEXIST, f'bag directory {self.path} exists already '
                f'(choose a new name; rosbag2 refuses an existing one too)')
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagWriteError(exc.errno, f'cannot create bag directory '
                                f'{self.path}: {exc.strerror}') from None
        self.file_name = f'{self.path.name}_0.mcap'
        try:
            self._file = _CheckpointFile(self.path / self.file_name)
        except OSError as exc:
            raise BagWriteError(exc.errno, f'cannot create '
                                f'{self.path / self.file_name}: '
                                f'{exc.strerror}') from None
        self._writer = Writer(
            self._file, chunk_size=chunk_size,
            compression={'zstd': CompressionType.ZSTD,
                         'lz4': CompressionType.LZ4,
                         'none': CompressionType.NONE}[compression])
        self._writer.start(profile='ros2', library=LIBRARY)
        self.topics: Dict[str, Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._span = _Span()            # all messages written
        self._saved_span = _Span()      # the checkpointed ones
        self.state = 'recording'
        self.error: Optional[str] = None
        self.stats = CheckpointStats()
        self._saved_names = set()      # topics in the last checkpoint
        self._last_checkpoint = time.monotonic()
        self.checkpoint(force=True)     # a valid, empty bag from the start

    # -- topics and messages ---------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos: List[dict]) -> Topic:
        """Register a channel (its schema once per type). Raises
        bag_format.DefinitionError if the type's definition is incomplete."""
        self._check_open()
        type_name = bf.full_type(type_name)
        if name in self.topics:
            raise ValueError(f'{name}: already a topic of the bag')
        definition = bf.message_definition(type_name)
        thash = bf.type_hash(type_name)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg',
                data=definition.encode())
        qos = [dict(q) for q in qos]
        channel_id = self._writer.register_channel(
            topic=name, message_encoding='cdr',
            schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': bf.qos_yaml(qos),
                      'topic_type_hash': thash})
        topic = Topic(name, type_name, qos, thash, channel_id,
                      bf.stamp_offset(definition))
        self.topics[name] = topic
        return topic

    def write(self, topic: Topic, data: bytes, log_ns: int) -> None:
        """One serialized message; log_ns = receive time (ns since epoch).
        publish_time is the message's stamp when its type starts with one,
        else log_ns. log_time is kept non-decreasing per channel."""
        self._check_open()
        if log_ns < topic.last_log_ns:
            log_ns = topic.last_log_ns
        topic.last_log_ns = log_ns
        publish_ns = log_ns
        if topic.stamp_offset is not None:
            stamp = bf.read_stamp(data, topic.stamp_offset)
            if stamp is not None:
                publish_ns = stamp
                if topic.first_stamp_ns is None:
                    topic.first_stamp_ns = stamp
                topic.last_stamp_ns = stamp
        self._writer.add_message(channel_id=topic.channel_id, log_time=log_ns,
                                 data=data, publish_time=publish_ns,
                                 sequence=0)
        topic.count += 1
        self._span.add(log_ns)

    # -- checkpoints -------------------------------------------------------------
    def checkpoint_due(self) -> bool:
        return (self.state == 'recording'
                and time.monotonic() - self._last_checkpoint
                >= self.flush_period
                and self._has_unsaved())

    def _has_unsaved(self) -> bool:
        """Messages or topics added since the last checkpoint."""
        return (self._span.count != self._saved_span.count
                or len(self.topics) != len(self._saved_names))

    def _info(self, span: _Span, counts: Dict[str, int], state: str) -> dict:
        return bf.bag_metadata(
            topics=[{'name': t.name, 'type': t.type, 'qos': t.qos,
                     'type_hash': t.type_hash, 'count': counts[t.name]}
                    for t in self.topics.values() if t.name in counts],
            files=[{'path': self.file_name, 'start_ns': span.start_ns,
                    'end_ns': span.end_ns, 'count': span.count}],
            custom_data={'tspfl.recorder': state})

    def checkpoint(self, force: bool = False) -> None:
        """Make everything written so far durable as a finished bag (see the
        module docstring). Raises BagWriteError (and stops the bag)."""
        self._check_open()
        if not force and not self._has_unsaved():
            return
        t0 = time.monotonic()
        counts = {name: t.count for name, t in self.topics.items()}
        span = copy.copy(self._span)
        info = self._info(span, counts, 'recording')
        try:
            self._writer.flush()           # closes the chunk in progress
            # A complete end of file for what is written now: a copy of the
            # writer finishes into a buffer that starts where the data ends.
            shadow_stream = _OffsetBuffer(self._file.tell())
            # (the chunk indexes, one per chunk so far, are only read by
            # finish(): the copy gets a new list of the same records
            # instead of copies of them, so a checkpoint does not cost more
            # as the bag grows)
            indexes = self._writer._Writer__chunk_indices
            shadow = copy.deepcopy(self._writer, {
                id(self._file): shadow_stream,
                id(indexes): list(indexes)})
            info_yaml = bf.dump_yaml(info)
            shadow.add_metadata('rosbag2', {'serialized_metadata': info_yaml})
            shadow.finish()
            # the shadow's DataEnd etc. start after the pending data, which
            # _CheckpointFile writes first
            self._file.checkpoint(bytes(shadow_stream.buf))
            self._write_metadata(info, info_yaml)
        except OSError as exc:
            self._fail(exc)
        for t in self.topics.values():
            t.saved = counts[t.name]
        self._saved_names = set(counts)
        self._saved_span = span
        now = time.monotonic()
        self._last_checkpoint = now
        self.stats.checkpoints += 1
        self.stats.last_wall = time.time()
        self.stats.max_seconds = max(self.stats.max_seconds, now - t0)
        self.stats.bytes_on_disk = self._file.pos + len(self._file.tail)

    def _write_metadata(self, info: dict, info_yaml: str = None) -> None:
        tmp = self.path / '.metadata.yaml.tmp'
        with open(tmp, 'w') as f:
            f.write(bf.metadata_yaml(info, info_yaml))
        os.replace(tmp, self.path / 'metadata.yaml')

    def _fail(self, exc: OSError):
        reason = exc.strerror or str(exc)
        if exc.errno == errno.ENOSPC:
            reason = 'no space left on the device (disk full)'
        elif exc.errno == errno.EFBIG:
            reason = 'file too large (file size limit)'
        saved = self._saved_span.count
        self.error = (f'cannot write {self.path}: {reason}. Recording '
                      f'stopped; the bag keeps what its last checkpoint '
                      f'holds ({saved} message{"" if saved == 1 else "s"})')
        self.state = 'failed'
        try:
            # metadata.yaml of the last checkpoint stays; mark it. Only the
            # topics that checkpoint wrote: a topic added since has no
            # schema or channel in the file on disk
            self._write_metadata(self._info(
                self._saved_span, {t.name: t.saved
                                   for t in self.topics.values()
                                   if t.name in self._saved_names},
                'failed'))
        except OSError:
            pass
        self._file.close()
        raise BagWriteError(exc.errno, self.error) from None

    def _check_open(self):
        if self.state != 'recording':
            raise BagWriteError(errno.EBADF, self.error or
                                f'{self.path}: the bag is closed')

    # -- closing -----------------------------------------------------------------
    def close(self) -> None:
        """Finish the bag: summary, footer, then metadata.yaml
        (``tspfl.recorder: finished``). Safe to call twice."""
        if self.state != 'recording':
            return
        counts = {name: t.count for name, t in self.topics.items()}
        info = self._info(self._span, counts, 'finished')
        try:
            info_yaml = bf.dump_yaml(info)
            self._writer.add_metadata('rosbag2',
                                      {'serialized_metadata': info_yaml})
            self._writer.finish()          # DataEnd, summary, footer, magic
            self._file.checkpoint(b'')
            self._write_metadata(info, info_yaml)
        except OSError as exc:
            self._fail(exc)
        for t in self.topics.values():
            t.saved = t.count
        self._saved_span = copy.copy(self._span)
        self.state = 'finished'
        self.stats.bytes_on_disk = self._file.pos
        self._file.close()

    @property
    def message_count(self) -> int:
        return self._span.count

    @property
    def saved_count(self) -> int:
        return self._saved_span.count
