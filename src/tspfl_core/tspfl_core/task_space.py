"""Task spaces y = f(q): value, rate, Jacobian J = df/dq and drift J' q'.

Each task space is a small class; add a new one by subclassing
:class:`TaskSpace`, implementing ``compute(robot, q, dq)`` (q, dq already
validated float arrays) and registering it in ``TASK_SPACES``. Callers use
``evaluate(robot, q, dq)``, which validates first. Derivatives are analytic
on top of Pinocchio's kinematics (no finite differences at run time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np
import pinocchio as pin

from tspfl_core.dynamics import check_state
from tspfl_core.model import Robot


def frozen_instance(cls, **fields):
    """An instance of the frozen dataclass ``cls`` from all its fields,
    without its generated ``__init__`` (which sets each field through
    ``object.__setattr__``, ~0.15 us a field): for result objects built on
    every law evaluation. The instance is as frozen as any other; every
    field must be given (tests check the hot-path results are complete).
    """
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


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
        """y, y', J, J'q' at (q, dq); refuses wrong sizes and NaN/inf."""
        q, dq = check_state(robot, q, dq)
        return self.compute(robot, q, dq)

    def compute(self, robot: Robot, q: np.ndarray,
                dq: np.ndarray) -> TaskState:
        """:meth:`evaluate` for inputs already checked (float arrays of
        shape (n,), finite): what a subclass implements."""
        raise NotImplementedError


_ZERO_ACC: Dict[int, np.ndarray] = {}


def _zero_acc(n: int) -> np.ndarray:
    """A read-only q'' = 0 of size n (the drift is the point's acceleration
    at q'' = 0); cached, as this runs on every law evaluation."""
    z = _ZERO_ACC.get(n)
    if z is None:
        z = np.zeros(n)
        z.flags.writeable = False
        _ZERO_ACC[n] = z
    return z


def _planar_point(robot: Robot, q, dq, point: str):
    """A point of the chain in the motion plane, as (s, d): s horizontal (world
    y), d downward (-z). Returns (s, d), (s', d') and the drift (s''0, d''0)
    at q'' = 0 as Python floats, and the world (y, z) rows of the point's
    Jacobian (2 x n): J_s = Jyz[0], J_d = -Jyz[1].
    """
    model, data = robot.model, robot.data
    if point == 'com':
        _, s, z = pin.centerOfMass(model, data, q, dq,
                                   _zero_acc(robot.n)).tolist()
        _, ds, dz = data.vcom[0].tolist()
        _, dds, ddz = data.acom[0].tolist()
        # the kinematics and subtree COMs are current (centerOfMass above)
        Jyz = pin.jacobianCenterOfMass(model, data)[1:]
    elif point == 'tip':
        pin.forwardKinematics(model, data, q, dq, _zero_acc(robot.n))
        frame = robot.tip_frame
        frame_ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        _, s, z = pin.updateFramePlacement(model, data,
                                           frame).translation.tolist()
        _, ds, dz = pin.getFrameVelocity(model, data, frame,
                                         frame_ref).linear.tolist()
        # the classical (not spatial) acceleration is the drift of the point
        # (pinocchio#2141: J-dot from getFrameJacobianTimeVariation differs)
        _, dds, ddz = pin.getFrameClassicalAcceleration(
            model, data, frame, frame_ref).linear.tolist()
        pin.computeJointJacobians(model, data)   # at the q of the FK above
        Jyz = pin.getFrameJacobian(model, data, frame, frame_ref)[1:3]
    else:
        raise ValueError(f'unknown point {point!r}')
    return (s, -z), (ds, -dz), (dds, -ddz), Jyz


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
    condition (5) fails there (docs/design.md, "What the system is like").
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

    @staticmethod
    def min_radius2(robot: Robot) -> float:
        """r^2 (m^2) at or below which the point counts as at the pivot."""
        return (1e-12 * robot.reach) ** 2

    def compute(self, robot, q, dq):
        (s, d), (ds, dd), (dds0, ddd0), Jyz = _planar_point(robot, q, dq,
                                                           self.point)
        r2 = s * s + d * d
        if not r2 > self.min_radius2(robot):
            raise ValueError(f'{self.names}: the {self.point} is at the '
                             f'pivot (r = {math.sqrt(r2):.1e} m), where polar '
                             f'coordinates are undefined')
        r = math.sqrt(r2)
        c = d * ds - s * dd
        e = s * ds + d * dd
        # one row per coordinate: y, y', drift, then the weights of the
        # (y, z) Jacobian rows (one array for all: this runs on every law
        # evaluation)
        rows = []
        for k in self.coords:
            if k == 'angle':
                # J_angle = (d J_s - s J_d) / r^2 with J_s = J_y, J_d = -J_z
                rows.append((math.atan2(s, d), c / r2,
                             (d * dds0 - s * ddd0) / r2
                             - 2.0 * c * e / (r2 * r2),
                             d / r2, s / r2))
            else:
                # (s J_s + d J_d) / r
                rows.append((r, e / r,
                             (s * dds0 + d * ddd0 + ds * ds + dd * dd) / r
                             - e * e / (r2 * r),
                             s / r, -d / r))
        t = np.array(rows)                # (p, 5)
        return frozen_instance(TaskState, y=t[:, 0], dy=t[:, 1],
                               J=t[:, 3:].dot(Jyz), drift=t[:, 2])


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

    def compute(self, robot, q, dq):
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


def task_error(task: TaskSpace, y_d, y) -> np.ndarray:
    """y_d - y with the errors of angle coordinates wrapped to (-pi, pi]."""
    err = np.asarray(y_d, dtype=float) - np.asarray(y, dtype=float)
    periodic = np.array(task.periodic, dtype=bool)
    if periodic.size == err.size:
        err = np.where(periodic, wrap_angle(err), err)
    return err


#: task space name -> (chain point, polar coordinates)
PLANNING_TASKS = {
    'com_polar': ('com', ('angle', 'radius')),
    'theta_com': ('com', ('angle',)),
    'theta_end': ('tip', ('angle',)),
}
TASK_COORD_NAMES = {'com_polar': ('theta_com', 'r_com'),
                    'theta_com': ('theta_com',), 'theta_end': ('theta_end',)}
