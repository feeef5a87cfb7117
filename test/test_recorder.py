"""The bag format, the bag writer and the recorder node.

- Format: schema text (every nested definition), type hashes, QoS, stamps.
- Writer, in process: a bag reads completely with rosbags using only the
  bag's own schemas; counts agree between metadata.yaml, the MCAP summary
  and rosbags; a copy of the files taken between two checkpoints (what a
  SIGKILL leaves) is a finished bag; a cut-off file reads up to the cut.
- Recorder node, real processes over DDS: 1 kHz joint states from a helper,
  published vs recorded with no drop, SIGTERM finishes the bag; SIGKILL
  leaves a bag rosbags and the review command read, also when it comes at
  drawn moments, several times (each bag an unbroken run of the
  publisher's messages holding at least the last checkpoint); an
  unwritable output
  and a write error (file size limit) give a clear error, the node stops
  recording and stays up, the publisher is not disturbed.

The end-to-end bag of a real closed-loop run is in test_review.py.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import HELPERS, REPO, VENV

RECORD = VENV / 'lib' / 'tspfl_recording' / 'tspfl_record'
JS = 'sensor_msgs/msg/JointState'


# -- helpers shared with test_review.py ------------------------------------------

def read_with_rosbags(bag: Path):
    """Every message of ``bag`` decoded by rosbags with a typestore built only
    from the bag's own schemas: {topic: [(log_ns, msg)]}, {topic: type}."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    out, types = {}, {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            assert conn.msgdef.data, f'{conn.topic}: no schema in the bag'
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            types[conn.topic] = conn.msgtype
            out.setdefault(conn.topic, [])
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return out, types


def metadata_counts(bag: Path):
    import yaml
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return info, {t['topic_metadata']['name']: t['message_count']
                  for t in info['topics_with_message_count']}


def summary_counts(bag: Path):
    from mcap.reader import make_reader
    with open(bag / f'{bag.name}_0.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    names = {c.id: c.topic for c in summary.channels.values()}
    return summary, {names[k]: v for k, v in summary.statistics.channel_message_counts.items()}


def checkpoint_counts(text: str):
    """(checkpoint, /joint_states on disk) of every checkpoint line logged."""
    return [(int(a), int(b)) for a, b in re.findall(
        r'checkpoint (\d+): \d+ messages on disk \([^)]*?/joint_states (\d+)', text)]


def qos_reliable(durability='volatile'):
    inf = {'sec': 9223372036, 'nsec': 854775807}
    return [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
             'durability': durability, 'deadline': dict(inf), 'lifespan': dict(inf),
             'liveliness': 'automatic', 'liveliness_lease_duration': dict(inf),
             'avoid_ros_namespace_conventions': False}]


# -- format ----------------------------------------------------------------------

def test_schema_text_has_every_nested_definition():
    from tspfl_recording import bag_format as bf
    share = VENV / 'share'
    text = bf.message_definition(JS)
    sep = '\n' + '=' * 80 + '\n'
    parts = text.split(sep)
    assert parts[0] == (share / 'sensor_msgs/msg/JointState.msg').read_text()
    assert [p.split('\n', 1)[0] for p in parts[1:]] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert parts[1].split('\n', 1)[1] == (share / 'std_msgs/msg/Header.msg').read_text()
    multi = bf.message_definition('std_msgs/msg/Float64MultiArray').split(sep)
    assert [p.split('\n', 1)[0] for p in multi[1:]] == [
        'MSG: std_msgs/MultiArrayLayout', 'MSG: std_msgs/MultiArrayDimension']
    # ours: every nested type once, same-package names qualified
    plan = bf.message_definition('tspfl_msgs/msg/SwingUpPlan')
    names = re.findall(r'^MSG: (\S+)$', plan, re.M)
    assert len(names) == len(set(names))
    for must in ('std_msgs/Header', 'builtin_interfaces/Time', 'builtin_interfaces/Duration',
                 'trajectory_msgs/JointTrajectory', 'trajectory_msgs/JointTrajectoryPoint',
                 'tspfl_msgs/TaskSpaceTrajectory', 'tspfl_msgs/TaskSpacePoint',
                 'tspfl_msgs/PlannerStatistics', 'tspfl_msgs/PlanVerification'):
        assert must in names
    assert bf.message_definition('std_msgs/msg/Empty') == \
        (share / 'std_msgs/msg/Empty.msg').read_text()
    with pytest.raises(bf.DefinitionError, match='no_such_pkg'):
        bf.message_definition('no_such_pkg/msg/X')


