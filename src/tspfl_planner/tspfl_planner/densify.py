"""A plan as the controller needs it: dense states, torques and task values.

The search keeps only the knots (one per action, every dT). A controller
tracks between them, so each segment is re-integrated from its knot with the
held torque by RK4 at ``REFINE`` steps per sample, sampled every
``SAMPLE_PERIOD`` s or more often where a joint turns fast; the segment's
last sample is its knot (the two differ by the search's integration error,
which the segment check bounds). y, y', y'' follow from the state (y'' =
J q'' + J' q', with q'' from the dynamics, not the commanded v, which
differs where the torque is held or the pseudo-inverse damped).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from tspfl_core import kernels
from tspfl_core.tracking import ReferenceTrajectory
from tspfl_planner.search import PLANNING_TASKS, TASK_COORD_NAMES, SearchResult


SAMPLE_PERIOD = 0.005   # s, longest time between two samples of a plan
SAMPLE_ANGLE = 0.25     # rad, most a joint turns between two samples
REFINE = 4              # RK4 steps per sample


@dataclass
class Plan:
    """A search result made dense (see the module docstring)."""
    pattern: str
    joint_names: Tuple[str, ...]
    task: str                       # a key of PLANNING_TASKS
    task_names: Tuple[str, ...]
    trajectory: ReferenceTrajectory
    knots: np.ndarray               # (D+1,) indices of the knots in it
    result: SearchResult
    verification: dict = field(default_factory=dict)
    #: what trajectory.feedback_gains act on: 'task_acceleration' (v, the
    #: search's plans) or 'joint_torque' (plans refined to the upright)
    feedback_kind: str = 'task_acceleration'
    hold: Optional[object] = None        # tracked_plan.Hold after the plan
    refinement: Optional[object] = None  # refine.RefineResult it came from

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def densify(robot, result: SearchResult, params=None) -> Plan:
    p = params or kernels.chain_params(robot)
    opts = result.options
    point, coords = PLANNING_TASKS[opts.task]
    qs, dqs, taus, times, knots = [result.q[:1]], [result.dq[:1]], [], \
        [np.zeros(1)], [0]
    for i in range(result.tau.shape[0]):
        span = result.t[i + 1] - result.t[i]
        k = kernels.substep_count(p, result.q[i], result.dq[i],
                                  result.tau[i], duration=span,
                                  substep=SAMPLE_PERIOD,
                                  angle_step=SAMPLE_ANGLE)
        q_seg, dq_seg = kernels.simulate_dense(
            p, result.q[i], result.dq[i], result.tau[i], duration=span,
            substeps=k, refine=REFINE)
        q_seg[-1], dq_seg[-1] = result.q[i + 1], result.dq[i + 1]
        qs.append(q_seg[1:])
        dqs.append(dq_seg[1:])
        taus.append(np.repeat(result.tau[i][None], k, 0))
        times.append(result.t[i] + span * np.arange(1, k + 1) / k)
        knots.append(knots[-1] + k)
    Q, V = np.vstack(qs), np.vstack(dqs)
    t = np.concatenate(times)
    last = result.tau[-1:] if result.tau.size else np.zeros((1, robot.n))
    T = np.vstack(taus + [last]) if taus else last
    ddQ = kernels.forward_dynamics_batch(p, Q, V, T)
    y, dy, J, drift = kernels.point_polar_batch(p, Q, V, point, coords)
    ddy = np.einsum('bpn,bn->bp', J, ddQ) + drift
    return Plan(pattern=robot.pattern, joint_names=tuple(robot.joint_names),
                task=opts.task, task_names=TASK_COORD_NAMES[opts.task],
                trajectory=ReferenceTrajectory(t=t, y=y, dy=dy, ddy=ddy, q=Q,
                                               dq=V, ddq=ddQ, tau=T),
                knots=np.array(knots), result=result)
