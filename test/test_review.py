"""A real closed-loop run recorded end to end, and the review command on it.

The module fixture runs the bringup once (simulator, planner, controller
and the recorder as separate processes; PA, /joint_states at 1 kHz of sim
time, 3 s of tracking) with ``--bag``. Then:

- the bag decodes completely with rosbags using only its own schemas, and
  its per-topic counts agree between metadata.yaml, the MCAP summary and
  rosbags; every suite topic is in it;
- published vs recorded /joint_states: the recorder saw every sequence
  number from its first to the last (no gap) and the stamps are contiguous
  at the simulator's period;
- tspfl_review writes every figure (non-blank images of sensible size) and
  its summary numbers equal those computed here from the decoded messages;
  its checks of the recorded /joint_states (passive effort, limits,
  dynamics consistency) pass.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, VENV
from ros_process import Launcher
from test_recorder import metadata_counts, read_with_rosbags, summary_counts

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BRINGUP = VENV / 'lib' / 'tspfl_bringup' / 'tspfl_bringup'
SUITE = ('/joint_states', '/clock', '/robot_description', '/effort_command', '/plan',
         '/controller_state', '/markers')
PERIOD_NS = 1_000_000          # sim:publish_period:=0.001


@pytest.fixture(scope='module')
def real_run(ros_env, tmp_path_factory):
    base = tmp_path_factory.mktemp('real_run')
    bag = base / 'pa_run'
    launcher = Launcher(dict(ros_env, TSPFL_PLAN_LIBRARY=str(base / 'plans')),
                        log_dir=base / 'logs', cwd=REPO)
    try:
        proc = launcher.command(
            [BRINGUP, '--robot', 'pa', '--seed', '1', '--duration', '3', '--bag', bag,
             '--param', 'sim:publish_period:=0.001', '--log-dir', base / 'nodes',
             '--max-planning-time', '120', '--summary-json', base / 'summary.json'],
            name='bringup')
        code = proc.wait(timeout=900.0)
        out = proc.output()
    finally:
        launcher.stop_all()
    # seed 1 in lockstep is one known run: its plan brings the COM upright
    # at t = 13.69 s, so 3 s of it do not reach goal level 1: exit code 1
    # (a run that reaches it exits 0: test_bringup.py)
    summary = json.loads((base / 'summary.json').read_text())
    assert summary['planned'] and summary['level_reached'] == 0, out
    assert summary['duration'] == pytest.approx(3.0, abs=0.01), out
    assert code == 1, out
    info, _ = metadata_counts(bag)
    assert info['custom_data'] == {'tspfl.recorder': 'finished'}, out
    return {'bag': bag, 'out': out, 'base': base}


def test_real_bag_decodes_with_its_own_schemas_and_counts_agree(real_run):
    bag = real_run['bag']
    decoded, types = read_with_rosbags(bag)
    info, counts = metadata_counts(bag)
    summary, scounts = summary_counts(bag)
    assert {k: len(v) for k, v in decoded.items()} == counts == scounts
    assert info['message_count'] == summary.statistics.message_count == sum(counts.values())
    assert info['custom_data'] == {'tspfl.recorder': 'finished'}
    for topic in SUITE:
        assert counts.get(topic, 0) > 0, (topic, counts)
    assert types['/plan'] == 'tspfl_msgs/msg/SwingUpPlan'
    assert types['/controller_state'] == 'tspfl_msgs/msg/ControllerState'
    assert types['/markers'] == 'visualization_msgs/msg/MarkerArray'
    for ch in summary.channels.values():
        assert ch.message_encoding == 'cdr'
        assert summary.schemas[ch.schema_id].encoding == 'ros2msg'
        assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos['/plan'][0]['durability'] == 'transient_local'
    assert qos['/robot_description'][0]['durability'] == 'transient_local'
    assert qos['/joint_states'][0]['reliability'] == 'reliable'
    # a plan decodes to its nested statistics
    plan = decoded['/plan'][0][1]
    assert plan.joint_pattern == 'PA' and plan.statistics.nodes_simulated > 0


def test_real_run_joint_states_published_vs_recorded(real_run):
    m = re.search(r'/joint_states: received (\d+), in the bag (\d+), publisher sequence '
                  r'(\d+)\.\.(\d+), gaps (\d+)', real_run['out'])
    assert m, real_run['out']
    received, saved, first, last, gaps = map(int, m.groups())
    print(f'/joint_states: simulator published {last} (sequence numbers), the recorder '
          f'matched it from number {first}, recorded {saved}, gaps {gaps}')
    assert gaps == 0
    assert received == saved == last - first + 1
    decoded, _ = read_with_rosbags(real_run['bag'])
    assert len(decoded['/joint_states']) == saved
    stamps = np.unique([msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                        for _, msg in decoded['/joint_states']])
    # every period of sim time from the start (the messages sent before the
    # recorder matched the simulator repeat the waiting t = 0 state) to the end
    assert stamps[0] == 0
    assert np.all(np.diff(stamps) == PERIOD_NS), np.unique(np.diff(stamps))


def _figure_ok(path):
    from PIL import Image, ImageStat
    with Image.open(path) as im:
        frames = getattr(im, 'n_frames', 1)
        w, h = im.size
        rgb = im.convert('RGB')
        spread = max(ImageStat.Stat(rgb).stddev)
        colours = len(rgb.getcolors(maxcolors=1 << 16) or range(1 << 16))
    assert 300 <= w <= 2400 and 150 <= h <= 2400, (path.name, w, h)
    assert spread > 5 and colours > 3, (path.name, spread, colours)   # not blank
    return frames


def test_review_writes_every_figure_and_its_numbers_match(real_run, tmp_path):
    from tspfl_core.task_space import make_task_space
    from tspfl_core.model import Robot, from_urdf
    bag, out = real_run['bag'], tmp_path / 'review'
    proc = subprocess.run([VENV / 'bin' / 'tspfl_review', bag, '-o', out],
                          capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'Traceback' not in proc.stderr, proc.stderr
    for name in ('theta_com.png', 'task_tracking.png', 'torques.png', 'poses.png',
                 'upright_deviation.png'):
        assert _figure_ok(out / name) == 1
    assert _figure_ok(out / 'swing_up.gif') > 10
    s = json.loads((out / 'summary.json').read_text())
    assert s['warnings'] == [] and s['finished'] and not s['truncated'], s['warnings']
    assert (out / 'summary.txt').read_text().strip() in proc.stdout

    decoded, types = read_with_rosbags(bag)
    assert {k: v['count'] for k, v in s['topics'].items()} == \
        {k: len(v) for k, v in decoded.items()}
    assert {k: v['type'] for k, v in s['topics'].items()} == types
    robot = Robot(from_urdf(decoded['/robot_description'][-1][1].data))
    js = {}
    for _, m in decoded['/joint_states']:
        js.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m)
    stamps = sorted(js)
    assert s['joint_samples'] == len(stamps)
    effort = np.array([js[t].effort for t in stamps])
    assert s['torque']['max_applied'] == pytest.approx(np.abs(effort).max(axis=0).tolist())
    assert s['torque']['limits'] == pytest.approx(robot.torque_limits.tolist())
    cmd = np.array([m.effort for _, m in decoded['/effort_command']])
    names = list(decoded['/effort_command'][0][1].name)
    for j, name in enumerate(robot.joint_names):
        if name in names:
            assert s['torque']['max_commanded'][j] == \
                pytest.approx(np.abs(cmd[:, names.index(name)]).max())
    states = [m for _, m in decoded['/controller_state']]
    tracking = [m for m in states if m.mode == 1 and len(m.y_error)]
    err = np.array([m.y_error for m in tracking])
    assert s['tracking']['samples_tracking'] == len(tracking)
    assert s['tracking']['rms_tracking'] == pytest.approx(
        np.sqrt(np.mean(err ** 2, axis=0)).tolist())
    first = min(tracking, key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))
    t0 = (first.header.stamp.sec + 1e-9 * first.header.stamp.nanosec
          - first.plan_time.sec - 1e-9 * first.plan_time.nanosec)
    assert s['t0'] == pytest.approx(t0)
    # theta_com from the last joint state, with the shared model
    task = make_task_space('com_polar')
    last = js[stamps[-1]]
    theta = task.evaluate(robot, np.array(last.position), np.array(last.velocity)).y[0]
    final = abs(np.pi - np.mod(np.pi - (theta - np.pi), 2 * np.pi))
    assert s['outcome']['final_error'] == pytest.approx(final, abs=1e-9)
    assert s['outcome']['final_time'] == pytest.approx(stamps[-1] * 1e-9 - t0)
    plans = [m for _, m in decoded['/plan']]
    assert len(s['plans']) == len(plans)
    for got, p in zip(s['plans'], plans):
        assert got['planning_time'] == pytest.approx(p.statistics.planning_time)
        assert got['nodes_simulated'] == p.statistics.nodes_simulated
        assert got['seed'] == p.seed
    # the recorded joint states checked on their own (1 ms publish period)
    checks = s['checks']
    assert checks['effort']['passive_zero'] and checks['effort']['within_limits']
    d = checks['dynamics']
    assert d['consistent'] and d['period'] == pytest.approx(PERIOD_NS * 1e-9)
    assert d['intervals'] == len(stamps) - 1 and d['other_periods'] == 0
    assert s['balance']['max_joint_winding'] == pytest.approx(
        np.abs(np.array([js[t].position for t in stamps])[:, 1:]).max())


def test_review_overlays_bags_and_refuses_bad_input(real_run, tmp_path):
    bag = real_run['bag']
    out = tmp_path / 'two'
    proc = subprocess.run([sys.executable, '-m', 'tspfl_recording.review', bag,
                           bag / f'{bag.name}_0.mcap', '-o', out, '--no-gif'],
                          capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _figure_ok(out / 'theta_com.png') == 1
    assert (out / f'{bag.name}_torques.png').is_file()
    assert len(json.loads((out / 'summary.json').read_text())) == 2
    for bad, why in ((tmp_path / 'nothing', 'no such file'),
                     (REPO / 'README.md', 'not an MCAP file')):
        proc = subprocess.run([sys.executable, '-m', 'tspfl_recording.review', bad],
                              capture_output=True, text=True, timeout=120, cwd=REPO)
        assert proc.returncode == 2 and why in proc.stderr, proc.stderr
        assert 'Traceback' not in proc.stderr
