"""A plan as the core tracks it (no rclpy): its reference trajectory, task
space, feedback and the hold that balances after it.

The planner makes one (tspfl_planner), the controller tracks it
(``balance.PlanLaws``); tspfl_ros.messages converts it to and from
tspfl_msgs/SwingUpPlan.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np

from tspfl_core.tracking import ReferenceTrajectory

#: SwingUpPlan.FEEDBACK_* (test_msgs.py ties them to the message constants)
FEEDBACK_TASK_ACCELERATION = 0
FEEDBACK_JOINT_TORQUE = 1
FEEDBACK_KINDS = {FEEDBACK_TASK_ACCELERATION: 'task_acceleration',
                  FEEDBACK_JOINT_TORQUE: 'joint_torque'}


@dataclass(frozen=True)
class Hold:
    """Balancing after the plan: tau = -gain [q - position; q'] while every
    |q_i - position_i| and |q_i'| stays within ``region`` (robot's joint
    order)."""
    position: np.ndarray          # (n,) rad
    gain: np.ndarray              # (l, 2n) N m/rad, N m s/rad
    period: float                 # s, the control period it was designed for
    region: float                 # rad, rad/s


@dataclass(frozen=True)
class TrackedPlan:
    trajectory: ReferenceTrajectory
    task: str                     # a key of TASK_SPACES
    coordinate_names: Tuple[str, ...]
    coordinate_units: Tuple[str, ...]
    seed: int
    goal_level: int               # the level the planner searched for
    key: tuple                    # identifies the message (see plan_key)
    #: what trajectory.feedback_gains act on: FEEDBACK_TASK_ACCELERATION
    #: (v, gains (k, p, 2n)) or FEEDBACK_JOINT_TORQUE (gains (k, l, 2n))
    feedback_kind: int = FEEDBACK_TASK_ACCELERATION
    hold: Optional[Hold] = None   # balancing after the plan, if it carries one

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def whole_turns(q) -> np.ndarray:
    """2 pi k per joint, k the whole turns of ``q`` (rad): ``q - turns`` is
    in [-pi, pi]. A revolute chain's dynamics, its task spaces and the
    goal levels are the same at q and q - turns."""
    return 2 * np.pi * np.round(np.asarray(q, dtype=float) / (2 * np.pi))


def shifted_by_turns(plan: TrackedPlan, turns) -> TrackedPlan:
    """``plan`` with its joint angles (the trajectory's q and the hold's
    position) moved by ``turns`` (rad, whole turns per joint): a plan made
    from q0 - turns, tracked from q0. The task-space reference stays: its
    angle coordinates are compared with their errors wrapped."""
    turns = np.asarray(turns, dtype=float)
    if not np.any(turns):
        return plan
    traj = replace(plan.trajectory, q=plan.trajectory.q + turns)
    hold = (replace(plan.hold, position=plan.hold.position + turns)
            if plan.hold is not None else None)
    return replace(plan, trajectory=traj, hold=hold)
