"""The controller's messages: joint states read into the model's joint
order, and the /controller_state report filled from the core's figures.

No node and no DDS: the node calls these with what it received and what
:class:`tspfl_controller.controller_core.ControllerCore` reported.
"""

from __future__ import annotations

import numpy as np
from tspfl_msgs.msg import ControllerState

from tspfl_ros.stamps import set_stamp


class JointStateOrder:
    """Reads a sensor_msgs/JointState's positions and velocities into the
    model's joint order, whatever order the message names them in (the
    order is worked out once per list of names)."""

    def __init__(self, names):
        self.names = list(names)
        self.index = self.index_names = None    # incoming order -> ours

    def read(self, msg):
        """(q, dq) in our joint order, or raises ValueError saying why."""
        names = msg.name
        if names != self.index_names:
            missing = [n for n in self.names if n not in names]
            if missing:
                raise ValueError(f'joint_states lacks joint(s) {missing}')
            self.index = np.array([names.index(n) for n in self.names])
            self.index_names = list(names)
        if len(msg.position) != len(names) or len(msg.velocity) != len(names):
            raise ValueError(f'joint_states has {len(names)} names, '
                             f'{len(msg.position)} positions and '
                             f'{len(msg.velocity)} velocities')
        return (np.asarray(msg.position, dtype=float)[self.index],
                np.asarray(msg.velocity, dtype=float)[self.index])


class ControllerStateWriter:
    """One tspfl_msgs/ControllerState, built once and refilled from each of
    the core's state reports: every field is set on every fill."""

    def __init__(self, joint_names, estimator: str = 'none'):
        self.msg = ControllerState(joint_names=list(joint_names))
        self.estimator = estimator
        self.n = len(joint_names)
        self.plan = None                # the plan whose names are in msg

    def fill(self, r, rank_threshold: float) -> ControllerState:
        s = self.msg
        set_stamp(s.header.stamp, r.stamp)
        s.mode, s.status = r.mode, r.status
        s.replan_count, s.replan_attempts = r.replans, r.attempts
        s.replan_pending = r.pending
        s.compute_time = r.compute
        s.position, s.velocity = r.q.tolist(), r.dq.tolist()
        s.estimator = self.estimator
        if r.q_est is not None and r.q_est.size == r.q.size:
            s.estimated_position = r.q_est.tolist()
            s.estimated_velocity = r.dq_est.tolist()
        else:
            s.estimated_position, s.estimated_velocity = s.position, \
                s.velocity
        s.effort = r.effort.tolist()
        s.rank_threshold = float(rank_threshold)
        if r.plan is not self.plan:
            self.plan = r.plan
            s.task_coordinate_names = (list(r.plan.coordinate_names)
                                       if r.plan is not None else [])
            s.task_coordinate_units = (list(r.plan.coordinate_units)
                                       if r.plan is not None else [])
        t_ns = max(int(round(r.t_plan * 1e9)), 0) if r.plan is not None else 0
        s.plan_time.sec, s.plan_time.nanosec = divmod(t_ns, 1_000_000_000)
        out, ref = r.out, r.ref
        if out is not None and ref is not None:
            s.y_desired = ref.y.tolist()
            s.y_desired_dot = ref.dy.tolist()
            s.y_desired_ddot = ref.ddy.tolist()
            s.y, s.y_dot = out.y.tolist(), out.dy.tolist()
            s.y_error = out.error.tolist()
            s.y_dot_error = (ref.dy - out.dy).tolist()
            s.v = out.v.tolist()
            s.plan_feedback = out.plan_feedback
            s.effort_requested = out.tau_unclipped.tolist()
            s.saturated = out.saturated.tolist()
            s.rank_margin = float(out.sigma_min)
        else:
            s.y_desired = s.y_desired_dot = s.y_desired_ddot = []
            s.y = s.y_dot = s.y_error = s.y_dot_error = s.v = []
            s.plan_feedback = False
            s.effort_requested = [0.0] * self.n
            s.saturated = [False] * self.n
            s.rank_margin = 0.0
        return s
