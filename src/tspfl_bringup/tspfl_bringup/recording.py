"""Recording for a launcher: start the recorder node as a process, stop it.

What the bringup uses (and any script that starts nodes)::

    from tspfl_bringup import recording
    recording.add_recording_arguments(parser)       # --bag DIR, --no-bag
    ...
    rec = recording.begin(args, 'paaaa', log_dir)   # before the nodes
    ...                                             # run
    recording.end(rec)                              # after the nodes stopped

or ``rec = start_recorder(bag)`` and ``rec.stop()``. The recorder is not
one of the run's nodes: if it cannot write (disk full, unwritable
directory), it says so and the run goes on unrecorded.
:meth:`Recorder.stop` sends SIGINT (the recorder then finishes the bag)
and waits a bounded time, then SIGKILL (the bag then ends at its last
checkpoint). The process itself is a :class:`tspfl_bringup.processes.Child`.
No rclpy here.
"""

from __future__ import annotations

import os
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Callable, Optional, Sequence

from tspfl_bringup.processes import Child, find_executable

#: what tspfl_record prints once it has subscribed
READY = 'tspfl_record: recording to'


def recorder_executable() -> str:
    """<prefix>/lib/tspfl_recording/tspfl_record (where ``ros2 run``
    looks), else tspfl_record on PATH."""
    return find_executable('tspfl_recording', 'tspfl_record')


def default_bag_dir(robot: str, root='bags') -> Path:
    """``bags/<YYYY-MM-DD_HH-MM-SS>_<robot>`` (a new name each second; a
    suffix -2, -3, ... if it exists)."""
    stamp = datetime.now().strftime('%Y-%m-%d_%H-%M-%S')
    base = Path(root) / f'{stamp}_{Path(robot).stem.lower()}'
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f'{base.name}-{k}')
    return path


def add_recording_arguments(parser) -> None:
    group = parser.add_argument_group('recording (a rosbag2 MCAP bag of '
                                      'every topic)')
    group.add_argument('--bag', default='', metavar='DIR',
                       help='bag directory to record to (default: '
                            'bags/<date-time>_<robot>/)')
    group.add_argument('--no-bag', action='store_true',
                       help='do not record')


def bag_dir_from_args(args, robot: str) -> Optional[Path]:
    """The bag to record to, or None for --no-bag."""
    if getattr(args, 'no_bag', False):
        return None
    return Path(args.bag) if getattr(args, 'bag', '') else \
        default_bag_dir(robot)


class Recorder(Child):
    """A running ``tspfl_record`` process (see :func:`start_recorder`), in
    its own process group (a Ctrl-C in the terminal reaches only the
    launcher, which stops the recorder last); if the launcher dies, the
    kernel sends the recorder SIGTERM, which also finishes the bag."""

    def __init__(self, argv: Sequence[str], bag: Path, log_path: Path,
                 env=None):
        super().__init__('recorder', argv, log_path, env=env)
        self.bag = bag
        self.ready = False
        self.error = ''

    def has_first_message(self, topic: str) -> bool:
        """Whether the recorder has said it holds a message of ``topic``."""
        from tspfl_recording.recorder import FIRST_MESSAGE
        return f'{FIRST_MESSAGE} {topic}\n' in self.output()

    def wait_ready(self, timeout: float,
                   stop: Callable[[], bool] = lambda: False) -> bool:
        """Until the recorder has subscribed (it prints 'recording to'),
        exits, ``stop()`` is true, or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not stop():
            text = self.output()
            if READY in text:
                self.ready = True
                return True
            if not self.running():
                self.error = _error_line(text) or \
                    f'exited with code {self.popen.poll()}'
                return False
            time.sleep(0.05)        # polling a log file: nothing to wait on
        self.error = 'stopped' if stop() else \
            f'not ready within {timeout:.0f} s'
        return False

    def failed(self) -> str:
        """The recorder's error while running ('' if none)."""
        for line in self.output().splitlines():
            if 'RECORDING STOPPED' in line:
                return line.split('RECORDING STOPPED:', 1)[-1].strip()
        return ''

    def stop(self, timeout: float = 20.0) -> Optional[int]:
        """SIGINT, wait up to ``timeout`` s for the bag to be finished,
        then SIGKILL. Returns the exit code (None if it had to be killed)."""
        return super().stop(timeout)

    def report(self) -> str:
        """The recorder's closing report (per-topic counts)."""
        lines = self.output().splitlines()
        for i, line in enumerate(lines):
            if line.startswith('tspfl_record: bag '):
                return '\n'.join(lines[i:])
        return ''


