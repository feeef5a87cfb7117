"""The first lines every benchmark prints: its command, the date, the
commit (marked where the working tree differs) and the machine's load."""

from __future__ import annotations

import os
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_header(script: str, argv=None) -> str:
    """'command: ...' and 'date ..., commit ..., load ...' for ``script``
    (its path in the repository) run with ``argv`` (default sys.argv)."""
    git = ['git', '-C', str(ROOT)]
    commit = subprocess.run(git + ['rev-parse', '--short', 'HEAD'],
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(git + ['status', '--porcelain', '--untracked-files=no'],
                           capture_output=True, text=True).stdout.strip()
    args = " ".join(argv if argv is not None else sys.argv[1:])
    return (f'command: python {script} {args}\n'
            f'date {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, commit '
            f'{commit}{" (with uncommitted changes)" if dirty else ""}, load '
            f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
