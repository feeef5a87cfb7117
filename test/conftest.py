"""Shared fixtures of the tspfl test suite.

- Every pytest run claims its own ROS_DOMAIN_ID (1..101, held with a lock
  file so that parallel runs on this machine never share one) and keeps
  DDS discovery on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). Both
  are set in os.environ for the whole run, so in-process rclpy and every
  child process use them.
- ``ros_env``: the environment of a user who ran ``source .venv/bin/activate``,
  plus the settings above: what node processes are started with.
- ``launch``: starts processes (scripts, ``python -m`` modules, executables)
  in that environment and always stops them at teardown (ros_process.py).

Nothing here imports rclpy: math tests must run without ROS.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_process import Launcher

REPO = Path(__file__).resolve().parents[1]
TEST_DIR = REPO / 'test'
HELPERS = TEST_DIR / 'helpers'
VENV = REPO / '.venv'

_DOMAIN_LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'tspfl-ros-domains'
_DOMAIN_MIN, _DOMAIN_MAX = 1, 101  # 0 is everyone's default; > 101 can collide with ephemeral ports


def _claim_domain_id() -> tuple[int, object]:
    """A ROS domain id no other pytest run on this machine holds, and its lock."""
    requested = os.environ.get('TSPFL_TEST_ROS_DOMAIN_ID')
    _DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    span = _DOMAIN_MAX - _DOMAIN_MIN + 1
    if requested:
        candidates = [int(requested)]
    else:
        start = os.getpid() % span
        candidates = [_DOMAIN_MIN + (start + k) % span for k in range(span)]
    for domain in candidates:
        lock = open(_DOMAIN_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        lock.write(f'{os.getpid()}\n')
        lock.flush()
        return domain, lock
    raise RuntimeError(f'no free ROS domain id in {candidates[0]}..{candidates[-1]}')


@pytest.fixture(scope='session', autouse=True)
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID of this pytest run, exported (with localhost-only discovery) to os.environ."""
    domain, lock = _claim_domain_id()
    saved = {k: os.environ.get(k) for k in
             ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
              'ROS_LOCALHOST_ONLY')}
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above replaces it
    os.environ.setdefault('MPLBACKEND', 'Agg')
    yield domain
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    lock.close()


def sourced_env(base: dict[str, str] | None = None,
                script: Path = VENV / 'bin' / 'activate') -> dict[str, str]:
    """The environment after ``source <script>`` in bash (default: the venv's
    activate, the documented way in), starting from ``base``."""
    base = dict(os.environ if base is None else base)
    script = f'source {script} >/dev/null && env -0'
    out = subprocess.run(['bash', '-c', script], env=base, cwd=REPO, check=True,
                         capture_output=True, timeout=30).stdout
    env = {}
    for item in out.split(b'\0'):
        if b'=' in item:
            key, _, value = item.partition(b'=')
            env[key.decode()] = value.decode(errors='surrogateescape')
    return env


@pytest.fixture(scope='session')
def ros_env(ros_domain_id, tmp_path_factory) -> dict[str, str]:
    """Environment for node processes: the venv activated, this run's domain."""
    env = sourced_env()
    env['ROS_DOMAIN_ID'] = str(ros_domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    env['ROS_LOG_DIR'] = str(tmp_path_factory.mktemp('ros_log'))
    env['MPLBACKEND'] = 'Agg'
    return env


def _children() -> dict[int, str]:
    """This process's live child processes: pid -> command line."""
    found = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) == os.getpid() and fields[0] != 'Z':
                cmd = (stat.parent / 'cmdline').read_bytes()
                found[int(stat.parent.name)] = cmd.replace(b'\0', b' ').decode(
                    errors='replace').strip()
        except (OSError, IndexError, ValueError):
            continue            # gone meanwhile
    return found


@pytest.fixture(autouse=True)
def no_process_left_behind():
    """A test must not leave a process of its own running: a node's helper
    left alive stays on the graph, a reader every later test's messages
    are sent to. (Torn down after ``launch``, which stops what it started.)"""
    import time
    before = set(_children())
    yield
    deadline = time.monotonic() + 5.0
    while True:
        left = {pid: cmd for pid, cmd in _children().items()
                if pid not in before and 'multiprocessing' not in cmd}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for pid in left:
        try:
            os.kill(pid, 9)
        except OSError:
            pass
    assert not left, f'processes left running by this test: {left}'


@pytest.fixture
def launch(ros_env, tmp_path) -> Launcher:
    """Start processes in ``ros_env``; all are stopped (SIGINT, then SIGKILL) at teardown.
    Each test's planners keep their plan library in the test's own directory: a plan
    from another test (or run) never answers this test's request."""
    env = dict(ros_env, TSPFL_PLAN_LIBRARY=str(tmp_path / 'plan_library'))
    launcher = Launcher(env, log_dir=tmp_path / 'logs', cwd=REPO)
    yield launcher
    launcher.stop_all()


def pytest_report_header(config):
    return [f'tspfl: repo {REPO}, python {sys.executable}']
