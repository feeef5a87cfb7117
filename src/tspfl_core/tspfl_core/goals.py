"""Swing-up goal levels, and how far a chain is from each (plain numpy).

Level 1 (COM upright): theta_com within ``theta_tolerance`` of vertical and
    r_com at least ``radius_fraction`` of its straight-chain value (a crumpled
    chain holding its COM just above the pivot does not count).
Level 2 (no whirl): level 1, and along the whole path every relative joint
    i >= 2 stayed within +-pi on the unwound angle and the base joint within
    +-2 pi: no link has whirled a full turn.
Level 3 (straight and slow): level 2, and now |q_i| < ``straight_tolerance``
    for i >= 2 and every |q_i'| < ``speed_tolerance``.
Level 4 (balanced): level 3, and at the upright straight equilibrium at
    rest: every absolute link angle within ``balance_angle_tolerance`` of
    pi (mod 2 pi) and every absolute rate below ``balance_rate_tolerance``.
    The search does not aim at it; the refinement (refine.py) does, and
    the controller holds the chain there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# angles to (-pi, pi]: the task spaces' own helper
from tspfl_core.chain import chain_params
from tspfl_core.task_space import wrap_angle as wrap  # noqa: F401

LEVEL_NONE, LEVEL_COM_UPRIGHT, LEVEL_NO_WHIRL, LEVEL_STRAIGHT = 0, 1, 2, 3
LEVEL_BALANCED = 4
LEVEL_NAMES = {0: 'none', 1: 'com upright', 2: 'no whirl',
               3: 'straight and slow', 4: 'balanced'}


@dataclass(frozen=True)
class GoalSpec:
    level: int = LEVEL_COM_UPRIGHT
    theta_tolerance: float = 0.1     # rad, |theta_com - pi|
    radius_fraction: float = 0.8     # of the straight chain's r_com
    straight_tolerance: float = 0.3  # rad, |q_i| for i >= 2 (level 3)
    speed_tolerance: float = 1.0     # rad/s, every |q_i'| (level 3)
    balance_angle_tolerance: float = 0.01  # rad, |theta_i - pi| (level 4)
    balance_rate_tolerance: float = 0.05   # rad/s, |theta_i'| (level 4)

    def validate(self):
        if self.level not in (1, 2, 3, 4):
            raise ValueError(f'goal_level: must be 1, 2, 3 or 4, got '
                             f'{self.level}')
        for name in ('theta_tolerance', 'radius_fraction',
                     'straight_tolerance', 'speed_tolerance',
                     'balance_angle_tolerance', 'balance_rate_tolerance'):
            x = getattr(self, name)
            if not (np.isfinite(x) and x > 0):
                raise ValueError(f'{name}: must be positive, got {x}')


def whirl_bounds(n: int):
    """(lower, upper) joint bounds (rad) that level 2 allows along a path."""
    upper = np.full(n, np.pi)
    upper[0] = 2.0 * np.pi
    return -upper, upper


def goal_levels(goal: GoalSpec, theta_com, r_com, r_straight, q, dq, winding):
    """The level (B,) int reached by B states.

    theta_com, r_com: (B,); q, dq: (B, n); winding: (B, n) the largest |q_i|
    seen along each state's path (rad).
    """
    theta_err = np.abs(wrap(np.asarray(theta_com) - np.pi))
    level1 = (theta_err < goal.theta_tolerance) & (
        np.asarray(r_com) >= goal.radius_fraction * r_straight)
    _, hi = whirl_bounds(q.shape[1])
    level2 = level1 & np.all(winding <= hi, axis=1)
    level3 = (level2
              & np.all(np.abs(q[:, 1:]) < goal.straight_tolerance, axis=1)
              & np.all(np.abs(dq) < goal.speed_tolerance, axis=1))
    theta = np.cumsum(q, axis=1)
    level4 = (level3
              & np.all(np.abs(wrap(theta - np.pi))
                       < goal.balance_angle_tolerance, axis=1)
              & np.all(np.abs(np.cumsum(dq, axis=1))
                       < goal.balance_rate_tolerance, axis=1))
    return level1.astype(int) + level2 + level3 + level4


def upright_deviation(q):
    """Largest |theta_i - pi| (wrapped) over the absolute link angles, rad:
    a float for one state q (n,), an array (k,) for states q (k, n)."""
    th = np.cumsum(np.asarray(q, dtype=float), axis=-1)
    if th.shape[-1] == 0:
        return np.zeros(th.shape[:-1]) if th.ndim > 1 else 0.0
    d = np.max(np.abs(wrap(th - np.pi)), axis=-1)
    return float(d) if d.ndim == 0 else d


def com_angle_range(robot: Robot, q) -> float:
    """Range of the unwound theta_com over the joint angles q (k, n), rad:
    2 pi or more means the COM circled the pivot."""
    if len(q) == 0:
        return 0.0
    w = chain_params(robot).com_weights
    theta = np.cumsum(q, axis=1)
    angle = np.unwrap(np.arctan2(np.sin(theta) @ w, np.cos(theta) @ w))
    return float(angle.max() - angle.min())