def test_type_hashes_and_stamps():
    from tspfl_recording import bag_format as bf
    assert bf.type_hash(JS) == ('RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc'
                                '9179260e')
    assert bf.type_hash('std_msgs/msg/Float64MultiArray').startswith('RIHS01_1025ddc6')
    assert bf.type_hash('std_msgs/msg/Float64MultiArray').endswith('8c55397f')
    assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', bf.type_hash('tspfl_msgs/msg/ControllerState'))
    stamped = {JS: 4, 'rosgraph_msgs/msg/Clock': 4, 'tspfl_msgs/msg/ControllerState': 4,
               'tspfl_msgs/msg/SwingUpPlan': 4, 'std_msgs/msg/String': None,
               'visualization_msgs/msg/MarkerArray': None}
    for t, off in stamped.items():
        assert bf.stamp_offset(bf.message_definition(t)) == off, t
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345_678_901
    m.header.frame_id = 'x'
    assert bf.read_stamp(serialize_message(m), 4) == 12_345_678_901
    assert bf.read_stamp(b'\x00\x01\x00\x00', 4) is None


def test_qos_yaml_round_trip():
    import yaml
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from tspfl_recording import bag_format as bf
    q = bf.qos_dict(QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert list(q) == ['history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                       'liveliness', 'liveliness_lease_duration',
                       'avoid_ros_namespace_conventions']
    assert (q['history'], q['depth'], q['reliability'], q['durability']) == \
        ('keep_last', 1, 'reliable', 'transient_local')
    text = bf.qos_yaml([q, q])
    assert '&' not in text and '*' not in text          # no YAML aliases
    assert yaml.safe_load(text) == [q, q]
    assert bf.qos_yaml([]) == '[]'


# -- the writer, in process ----------------------------------------------------------

def _js(k):
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    m.name = ['joint1', 'joint2']
    m.position, m.velocity, m.effort = [k * 1e-3, 0.0], [1.0, 0.0], [0.0, 0.5]
    return m


def test_writer_bag_reads_with_own_schemas_and_counts_agree(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from tspfl_recording.bag_writer import BagWriter
    bag = tmp_path / 'offline'
    w = BagWriter(bag, flush_period=1e-6, chunk_size=4096)
    js = w.add_topic('/joint_states', JS, qos_reliable())
    desc = w.add_topic('/robot_description', 'std_msgs/msg/String',
                       qos_reliable('transient_local'))
    w.write(desc, serialize_message(String(data='<robot name="r"/>')), 1_000)
    snapshots = []
    for k in range(600):
        w.write(js, serialize_message(_js(k)), 2_000 + k * 1_000_000)
        if k % 200 == 199:
            w.checkpoint()
            # what a SIGKILL right now would leave on disk
            snap = tmp_path / f'snap{k}' / 'offline'
            shutil.copytree(bag, snap)
            snapshots.append((snap, k + 1))
    w.close()
    decoded, types = read_with_rosbags(bag)
    assert types == {'/joint_states': JS, '/robot_description': 'std_msgs/msg/String'}
    assert len(decoded['/joint_states']) == 600
    assert [m.position[0] for _, m in decoded['/joint_states']] == \
        pytest.approx([k * 1e-3 for k in range(600)])
    assert decoded['/robot_description'][0][1].data == '<robot name="r"/>'
    info, counts = metadata_counts(bag)
    summary, scounts = summary_counts(bag)
    assert counts == scounts == {'/joint_states': 600, '/robot_description': 1}
    assert info['message_count'] == summary.statistics.message_count == 601
    assert info['files'][0]['message_count'] == 601
    assert info['starting_time']['nanoseconds_since_epoch'] == 1_000
    assert info['duration']['nanoseconds'] == 2_000 + 599 * 1_000_000 - 1_000
    assert info['custom_data'] == {'tspfl.recorder': 'finished'}
    assert len(summary.chunk_indexes) > 3 and summary.chunk_indexes[0].compression == 'zstd'
    # channel QoS string and metadata.yaml QoS are the same list
    import yaml
    for ch in summary.channels.values():
        t = next(t for t in info['topics_with_message_count']
                 if t['topic_metadata']['name'] == ch.topic)['topic_metadata']
        assert yaml.safe_load(ch.metadata['offered_qos_profiles']) == t['offered_qos_profiles']
        assert ch.metadata['topic_type_hash'] == t['type_description_hash']
        assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
    # every snapshot between checkpoints is a finished bag of what it held
    for snap, n in snapshots:
        d, _ = read_with_rosbags(snap)
        assert len(d['/joint_states']) == n
        _, c = metadata_counts(snap)
        assert c['/joint_states'] == n


def test_write_error_before_a_new_topic_was_saved_leaves_a_readable_bag(tmp_path):
    """A write error at the first checkpoint after a topic was added: the
    bag is that of the checkpoint before, without the new topic (metadata.yaml
    must not name a topic whose schema is not in the file)."""
    import errno
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from tspfl_recording.bag_writer import BagWriteError, BagWriter
    bag = tmp_path / 'cut'
    w = BagWriter(bag, flush_period=1e-6)
    desc = w.add_topic('/robot_description', 'std_msgs/msg/String',
                       qos_reliable('transient_local'))
    w.write(desc, serialize_message(String(data='<robot name="r"/>')), 1_000)
    w.checkpoint()
    js = w.add_topic('/joint_states', JS, qos_reliable())
    w.write(js, serialize_message(_js(0)), 2_000)

    def full(tail):
        raise OSError(errno.EFBIG, 'File too large')
    w._file.checkpoint = full
    with pytest.raises(BagWriteError, match='file too large'):
        w.checkpoint()
    decoded, types = read_with_rosbags(bag)
    assert types == {'/robot_description': 'std_msgs/msg/String'}
    assert len(decoded['/robot_description']) == 1
    info, counts = metadata_counts(bag)
    assert counts == {'/robot_description': 1}
    assert info['custom_data'] == {'tspfl.recorder': 'failed'}


def test_reader_reads_a_cut_off_file_up_to_the_cut(tmp_path):
    from rclpy.serialization import serialize_message
    from tspfl_recording.bag_reader import read_bag
    from tspfl_recording.bag_writer import BagWriter
    bag = tmp_path / 'cut'
    w = BagWriter(bag, chunk_size=2048, compression='none')
    js = w.add_topic('/joint_states', JS, qos_reliable())
    for k in range(1000):
        w.write(js, serialize_message(_js(k)), 1 + k)
    w.close()
    data = (bag / 'cut_0.mcap').read_bytes()
    full = read_bag(bag)
    assert full.message_count == 1000 and not full.warnings and full.finished
    last = -1
    for frac in (0.2, 0.5, 0.8):
        cut = tmp_path / f'cut{frac}.mcap'
        cut.write_bytes(data[:int(len(data) * frac)])
        b = read_bag(cut)
        assert b.truncated and any('ends early' in w for w in b.warnings)
        assert last < b.topics['/joint_states'].count < 1000
        last = b.topics['/joint_states'].count


# -- the recorder node ------------------------------------------------------------------

def _recorder(launch, bag, *params, cwd_env=None):
    argv = [RECORD, '-o', bag, '--ros-args', '-p', 'log_checkpoints:=true']
    for p in params:
        argv += ['-p', p]
    rec = launch.command(argv, name='recorder')
    rec.wait_for_output(r'tspfl_record: recording to', timeout=60.0)
    return rec


def _publish_once_matched(launch, rec, tmp_path, *args):
    """joint_state_pub.py with ``args``, let go once the recorder has said
    it matched the publisher's /joint_states (a volatile reader misses what
    is published before its side of the match, which the writer cannot
    see), so that the recorder gets the publisher's first message."""
    go = tmp_path / 'go'
    pub = launch.script(HELPERS / 'joint_state_pub.py', *args, '--go-file', go)
    pub.wait_for_output(r'^MATCHED', timeout=60.0)
    rec.wait_for_output(r'tspfl_record: matched /joint_states: 1 publisher',
                        timeout=60.0)
    go.touch()
    return pub


def _urdf(tmp_path):
    from tspfl_core.model import make_spec, to_urdf
    path = tmp_path / 'paaaa.urdf'
    path.write_text(to_urdf(make_spec('PAAAA')))
    return path


def _wait_checkpoint(rec, at_least, timeout=60.0):
    """The last checkpoint line with /joint_states >= at_least."""
    rec.wait_for_output(r'checkpoint \d+: \d+ messages on disk', timeout=timeout)
    import time
    deadline = time.monotonic() + timeout
    while True:
        cps = [c for c in checkpoint_counts(rec.output()) if c[1] >= at_least]
        if cps:
            return cps[-1]
        assert time.monotonic() < deadline, rec.describe()
        assert rec.is_running(), rec.describe()
        time.sleep(0.05)


@pytest.mark.ros
def test_1khz_no_drops_and_sigterm_finishes(launch, tmp_path):
    bag = tmp_path / 'js1k'
    rec = _recorder(launch, bag)
    pub = _publish_once_matched(launch, rec, tmp_path, '--count', '3000', '--rate', '1000',
                                '--urdf', _urdf(tmp_path), '--hold')
    pub.wait_for_output(r'^PUBLISHED 3000', timeout=120.0)
    _wait_checkpoint(rec, 3000)
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(timeout=30.0) == 0, rec.describe()
    out = rec.output()
    line = re.search(r'/joint_states: received (\d+), in the bag (\d+), publisher sequence '
                     r'(\d+)\.\.(\d+), gaps (\d+)', out)
    assert line, out
    received, saved, first, last, gaps = map(int, line.groups())
    # the helper published 3000 after the recorder matched: all are in the bag
    assert (received, saved, first, last, gaps) == (3000, 3000, 1, 3000, 0)
    # said once, when the first message was in the bag (launchers wait for it)
    assert out.count('tspfl_record: first message on /joint_states\n') == 1, out
    decoded, _ = read_with_rosbags(bag)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, m in decoded['/joint_states']]
    assert stamps == [k * 1_000_000 for k in range(3000)]
    info, counts = metadata_counts(bag)
    _, scounts = summary_counts(bag)
    assert counts == scounts == {'/joint_states': 3000, '/robot_description': 1}
    assert info['custom_data'] == {'tspfl.recorder': 'finished'}
    log_times = [t for t, _ in decoded['/joint_states']]
    assert log_times == sorted(log_times)
    # publish_time is the header stamp (sim time), log_time the receive time
    from mcap.reader import make_reader
    with open(bag / 'js1k_0.mcap', 'rb') as f:
        pts = [m.publish_time for _, c, m in make_reader(f).iter_messages()
               if c.topic == '/joint_states']
    assert pts == stamps


@pytest.mark.ros
def test_sigkill_leaves_a_bag_rosbags_and_the_review_read(launch, tmp_path):
    bag = tmp_path / 'killed'
    rec = _recorder(launch, bag)
    pub = _publish_once_matched(launch, rec, tmp_path, '--count', '20000', '--rate', '1000',
                                '--urdf', _urdf(tmp_path))
    checkpoint, on_disk = _wait_checkpoint(rec, 1500)
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10.0)
    decoded, _ = read_with_rosbags(bag)
    n = len(decoded['/joint_states'])
    # everything of the last checkpoint seen is there (later ones may be too)
    assert on_disk <= n < 20000
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, m in decoded['/joint_states']]
    # the publisher's messages from its first on, none missing or altered
    assert stamps == [k * 1_000_000 for k in range(n)]
    info, counts = metadata_counts(bag)
    assert info['custom_data'] == {'tspfl.recorder': 'recording'}
    assert on_disk <= counts['/joint_states'] <= n
    out = tmp_path / 'review'
    review = subprocess.run([sys.executable, '-m', 'tspfl_recording.review', bag, '-o', out],
                            capture_output=True, text=True, timeout=300, cwd=REPO)
    assert review.returncode == 0, review.stdout + review.stderr
    assert 'Traceback' not in review.stderr
    s = json.loads((out / 'summary.json').read_text())
    assert not s['finished'] and s['warnings'], s['warnings']
    assert s['topics']['/joint_states']['count'] == n
    assert s['joint_samples'] == n
    for name in ('theta_com.png', 'torques.png', 'poses.png', 'swing_up.gif'):
        assert (out / name).stat().st_size > 1000, name
    pub.send_signal(signal.SIGINT)


