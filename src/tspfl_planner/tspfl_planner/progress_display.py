"""Planning progress for people: one updating line in a terminal, plain
lines otherwise (a pipe, a log file). Used by plan_client and the bringup
(no rclpy, no numba).

    display = ProgressDisplay(sys.stdout, prefix='plan_client: ')
    display.update(progress)     # a progress.PlanProgress, any number
    display.finish()             # before printing anything else
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from typing import Callable, Optional, TextIO

from tspfl_planner.progress import PlanProgress

PHASE_LABELS = {'search': 'search', 'refinement': 'refinement',
                'checks': 'checks', 'feedback_design': 'feedback design'}


def _num(x: float, fmt: str) -> str:
    return '-' if x is None or not math.isfinite(x) else format(x, fmt)


def bar(fraction: float, width: int = 20) -> str:
    """'[#####.....]' for a fraction in [0, 1]."""
    filled = int(round(max(0.0, min(1.0, fraction)) * width))
    return '[' + '#' * filled + '.' * (width - filled) + ']'


def describe(p: PlanProgress, *, with_bar: bool = False) -> str:
    """One line: the phase, its count against its total, the elapsed time,
    then the phase's figures (most important first: a terminal line is cut
    at its width)."""
    head = PHASE_LABELS.get(p.phase, p.phase)
    if p.attempt > 1:
        head += f' (attempt {p.attempt})'
    parts = [head]
    fraction = p.fraction
    if with_bar and fraction is not None:
        parts.append(bar(fraction))
    elapsed = f'{p.elapsed:.1f} s'
    if p.phase == 'search':
        total = f'/{p.depth_limit}' if p.depth_limit > 0 else ''
        parts += [f'depth {p.depth}{total}', elapsed,
                  f'off upright {_num(p.goal_distance, ".2f")} rad',
                  f'metric {_num(p.best_metric, ".3f")}',
                  f'{p.children_simulated} children']
    elif p.phase == 'refinement':
        total = f'/{p.iteration_limit}' if p.iteration_limit > 0 else ''
        parts += [f'iteration {p.iteration}{total}', elapsed,
                  f'violation {_num(p.constraint_violation, ".1e")}',
                  f'cost {_num(p.cost, ".4g")}']
    elif p.phase == 'checks':
        # (a refined plan that needed no search has no depth)
        parts += [f'plan of depth {p.depth}' if p.depth else 'the plan',
                  elapsed]
    else:
        parts += [f'LQR along the plan of depth {p.depth}' if p.depth
                  else 'LQR along the plan', elapsed]
    return '  '.join(parts)


class ProgressDisplay:
    """Shows PlanProgress reports on ``stream``.

    On a terminal (``tty``, default: ``stream.isatty()``), one line
    rewritten in place, a bar where the phase has a known total (the depth
    limit, the iteration cap), cut to ``width`` (default: the terminal's
    width). Elsewhere, plain
    lines: the first report, every phase change, and at most one line per
    ``plain_period`` s in between.
    """

    def __init__(self, stream: TextIO = None, *, prefix: str = '',
                 tty: Optional[bool] = None, plain_period: float = 1.0,
                 width: Optional[int] = None,
                 clock: Callable[[], float] = time.monotonic):
        self.stream = stream if stream is not None else sys.stdout
        if tty is None:
            isatty = getattr(self.stream, 'isatty', None)
            tty = bool(isatty and isatty())
        self.tty = tty
        self.prefix = prefix
        self.plain_period = plain_period
        self.width = width          # None: the terminal's
        self.clock = clock
        self._open = False          # a tty line awaiting its newline
        self._last_phase = None
        self._last_line = -math.inf
        self.updates = 0

    def update(self, p: PlanProgress) -> None:
        self.updates += 1
        if self.tty:
            width = self.width or \
                shutil.get_terminal_size((100, 24)).columns - 1
            line = (self.prefix + describe(p, with_bar=True))[:max(width, 20)]
            self.stream.write('\r' + line + '\x1b[K')
            self.stream.flush()
            self._open = True
            return
        now = self.clock()
        if p.phase == self._last_phase and \
                now - self._last_line < self.plain_period:
            return
        self._last_phase, self._last_line = p.phase, now
        self.stream.write(self.prefix + describe(p) + '\n')
        self.stream.flush()

    def finish(self) -> None:
        """End the updating line (call before printing anything else)."""
        if self._open:
            self.stream.write('\n')
            self.stream.flush()
            self._open = False
