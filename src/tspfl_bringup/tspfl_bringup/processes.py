"""Child processes that are always stopped, and stop signals that never
interrupt the code mid-way (no rclpy).

Each child runs in its own session (so its own process group): a Ctrl-C in
the terminal reaches only the launcher, which then stops the children in the
order it chooses: SIGINT to each process group (what Ctrl-C does, and what
the Jazzy node idiom exits cleanly on), a bounded wait, then SIGKILL for
whatever is left. If the launcher itself dies without cleaning up
(SIGKILL), the kernel sends each child SIGTERM (PR_SET_PDEATHSIG), which
rclpy also handles as a shutdown.

:class:`StopSignals` turns SIGINT and SIGTERM into a flag: the handler only
records the signal, and the launcher's waits look at the flag between
steps (:meth:`StopSignals.check` raises :class:`Stopped` there). No
exception is ever raised from inside a library call, a callback or the
clean-up, so a stop at any moment takes the same path.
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

from tspfl_ros import allocator

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:   # runs in the child between fork and exec
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(
            _PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


class Stopped(Exception):
    """A stop signal was received (the message is its name)."""


class StopSignals:
    """SIGINT and SIGTERM recorded, not raised, while installed (a context
    manager; the previous handlers come back on exit). ``received`` is the
    first signal's name, or ''."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = ''
        self.count = 0
        self._previous = {}

    def install(self) -> 'StopSignals':
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    __enter__ = install

    def __exit__(self, *exc) -> None:
        self.restore()

    def _handler(self, signum, frame) -> None:
        self.count += 1
        if not self.received:
            self.received = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return bool(self.received)

    __call__ = __bool__        # as a ``stop()`` predicate

    def check(self) -> None:
        """Raise :class:`Stopped` if a stop signal has been received."""
        if self.received:
            raise Stopped(self.received)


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
    """One process in its own session; output to ``log_path`` (None:
    inherit ours); its environment ``env`` (None: ours) with the
    allocator settings of :mod:`tspfl_ros.allocator` where it has none."""

    def __init__(self, name: str, argv: Sequence[str],
                 log_path: Optional[Path] = None, env=None):
        self.name = name
        self.argv = list(argv)
        self.log_path = None if log_path is None else Path(log_path)
        self._log = open(log_path, 'wb') if log_path is not None else None
        try:
            self.popen = subprocess.Popen(
                self.argv, stdin=subprocess.DEVNULL, stdout=self._log,
                stderr=subprocess.STDOUT if self._log else None,
                env=allocator.environment(os.environ if env is None else env),
                start_new_session=True, preexec_fn=_die_with_parent)
        except BaseException:
            self.close()
            raise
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

    def output(self) -> str:
        """Everything in the log so far ('' without a log)."""
        if self.log_path is None:
            return ''
        try:
            return self.log_path.read_bytes().decode(errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 20) -> str:
        return '\n'.join(self.output().splitlines()[-lines:])

    def stop(self, timeout: float = 10.0) -> Optional[int]:
        """SIGINT to the group, wait up to ``timeout`` s, then SIGKILL.
        The exit code, None if it had to be killed."""
        return None if stop_all([self], timeout) else self.popen.returncode

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def _gone(child: Child) -> bool:
    return not child.running() and not child.group_alive()


def stop_all(children: List[Child], timeout: float = 10.0) -> List[str]:
    """SIGINT every child's group, wait up to ``timeout`` s, SIGKILL the
    rest; returns the names of what had to be killed. Safe to call twice."""
    for child in children:
        if not _gone(child):
            child.signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    killed = []
    for child in children:
        while not _gone(child) and time.monotonic() < deadline:
            try:
                child.popen.wait(timeout=0.05)
            except subprocess.TimeoutExpired:
                pass
        if not _gone(child):
            killed.append(child.name)
            child.signal(signal.SIGKILL)
            try:
                child.popen.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        child.close()
    return killed