def _error_line(text: str) -> str:
    for line in reversed(text.splitlines()):
        if 'ERROR' in line:
            return line.split('ERROR:', 1)[-1].strip()
    return ''


def start_recorder(bag: Path, *, log_path: Optional[Path] = None,
                   extra_topics: Sequence[str] = (),
                   ros_args: Sequence[str] = (), ready_timeout: float = 30.0,
                   env=None, stop: Callable[[], bool] = lambda: False
                   ) -> Recorder:
    """Start ``tspfl_record -o bag`` and wait (at most ``ready_timeout`` s,
    or until ``stop()``) until it is subscribed. Check ``.ready`` /
    ``.error``: a recorder that could not start has exited and its reason
    is in ``.error``."""
    bag = Path(bag)
    if log_path is None:
        fd, name = tempfile.mkstemp(prefix='tspfl_record_', suffix='.log')
        os.close(fd)
        log_path = name
    log_path = Path(log_path)
    argv = [recorder_executable(), '-o', str(bag), *extra_topics]
    if ros_args:
        argv += ['--ros-args', *ros_args]
    rec = Recorder(argv, bag, log_path, env=env)
    rec.wait_ready(ready_timeout, stop)
    return rec


# -- the two calls a launcher makes ------------------------------------------------

def begin(args, robot: str, log_dir: Optional[Path] = None, env=None,
          stop: Callable[[], bool] = lambda: False) -> Optional[Recorder]:
    """Start recording as ``args`` say (``--bag``/``--no-bag``, see
    :func:`add_recording_arguments`) and print where; returns the recorder,
    or None when not recording (--no-bag, or the recorder could not start:
    then it says why and the run goes on without a bag). A recorder that is
    not ready when ``stop()`` becomes true is returned as it is, for
    :func:`end` to stop."""
    bag = bag_dir_from_args(args, robot)
    if bag is None:
        print('tspfl_bringup: not recording (--no-bag)', flush=True)
        return None
    log = Path(log_dir) / 'recorder.log' if log_dir else None
    try:
        rec = start_recorder(bag, log_path=log, env=env, stop=stop)
    except (OSError, FileNotFoundError) as exc:
        print(f'tspfl_bringup: NOT RECORDING: {exc}', flush=True)
        return None
    if not rec.ready and not stop():
        print(f'tspfl_bringup: NOT RECORDING: the recorder failed: '
              f'{rec.error}', flush=True)
        rec.stop(timeout=5.0)
        return None
    print(f'tspfl_bringup: recording to {bag}/ (recorder pid {rec.pid})',
          flush=True)
    return rec


def end(rec: Optional[Recorder]) -> None:
    """Stop the recorder (after the nodes, so it has their last messages);
    print the bag's path and the recorder's per-topic report."""
    if rec is None:
        return
    code = rec.stop()
    report = rec.report()
    if report:
        print(report, flush=True)
    if code == 0:
        print(f'tspfl_bringup: bag written: {rec.bag}/ (review it with: '
              f'tspfl_review {rec.bag})', flush=True)
    elif code is None:
        print(f'tspfl_bringup: the recorder did not finish in time and was '
              f'killed: {rec.bag}/ holds everything up to its last '
              f'checkpoint', flush=True)
    else:
        print(f'tspfl_bringup: RECORDING FAILED (exit {code}): '
              f'{rec.failed() or "see " + str(rec.log_path)}; {rec.bag}/ '
              f'holds what was written before', flush=True)
