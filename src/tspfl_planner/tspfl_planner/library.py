"""The planner's library of plans (no rclpy): a verified plan is kept, and a
request that asks for it again is answered from the library at once.

A plan is the answer to one question: this robot, from this start state,
with these search, verification and balance settings and this seed. The
key hashes all of it, and the planner's and the model's own source, so a
changed setting, start or program never gets an old plan. Only successful
outcomes (the plan passed both checks) are kept: in memory, and as files
in :func:`library_dir` (``$TSPFL_PLAN_LIBRARY``, else the planner's cache
directory's ``plans/``), so that a planner started again (the next ``make
demo``) answers its first request from the library too. The newest
``capacity`` files are kept.

A request from a state the library has never seen (a re-plan from where a
pushed robot is) is planned as before.
"""

from __future__ import annotations

import copy
import hashlib
import os
import pickle
import time
from pathlib import Path
from typing import Optional

import numpy as np

#: format of the files (part of the key: a new format misses old files)
_FORMAT = 1


def library_dir() -> Path:
    """$TSPFL_PLAN_LIBRARY, else $TSPFL_CACHE_DIR/plans (~/.cache/tspfl/plans)."""
    env = os.environ.get('TSPFL_PLAN_LIBRARY')
    if env:
        return Path(env)
    from tspfl_planner.shooting import cache_dir
    return cache_dir() / 'plans'


def _source_hash() -> str:
    """The planner's and tspfl_core's source files, hashed: a plan made by
    other code is not this code's answer."""
    import tspfl_core
    import tspfl_planner
    h = hashlib.sha256(f'library {_FORMAT}'.encode())
    for pkg in (tspfl_core, tspfl_planner):
        root = Path(pkg.__file__).parent
        for path in sorted(root.rglob('*.py')):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


_SOURCE: Optional[str] = None


def plan_key(robot, q0, dq0, search, seed: int, verify, balance,
             attempts: int) -> str:
    """The library's key of one request (hex)."""
    global _SOURCE
    if _SOURCE is None:
        _SOURCE = _source_hash()
    h = hashlib.sha256(_SOURCE.encode())
    h.update(repr(robot.spec).encode())
    for x in (q0, dq0):
        h.update(np.ascontiguousarray(x, dtype=float).tobytes())
    # the search's wall-clock budget is not part of the question: a plan
    # found within one budget answers a request with another
    h.update(repr(_without_budget(search)).encode())
    h.update(repr((int(seed), verify, balance, int(attempts))).encode())
    return h.hexdigest()[:32]


def _without_budget(search):
    from dataclasses import replace
    try:
        return replace(search, max_time=0.0)
    except (TypeError, ValueError):
        return search


class PlanLibrary:
    """Outcomes by key, in memory and under ``directory`` (None: memory
    only). Reading a damaged or foreign file is a miss, never an error."""

    def __init__(self, directory: Optional[Path], capacity: int = 32):
        if capacity < 1:
            raise ValueError(f'library.capacity: must be >= 1, got '
                             f'{capacity}')
        self.directory = Path(directory) if directory else None
        self.capacity = int(capacity)
        self._memory = {}
        self.hits = 0

    def _path(self, key: str) -> Optional[Path]:
        return self.directory / f'{key}.pkl' if self.directory else None

    def answer(self, key: str):
        """A copy of the outcome kept under ``key`` as this request's
        answer (its planning time the lookup's, its message saying where
        it came from), or None."""
        t0 = time.perf_counter()
        outcome = self._memory.get(key)
        path = self._path(key)
        if outcome is None and path is not None and path.exists():
            try:
                with open(path, 'rb') as f:
                    stored_key, outcome = pickle.load(f)
                if stored_key != key:
                    outcome = None
            except Exception:      # damaged, truncated or foreign: a miss
                outcome = None
            if outcome is not None:
                self._memory[key] = outcome
        if outcome is None:
            return None
        self.hits += 1
        out = copy.deepcopy(outcome)
        out.message = (f'from the plan library (planned in '
                       f'{outcome.planning_time:.2f} s when first asked): '
                       f'{outcome.message}')
        out.planning_time = time.perf_counter() - t0
        return out

    def put(self, key: str, outcome) -> None:
        """Keep a successful ``outcome`` (others are ignored)."""
        if not outcome.success or outcome.plan is None:
            return
        self._memory[key] = copy.deepcopy(outcome)
        while len(self._memory) > self.capacity:
            self._memory.pop(next(iter(self._memory)))
        path = self._path(key)
        if path is None:
            return
        try:
            path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            tmp = path.with_suffix(f'.tmp{os.getpid()}')
            with open(tmp, 'wb') as f:
                pickle.dump((key, outcome), f,
                            protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)      # whole or not at all
            self._prune()
        except OSError:
            pass                       # a read-only cache: memory only

    def _prune(self) -> None:
        files = sorted(self.directory.glob('*.pkl'),
                       key=lambda p: p.stat().st_mtime)
        for old in files[:-self.capacity]:
            try:
                old.unlink()
            except OSError:
                pass
