"""Start node executables as child processes and always stop them (no rclpy).

Each child runs in its own session (so its own process group): a Ctrl-C in
the terminal reaches only the bringup, which then stops the children in the
order it chooses: SIGINT to each process group (what Ctrl-C does, and what
the Jazzy node idiom exits cleanly on), a bounded wait, then SIGKILL for
whatever is left. If the bringup itself dies without cleaning up (SIGKILL),
the kernel sends each child SIGTERM (PR_SET_PDEATHSIG), which rclpy also
handles as a shutdown.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import List, Optional, Sequence

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:   # runs in the child between fork and exec
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(
            _PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def find_executable(package: str, name: str) -> str:
    """<prefix>/lib/<package>/<name> (where ``ros2 run`` looks), else PATH."""
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_prefix)
        try:
            path = Path(get_package_prefix(package)) / 'lib' / package / name
            if os.access(path, os.X_OK):
                return str(path)
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f'{package} {name}: not found in the ament index (is '
            f'AMENT_PREFIX_PATH set? source .venv/bin/activate) nor on PATH')
    return found


class Child:
    """One node process; output to ``log_path`` (None: inherit ours)."""

    def __init__(self, name: str, argv: Sequence[str],
                 log_path: Optional[Path] = None, env=None):
        self.name = name
        self.argv = list(argv)
        self.log_path = log_path
        self._log = open(log_path, 'wb') if log_path is not None else None
        self.popen = subprocess.Popen(
            self.argv, stdin=subprocess.DEVNULL, stdout=self._log,
            stderr=subprocess.STDOUT if self._log else None, env=env,
            start_new_session=True, preexec_fn=_die_with_parent)
        self.pid = self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def group_alive(self) -> bool:
        try:
            os.killpg(self.pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.pid, sig)
        except ProcessLookupError:
            pass

    def tail(self, lines: int = 20) -> str:
        if self.log_path is None or not Path(self.log_path).exists():
            return ''
        text = Path(self.log_path).read_bytes().decode(errors='replace')
        return '\n'.join(text.splitlines()[-lines:])

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def stop_all(children: List[Child], timeout: float = 10.0) -> List[str]:
    """SIGINT every child's group, wait up to ``timeout`` s, SIGKILL the
    rest; returns what had to be killed. Safe to call twice."""
    for child in children:
        if child.running() or child.group_alive():
            child.signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    killed = []
    for child in children:
        while (child.running() or child.group_alive()) and \
                time.monotonic() < deadline:
            try:
                child.popen.wait(timeout=0.05)
            except subprocess.TimeoutExpired:
                pass
        if child.running() or child.group_alive():
            killed.append(child.name)
            child.signal(signal.SIGKILL)
            try:
                child.popen.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        child.close()
    return killed
