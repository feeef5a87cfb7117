"""Task spaces y = f(q): value, rate, Jacobian J = df/dq and drift J' q'.

Each task space is a small class with ``evaluate(robot, q, dq)``; add a new
one by subclassing :class:`TaskSpace` and registering it in ``TASK_SPACES``.
Derivatives are analytic on top of Pinocchio's kinematics (no finite
differences at run time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np
import pinocchio as pin

from tspfl_sim.dynamics import check_state
from tspfl_sim.model import Robot


@dataclass(frozen=True)
class TaskState:
    """y (p,), y' (p,), J (p x n) and the drift J' q' (p,) at one state."""
    y: np.ndarray
    dy: np.ndarray
    J: np.ndarray
    drift: np.ndarray


class TaskSpace:
    """Base class. ``names`` label the coordinates; ``periodic`` marks angles
    (their errors are wrapped to (-pi, pi])."""
    names: Tuple[str, ...] = ()
    periodic: Tuple[bool, ...] = ()

    @property
    def dim(self) -> int:
        return len(self.names)

    def evaluate(self, robot: Robot, q, dq) -> TaskState:
        raise NotImplementedError


def _planar_point(robot: Robot, q, dq, point: str):
    """A point of the chain in the motion plane, as (s, d): s horizontal (world
    y), d downward (-z). Returns p, p', drift p''_0 (at q'' = 0), and J (2 x n).
    """
    model, data = robot.model, robot.data
    if point == 'com':
        pin.centerOfMass(model, data, q, dq, np.zeros(robot.n))
        pos, vel, acc0 = data.com[0], data.vcom[0], data.acom[0]
        J3 = pin.jacobianCenterOfMass(model, data, q)
    elif point == 'tip':
        pin.forwardKinematics(model, data, q, dq, np.zeros(robot.n))
        pin.updateFramePlacements(model, data)
        frame = robot.tip_frame
        frame_ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        pos = data.oMf[frame].translation
        vel = pin.getFrameVelocity(model, data, frame, frame_ref).linear
        # the classical (not spatial) acceleration is the drift of the point
        # (pinocchio#2141: J-dot from getFrameJacobianTimeVariation differs)
        acc0 = pin.getFrameClassicalAcceleration(model, data, frame,
                                                 frame_ref).linear
        J3 = pin.computeFrameJacobian(model, data, q, frame, frame_ref)[:3]
    else:
        raise ValueError(f'unknown point {point!r}')
    flip = np.array([1.0, -1.0])
    p = flip * np.array([pos[1], pos[2]])
    dp = flip * np.array([vel[1], vel[2]])
    ddp0 = flip * np.array([acc0[1], acc0[2]])
    Jp = flip[:, None] * np.array(J3[[1, 2], :])
    return p, dp, ddp0, Jp


class PointPolar(TaskSpace):
    """Polar coordinates of a chain point about the pivot.

    angle = atan2(s, d): 0 hanging below the pivot, +-pi straight above it;
    radius = |p|. ``point`` is ``'com'`` (whole chain's centre of mass) or
    ``'tip'`` (end effector); ``coords`` picks ('angle', 'radius') or one.

    With p = (s, d), r = |p|, c = d s' - s d', e = s s' + d d':
        angle'  = c / r^2                  J_angle  = (d J_s - s J_d) / r^2
        radius' = e / r                    J_radius = (s J_s + d J_d) / r
        angle''  drift = (d s''0 - s d''0) / r^2 - 2 c e / r^4
        radius'' drift = (s s''0 + d d''0 + s'^2 + d'^2) / r - e^2 / r^3
    J_radius vanishes wherever r is maximal (every straight pose): the rank
    condition (5) fails there (CALIBRATION.md).
    """

    def __init__(self, point: str = 'com', coords=('angle', 'radius')):
        if point not in ('com', 'tip'):
            raise ValueError(f"point must be 'com' or 'tip', got {point!r}")
        coords = tuple(coords)
        if not coords or set(coords) - {'angle', 'radius'}:
            raise ValueError(f"coords must be from ('angle', 'radius'), "
                             f'got {coords}')
        self.point = point
        self.coords = coords
        label = 'com' if point == 'com' else 'end'
        self.names = tuple(f'theta_{label}' if c == 'angle' else f'r_{label}'
                           for c in coords)
        self.periodic = tuple(c == 'angle' for c in coords)

    def evaluate(self, robot, q, dq):
        q, dq = check_state(robot, q, dq)
        p, dp, ddp0, Jp = _planar_point(robot, q, dq, self.point)
        (s, d), (ds, dd), (dds0, ddd0) = p, dp, ddp0
        r2 = s * s + d * d
        r = np.sqrt(r2)
        c = d * ds - s * dd
        e = s * ds + d * dd
        rows = {
            'angle': (np.arctan2(s, d), c / r2, (d * Jp[0] - s * Jp[1]) / r2,
                      (d * dds0 - s * ddd0) / r2 - 2.0 * c * e / (r2 * r2)),
            'radius': (r, e / r, (s * Jp[0] + d * Jp[1]) / r,
                       (s * dds0 + d * ddd0 + ds * ds + dd * dd) / r
                       - e * e / (r2 * r)),
        }
        y, dy, J, drift = zip(*(rows[k] for k in self.coords))
        return TaskState(np.array(y), np.array(dy), np.array(J),
                         np.array(drift))


class JointCoordinates(TaskSpace):
    """y = q[which], 'actuated' (collocated, y = q2) or 'passive'
    (non-collocated, y = q1). J is a selection matrix; the drift is zero."""

    def __init__(self, which: str = 'actuated'):
        if which not in ('actuated', 'passive'):
            raise ValueError(f"which must be 'actuated' or 'passive', "
                             f'got {which!r}')
        self.which = which
        self._names = None

    def _indices(self, robot):
        return robot.actuated if self.which == 'actuated' else robot.passive

    def names_for(self, robot) -> Tuple[str, ...]:
        return tuple(robot.joint_names[i] for i in self._indices(robot))

    def evaluate(self, robot, q, dq):
        q, dq = check_state(robot, q, dq)
        idx = self._indices(robot)
        if idx.size == 0:
            raise ValueError(f'{robot.pattern} has no {self.which} joints')
        self.names = self.names_for(robot)
        self.periodic = (True,) * idx.size
        J = np.eye(robot.n)[idx]
        return TaskState(q[idx].copy(), dq[idx].copy(), J, np.zeros(idx.size))


#: Task spaces by name (the names used in parameters and plan messages).
TASK_SPACES: Dict[str, callable] = {
    'com_polar': lambda: PointPolar('com', ('angle', 'radius')),
    'theta_com': lambda: PointPolar('com', ('angle',)),
    'theta_end': lambda: PointPolar('tip', ('angle',)),
    'end_polar': lambda: PointPolar('tip', ('angle', 'radius')),
    'collocated': lambda: JointCoordinates('actuated'),
    'noncollocated': lambda: JointCoordinates('passive'),
}


def make_task_space(name: str) -> TaskSpace:
    try:
        return TASK_SPACES[name]()
    except KeyError:
        raise ValueError(f'task_space: unknown {name!r}; choose from '
                         f'{sorted(TASK_SPACES)}') from None


def wrap_angle(x):
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(x), 2.0 * np.pi)
