"""Tracking a planned trajectory with task-space PFL (pure functions).

    v       = y_d'' + Kd (y_d' - y') + Kp (y_d - y)                 PD on y
    q2''ref = q2_d'' + Kd_j (q2_d' - q2') + Kp_j (q2_d - q2)        null space
    q2''    = Jbar^+ w(v) + (I - Jbar^+ Jbar) q2''ref               Theorem 2

On the plan (q = q_d, q' = q_d') this reproduces the plan's own torque
exactly: Jbar q2_d'' = w(y_d'') holds along the plan, so the null-space term
restores q2_d''. Feedback then acts through the same law. With
``feedforward=True`` the plan's torque is added explicitly instead:
tau = tau_d + [law(v, q2''ref) - law(y_d'', q2_d'')], both at the actual
state, which keeps the plan's torque where the model's terms disagree.
Torques are clipped to the limits (saturation reported).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from tspfl_controller.pfl import (apply_torque_limits, pd_task_acceleration,
                                  pfl_map)
from tspfl_controller.task_space import TaskSpace, task_error
from tspfl_sim.model import Robot

Gain = Union[float, Sequence[float]]


@dataclass(frozen=True)
class TrackingGains:
    kp: Gain = 100.0        # 1/s^2, PD on the task coordinates y
    kd: Gain = 20.0         # 1/s
    kp_joint: float = 100.0  # 1/s^2, null-space PD on actuated joints
    kd_joint: float = 20.0   # 1/s
    feedforward: bool = True   # add the plan's torque explicitly
    damping: float = 1e-4   # damped pseudo-inverse lambda near rank loss
    rank_threshold: float = 1e-6


@dataclass(frozen=True)
class Reference:
    """One sample of a plan: task y, y', y'' (p,), joints q, q', q'' and the
    planned torque tau (n,)."""
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray


@dataclass
class ReferenceTrajectory:
    """A sampled plan to track: times (k,) s; task y, y', y'' (k, p); joints
    q, q', q'' (k, n); torque tau (k, n) held from t[i] to t[i+1]."""
    t: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, time: float) -> Reference:
        """The reference at ``time`` (s): linear interpolation between
        samples (the torque held per segment); before the start the first
        sample; after the end the last pose at rest (hold the final target).
        """
        t = self.t
        if time >= t[-1]:
            zero = np.zeros_like(self.dq[-1])
            return Reference(self.y[-1], np.zeros_like(self.dy[-1]),
                             np.zeros_like(self.ddy[-1]), self.q[-1], zero,
                             zero, self.tau[-1])
        i = int(np.clip(np.searchsorted(t, time, side='right') - 1, 0,
                        len(t) - 2))
        a = min(max((time - t[i]) / (t[i + 1] - t[i]), 0.0), 1.0)

        def lerp(x):
            return (1.0 - a) * x[i] + a * x[i + 1]
        return Reference(lerp(self.y), lerp(self.dy), lerp(self.ddy),
                         lerp(self.q), lerp(self.dq), lerp(self.ddq),
                         self.tau[i])


@dataclass(frozen=True)
class TrackingOutput:
    tau: np.ndarray          # (n,) N m applied (clipped), 0 on passive joints
    tau_unclipped: np.ndarray
    v: np.ndarray            # (p,) commanded task acceleration
    y: np.ndarray            # (p,) measured task coordinates
    dy: np.ndarray
    error: np.ndarray        # (p,) y_d - y (angles wrapped)
    saturated: np.ndarray    # (n,) bool
    sigma_min: float         # smallest singular value of Jbar
    rank_ok: bool


def tracking_control(robot: Robot, task: TaskSpace, q, dq, ref: Reference,
                     gains: TrackingGains = TrackingGains(), *,
                     clip: bool = True) -> TrackingOutput:
    A = robot.actuated
    ddq2_ref = (ref.ddq[A] + gains.kd_joint * (ref.dq[A] - dq[A])
                + gains.kp_joint * (ref.q[A] - q[A]))
    law = pfl_map(robot, q, dq, task, null_space='reference',
                  ddq2_ref=ddq2_ref, damping=gains.damping,
                  rank_threshold=gains.rank_threshold)
    ts = law.task
    v = pd_task_acceleration(task, ts.y, ts.dy, ref.y, ref.dy, ref.ddy,
                             kp=gains.kp, kd=gains.kd)
    tau_a = law.torque(v)
    if gains.feedforward:
        on_plan = pfl_map(robot, q, dq, task, null_space='reference',
                          ddq2_ref=ref.ddq[A], damping=gains.damping,
                          rank_threshold=gains.rank_threshold)
        tau_a = ref.tau[A] + tau_a - on_plan.torque(ref.ddy)
    limits = robot.torque_limits[A]
    clipped, sat = apply_torque_limits(tau_a, limits, clip=clip)
    saturated = np.zeros(robot.n, dtype=bool)
    saturated[A] = sat
    return TrackingOutput(
        tau=robot.full_torque(clipped), tau_unclipped=robot.full_torque(tau_a),
        v=v, y=ts.y, dy=ts.dy, error=task_error(task, ref.y, ts.y),
        saturated=saturated, sigma_min=law.sigma_min, rank_ok=law.rank_ok)

