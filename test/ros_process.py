"""Start ROS 2 nodes and scripts as real processes in tests, and always stop them.

Used through the ``launch`` fixture of conftest.py, e.g.::

    def test_something(launch):
        server = launch.script(HELPERS / 'plan_server.py')
        server.wait_for_output(r'READY', timeout=20.0)
        client = launch.module('tspfl_planner.plan_client', '--seed', '3')
        assert client.wait(timeout=30.0) == 0, client.output()

Every process gets the test run's environment (the venv entered through
.venv/bin/activate, the run's own ROS_DOMAIN_ID, localhost-only discovery), runs in
its own process group, and writes stdout and stderr to a log file. Every wait
has a timeout. Stopping sends SIGINT to the process group (what Ctrl-C in a
terminal does), waits, then SIGKILLs whatever is left.

Imports nothing from ROS.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

PathLike = Union[str, os.PathLike]


class ProcessTimeout(AssertionError):
    """A bounded wait on a process ran out; the message carries its output."""


class RosProcess:
    """One child process with its output captured in a log file."""

    def __init__(self, argv: Sequence[PathLike], *, env: Mapping[str, str], log_path: Path,
                 name: Optional[str] = None, cwd: Optional[PathLike] = None):
        self.argv = [str(a) for a in argv]
        self.name = name or Path(self.argv[0]).name
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, 'wb')
        self.popen = subprocess.Popen(
            self.argv, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            env=dict(env), cwd=None if cwd is None else str(cwd), start_new_session=True)
        self.pid = self.popen.pid
        self.orphans_killed = False

    def __repr__(self) -> str:
        return f'<RosProcess {self.name} pid={self.pid} rc={self.popen.poll()}>'

    # -- output ---------------------------------------------------------------
    def output(self) -> str:
        """Everything the process wrote so far (stdout and stderr)."""
        self._log.flush()
        return self.log_path.read_bytes().decode(errors='replace')

    def describe(self, tail: int = 60) -> str:
        lines = self.output().splitlines()
        shown = '\n'.join(lines[-tail:])
        return (f'--- {self.name} (pid {self.pid}, exit code {self.popen.poll()}), '
                f'last {min(tail, len(lines))} of {len(lines)} lines of {self.log_path}:\n{shown}')

    def wait_for_output(self, pattern: str, timeout: float, *, poll: float = 0.05) -> re.Match:
        """Wait until the output matches the regular expression ``pattern``.

        Raises ProcessTimeout when the timeout passes, or when the process
        exits without having printed a match.
        """
        regex = re.compile(pattern, re.MULTILINE)
        deadline = time.monotonic() + timeout
        while True:
            match = regex.search(self.output())
            if match:
                return match
            if self.popen.poll() is not None:
                match = regex.search(self.output())
                if match:
                    return match
                raise ProcessTimeout(f'{self.name} exited before printing /{pattern}/\n'
                                     + self.describe())
            if time.monotonic() > deadline:
                raise ProcessTimeout(f'{self.name} did not print /{pattern}/ within '
                                     f'{timeout:.1f} s\n' + self.describe())
            time.sleep(poll)

    # -- life cycle -------------------------------------------------------------
    def is_running(self) -> bool:
        return self.popen.poll() is None

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit by itself; return its exit code."""
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise ProcessTimeout(f'{self.name} did not exit within {timeout:.1f} s\n'
                                 + self.describe()) from None

    def send_signal(self, sig: int = signal.SIGINT, *, group: bool = True) -> None:
        """Signal the process (group=False) or its whole process group."""
        try:
            if group:
                os.killpg(self.pid, sig)
            else:
                self.popen.send_signal(sig)
        except ProcessLookupError:
            pass

    def group_alive(self) -> bool:
        """Whether any process of this process group is still alive."""
        if self.popen.poll() is None:
            return True
        try:
            os.killpg(self.pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True

    def stop(self, timeout: float = 10.0) -> Optional[int]:
        """SIGINT the process group, wait up to ``timeout``, then SIGKILL what is left.

        Returns the exit code of the process. Sets ``orphans_killed`` when
        members of the group outlived the process and had to be killed.
        """
        if self.popen.poll() is None:
            self.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.send_signal(signal.SIGKILL)
                self.popen.wait(timeout=10.0)
        # Children that outlived the leader (e.g. nodes started by a bringup).
        deadline = time.monotonic() + 2.0
        while self.group_alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        if self.group_alive():
            self.orphans_killed = True
            self.send_signal(signal.SIGKILL)
        self._log.close()
        return self.popen.returncode


class Launcher:
    """Starts processes for one test and stops all of them at teardown."""

    def __init__(self, env: Mapping[str, str], log_dir: Path, cwd: Optional[PathLike] = None):
        self.env = dict(env)
        self.log_dir = Path(log_dir)
        self.cwd = cwd
        self.processes: list[RosProcess] = []

    def command(self, argv: Sequence[PathLike], *, name: Optional[str] = None,
                env: Optional[Mapping[str, str]] = None) -> RosProcess:
        """Start ``argv`` as is (an executable path, e.g. <prefix>/lib/<pkg>/<exe>)."""
        name = name or Path(str(argv[0])).name
        full_env = dict(self.env)
        full_env.update(env or {})
        log = self.log_dir / f'{len(self.processes):02d}_{name}.log'
        proc = RosProcess(argv, env=full_env, log_path=log, name=name, cwd=self.cwd)
        self.processes.append(proc)
        return proc

    def script(self, path: PathLike, *args: PathLike, **kwargs) -> RosProcess:
        """Start a Python script with the venv's interpreter."""
        kwargs.setdefault('name', Path(path).stem)
        return self.command([sys.executable, path, *args], **kwargs)

    def module(self, module: str, *args: PathLike, **kwargs) -> RosProcess:
        """Start ``python -m module args...`` with the venv's interpreter."""
        kwargs.setdefault('name', module.rsplit('.', 1)[-1])
        return self.command([sys.executable, '-m', module, *args], **kwargs)

    def stop_all(self, timeout: float = 10.0) -> None:
        for proc in reversed(self.processes):
            proc.stop(timeout=timeout)
