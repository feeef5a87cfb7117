"""Stopping the bringup with SIGINT or SIGTERM at different moments of a
run: while the recorder starts, while the nodes start, while the planner
plans, while the controller tracks, and a second signal while everything
stops. Each time: exit code 0, the summary on stdout and in
--summary-json, and no process the bringup had started still alive.

The run is the Acrobot in realtime for far longer than the test lasts
(``--duration 3000``), so that it is the signal that ends it. The moments
are told by what the bringup prints (its start line, its plan request,
the start of tracking) or by the recorder's log file appearing; the
processes are the bringup's children as /proc lists them just before the
signal.
"""

import json
import os
import signal
import time
from pathlib import Path

import pytest

from conftest import VENV
from test_recorder import metadata_counts

pytestmark = pytest.mark.ros

BRINGUP = VENV / 'lib' / 'tspfl_bringup' / 'tspfl_bringup'
HEADER = '=== tspfl closed-loop run: PA ==='


def _children(pid):
    """Pids whose parent is ``pid`` (from /proc/<pid>/stat)."""
    out = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(')') + 2:].split()
        if int(fields[1]) == pid:          # field 4: ppid
            out.append(int(entry.name))
    return out


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:                                   # a zombie is not alive
        return Path(f'/proc/{pid}/stat').read_text().split(') ')[1][0] != 'Z'
    except OSError:
        return False


def _start(launch, tmp_path, *extra):
    return launch.command(
        [BRINGUP, '--robot', 'pa', '--mode', 'realtime', '--duration', '3000',
         '--max-sim-time', '3000', '--summary-json', tmp_path / 'summary.json',
         '--log-dir', tmp_path / 'nodes', *extra], name='bringup')


def _stop_and_check(run, tmp_path, sig, expect_children, *, then=None):
    pids = _children(run.pid)
    assert len(pids) >= expect_children, (pids, run.describe())
    run.send_signal(sig, group=False)
    if then is not None:
        then()
    code = run.wait(timeout=120)
    out = run.output()
    assert code == 0, run.describe()
    assert 'Traceback' not in out, out
    assert HEADER in out, out
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['pattern'] == 'PA'
    for pid in pids:
        assert not _alive(pid), f'pid {pid} survived:\n{out}'
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)              # nor anything in its group
    assert not run.group_alive()
    return summary, out


def _wait_for_a_child(run, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not _children(run.pid):
        assert run.is_running(), run.describe()
        assert time.monotonic() < deadline, run.describe()
        time.sleep(0.01)                   # polling /proc for the child


def test_sigint_while_the_recorder_starts(launch, tmp_path):
    run = _start(launch, tmp_path, '--bag', tmp_path / 'bag')
    _wait_for_a_child(run)                 # the recorder, the first child
    summary, out = _stop_and_check(run, tmp_path, signal.SIGINT, 1)
    assert 'started sim' not in out        # no node was started after it
    assert not summary['planned'] and 'stopped by SIGINT' in \
        summary['plan_message']


def test_sigint_while_the_nodes_start(launch, tmp_path):
    run = _start(launch, tmp_path, '--no-bag')
    run.wait_for_output(r'started sim \(pid \d+\), planner', timeout=120)
    summary, _ = _stop_and_check(run, tmp_path, signal.SIGINT, 3)
    assert not summary['planned']


def test_sigterm_while_the_planner_plans(launch, tmp_path):
    run = _start(launch, tmp_path, '--no-bag')
    run.wait_for_output(r'requesting a plan', timeout=300)
    summary, out = _stop_and_check(run, tmp_path, signal.SIGTERM, 3)
    assert not summary['planned']


def test_sigint_while_tracking_with_a_bag(launch, tmp_path):
    run = _start(launch, tmp_path, '--bag', tmp_path / 'bag')
    run.wait_for_output(r'tracking from t = ', timeout=400)
    summary, out = _stop_and_check(run, tmp_path, signal.SIGINT, 4)
    assert summary['planned']
    # the bag was finished by the recorder (stopped last), not cut off
    info, counts = metadata_counts(tmp_path / 'bag')
    assert info['custom_data'] == {'tspfl.recorder': 'finished'}, info
    assert counts['/joint_states'] > 0


def test_a_second_signal_while_stopping(launch, tmp_path):
    run = _start(launch, tmp_path, '--no-bag')
    run.wait_for_output(r'tracking from t = ', timeout=400)

    def again():
        run.wait_for_output(r'SIGINT: stopping the nodes', timeout=60)
        run.send_signal(signal.SIGTERM, group=False)
    summary, _ = _stop_and_check(run, tmp_path, signal.SIGINT, 3, then=again)
    assert summary['planned']