@pytest.mark.ros
def test_sigkill_at_random_moments_loses_at_most_the_last_checkpoint(launch, tmp_path):
    """Four recorders, one after the other, on one 1 kHz publisher, each
    killed with SIGKILL at a moment drawn with a fixed seed: once it has
    logged a checkpoint with at least N /joint_states on disk (N drawn),
    then a drawn fraction of the flush period later, so that the kill
    falls anywhere between two checkpoints or inside one. Each bag: read
    by rosbags with its own schemas and by the recorder's own reader with
    the same count, an unbroken run of the publisher's stamps (no hole,
    nothing altered), and everything of the last checkpoint logged before
    the kill is in it (the documented bound: a SIGKILL loses at most what
    came after the last checkpoint)."""
    import numpy as np
    import time
    from tspfl_recording.bag_reader import read_bag
    rng = np.random.default_rng(5)
    pub = launch.script(HELPERS / 'joint_state_pub.py', '--count', '240000', '--rate', '1000',
                        '--urdf', _urdf(tmp_path), '--wait-subscribers', '1',
                        '--wait-timeout', '120')
    losses = []
    for k in range(4):
        bag = tmp_path / f'killed{k}'
        rec = _recorder(launch, bag)
        if k == 0:
            pub.wait_for_output(r'^MATCHED', timeout=120.0)
        at_least = int(rng.integers(300, 3000))
        _, on_disk = _wait_checkpoint(rec, at_least)
        time.sleep(float(rng.uniform(0.0, 1.0)))  # the drawn moment, not a wait for anything
        cps = checkpoint_counts(rec.output())
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10.0)
        on_disk = max(on_disk, cps[-1][1])       # the last one logged before the kill
        decoded, _ = read_with_rosbags(bag)
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for _, m in decoded['/joint_states']]
        n = len(stamps)
        assert n >= on_disk, (k, n, on_disk)
        first = stamps[0]
        assert stamps == [first + j * 1_000_000 for j in range(n)], k
        positions = [m.position[0] for _, m in decoded['/joint_states']]
        assert positions == pytest.approx([(first // 1_000_000 + j) * 1e-3 for j in range(n)],
                                          abs=1e-12)
        info, counts = metadata_counts(bag)
        assert info['custom_data'] == {'tspfl.recorder': 'recording'}
        assert on_disk <= counts['/joint_states'] <= n
        own = read_bag(bag, decode=[])
        assert own.topics['/joint_states'].count == n
        losses.append((at_least, on_disk, n))
    print('SIGKILL moments (checkpoint asked, last checkpoint logged, in the bag):', losses)
    assert pub.is_running(), pub.describe()      # the publisher never noticed
    pub.send_signal(signal.SIGINT)


@pytest.mark.ros
def test_unwritable_or_existing_output_is_refused_clearly(launch, tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    rec = launch.command([RECORD, '-o', blocker / 'bag'], name='recorder_bad')
    assert rec.wait(timeout=60.0) == 2
    assert re.search(r'ERROR: cannot create bag directory .*a_file/bag: Not a directory',
                     rec.output()), rec.output()
    (tmp_path / 'exists').mkdir()
    rec = launch.command([RECORD, '-o', tmp_path / 'exists'], name='recorder_exists')
    assert rec.wait(timeout=60.0) == 2
    assert 'exists already' in rec.output()
    assert 'Traceback' not in rec.output()


@pytest.mark.ros
def test_write_error_stops_recording_and_nothing_else_breaks(launch, tmp_path):
    """A 100 kB file size limit (prlimit): writing fails with EFBIG like a
    full disk; the node says so, stops recording, keeps running; the bag as
    of the last checkpoint still reads; the publisher notices nothing."""
    bag = tmp_path / 'full'
    # checkpoints every 50 ms (~50 states, ~15 kB each): several reach the
    # file before the limit does, so the bag holds /joint_states. With the
    # default 1 s, the first checkpoint after the topic appeared could carry
    # a whole second of the 1 kHz burst (~300 kB) and fail, leaving a
    # readable bag without the topic.
    argv = ['prlimit', f'--fsize={100_000}', RECORD, '-o', bag, '--ros-args',
            '-p', 'log_checkpoints:=true', '-p', 'compression:=none',
            '-p', 'flush_period:=0.05']
    rec = launch.command(argv, name='recorder_full')
    rec.wait_for_output(r'tspfl_record: recording to', timeout=60.0)
    pub = launch.script(HELPERS / 'joint_state_pub.py', '--count', '4000', '--rate', '1000')
    rec.wait_for_output(r'RECORDING STOPPED: cannot write .*file too large', timeout=120.0)
    assert pub.wait(timeout=120.0) == 0, pub.describe()
    assert 'PUBLISHED 4000' in pub.output()
    assert rec.is_running(), rec.describe()
    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=30.0) == 1
    assert 'FAILED' in rec.output()
    decoded, _ = read_with_rosbags(bag)
    info, counts = metadata_counts(bag)
    assert info['custom_data'] == {'tspfl.recorder': 'failed'}
    n = len(decoded['/joint_states'])
    assert 0 < n < 4000 and counts['/joint_states'] == n
    assert (bag / 'full_0.mcap').stat().st_size <= 100_000


def test_recording_options_and_default_bag_names(tmp_path, monkeypatch):
    import argparse
    from tspfl_bringup import recording
    monkeypatch.chdir(tmp_path)
    ap = argparse.ArgumentParser()
    recording.add_recording_arguments(ap)
    default = recording.bag_dir_from_args(ap.parse_args([]), 'paaaa')
    assert re.fullmatch(r'bags/\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d_paaaa', str(default))
    assert recording.bag_dir_from_args(ap.parse_args(['--no-bag']), 'paaaa') is None
    assert recording.bag_dir_from_args(ap.parse_args(['--bag', 'b/x']), 'pa') == Path('b/x')
    first = recording.default_bag_dir('config/papaa.yaml')
    assert first.name.endswith('_papaa')
    first.mkdir(parents=True)
    again = recording.default_bag_dir('papaa')
    assert again != first and not again.exists() and again.name.endswith(('_papaa', '-2'))
    # the bringup takes the same options (it records by default)
    from tspfl_bringup.bringup import parse_args
    assert parse_args([]).no_bag is False and parse_args([]).bag == ''
    assert parse_args(['--no-bag']).no_bag and parse_args(['--bag', 'd']).bag == 'd'
