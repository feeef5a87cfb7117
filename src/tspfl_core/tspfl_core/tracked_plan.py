"""A plan as the core tracks it (no rclpy): its reference trajectory, task
space, feedback and the hold that balances after it.

The planner makes one (tspfl_planner), the controller tracks it
(``balance.PlanLaws``); tspfl_ros.messages converts it to and from
tspfl_msgs/SwingUpPlan.
"""

from __future__ import annotations

from dataclasses import dataclass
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
