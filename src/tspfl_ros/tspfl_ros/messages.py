"""tspfl_msgs/SwingUpPlan <-> the core's plans (no rclpy).

The planner writes a plan with :func:`plan_to_msg`;
:func:`reference_from_msg` reads it back into a
:class:`~tspfl_core.tracking.ReferenceTrajectory` (times in s from the
plan's start; joints in the robot's order) and checks it against the robot
the controller was configured with. Anything inconsistent raises
:class:`PlanError` naming the field.

A plan's feedback gains act on the task acceleration (FEEDBACK_TASK_
ACCELERATION, (k, p, 2n)) or on the actuated torques (FEEDBACK_JOINT_TORQUE,
(k, l, 2n)); a plan that ends at the upright also carries the hold that
balances there after it (hold_position, hold_gain, hold_period,
hold_region: :class:`Hold`). :func:`fill_feedback` and :func:`fill_hold`
write those fields into a message from numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from trajectory_msgs.msg import JointTrajectoryPoint
from tspfl_msgs.msg import (PlannerStatistics, PlanVerification, SwingUpPlan,
                            TaskSpacePoint)

from tspfl_core import kernels
from tspfl_core.goals import com_angle_range
from tspfl_core.model import Robot
from tspfl_core.task_space import TASK_SPACES, PointPolar, make_task_space
from tspfl_core.task_space import PLANNING_TASKS
from tspfl_core.tracked_plan import (FEEDBACK_JOINT_TORQUE, FEEDBACK_KINDS,
                                     FEEDBACK_TASK_ACCELERATION, Hold,
                                     TrackedPlan)
from tspfl_core.tracking import ReferenceTrajectory, feedback_gain_count
from tspfl_ros.stamps import duration_of, seconds_of


class PlanError(ValueError):
    """A plan message that cannot be tracked by this robot; says why."""


def plan_key(msg) -> tuple:
    """What tells two plan messages apart: stamp, seed, planning time, size.

    (Stamps alone are not enough: under use_sim_time in lockstep two plans
    can be made at the same sim time.)
    """
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, int(msg.seed),
            float(msg.statistics.planning_time),
            len(msg.joint_trajectory.points))


#: the most points (knots of joint_trajectory, and as many of
#: task_space_trajectory) a plan may have: 100 s at the planner's 1 ms
MAX_PLAN_POINTS = 100_000
#: the most feedback gains a plan may carry (one per feedback_period)
MAX_FEEDBACK_GAINS = 100_000
#: the most joints or task coordinates of a plan
MAX_PLAN_WIDTH = 64


class Ragged:
    """Rows of a plan field that are not all one width: the first point
    whose width differs from point 0's."""

    def __init__(self, point: int, width: int):
        self.point, self.width = point, width


@dataclass
class PlanArrays:
    """The fields of a SwingUpPlan that :func:`tracked_from_arrays` reads,
    as arrays, unchecked: what :func:`arrays_from_msg` takes from a message
    and a serialized-plan reader from its bytes. ``joint`` maps positions,
    velocities, accelerations and effort, ``task`` y, y_dot and y_ddot to
    (k, width) arrays in the plan's order (or :class:`Ragged`)."""
    joint_pattern: str
    joint_names: list
    task_space: str
    coordinate_names: tuple
    coordinate_units: tuple
    t: np.ndarray
    t_task: np.ndarray
    joint: dict
    task: dict
    feedback_kind: int
    feedback_gains: np.ndarray
    feedback_period: float
    hold_position: np.ndarray
    hold_gain: np.ndarray
    hold_period: float
    hold_region: float
    seed: int
    goal_level: int
    key: tuple


def rows_of(rows) -> object:
    """(k, width) float array of equally long rows, or :class:`Ragged`."""
    rows = list(rows)
    width = len(rows[0]) if rows else 0
    for i, r in enumerate(rows):
        if len(r) != width:
            return Ragged(i, len(r))
    if width == 0 or not rows:
        return np.zeros((len(rows), width))
    return np.array([list(r) for r in rows], dtype=float).reshape(-1, width)


def _rows(rows, field: str, width: int, what: str) -> np.ndarray:
    if isinstance(rows, Ragged) or rows.shape[1] != width:
        i, got = ((rows.point, rows.width) if isinstance(rows, Ragged)
                  else (0, rows.shape[1]))
        raise PlanError(f'{what}.{field}: point {i} has {got} values, '
                        f'expected {width}')
    if not np.all(np.isfinite(rows)):
        raise PlanError(f'{what}.{field}: holds NaN or inf')
    return rows


def _finite(name: str, x) -> float:
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise PlanError(f'{name}: not a number: {x!r}') from None
    return x


def _feedback(msg, rows: int, n: int, order, duration: float,
              what: str = 'p'):
    """(gains (k, rows, 2n) in the robot's joint order, period s), or (None,
    0.0) for a plan without feedback. k must cover the plan: one gain per
    period of its ``duration`` (s). ``what`` names the row count."""
    K = np.asarray(msg.feedback_gains, dtype=float)
    period = _finite('feedback_period', msg.feedback_period)
    if K.size == 0:
        return None, 0.0
    if not (math.isfinite(period) and period > 0.0):
        raise PlanError(f'feedback_period: must be > 0 with feedback_gains, '
                        f'got {period}')
    if duration / period > MAX_FEEDBACK_GAINS:
        raise PlanError(f'feedback_period: {period:g} s would need more than '
                        f'{MAX_FEEDBACK_GAINS} gains for the {duration:.3f} s '
                        f'plan')
    if rows == 0 or K.size % (rows * 2 * n):
        raise PlanError(f'feedback_gains: {K.size} values are not a whole '
                        f'number of {rows} x {2 * n} gains ({what} = '
                        f'{rows})')
    if not np.all(np.isfinite(K)):
        raise PlanError('feedback_gains: holds NaN or inf')
    K = K.reshape(-1, rows, 2 * n)
    need = feedback_gain_count(duration, period)
    if K.shape[0] != need:
        raise PlanError(f'feedback_gains: {K.shape[0]} gains of '
                        f'{period} s, but the {duration:.3f} s plan needs '
                        f'{need}')
    cols = list(order) + [n + i for i in order]
    return K[:, :, cols], period


def _hold(msg, robot: Robot, order) -> Optional[Hold]:
    """The plan's hold in the robot's joint order, or None (all its fields
    empty and 0)."""
    n, l = robot.n, robot.actuated.size
    position = np.asarray(msg.hold_position, dtype=float)
    gain = np.asarray(msg.hold_gain, dtype=float)
    period = _finite('hold_period', msg.hold_period)
    region = _finite('hold_region', msg.hold_region)
    if gain.size == 0:
        for name, empty in (('hold_position', position.size == 0),
                            ('hold_period', period == 0.0),
                            ('hold_region', region == 0.0)):
            if not empty:
                raise PlanError(f'{name}: set, but the plan has no '
                                f'hold_gain')
        return None
    if position.size == 0:
        raise PlanError('hold_position: missing (the plan has a hold_gain)')
    if position.size != n:
        raise PlanError(f'hold_position: {position.size} values, expected '
                        f'{n}')
    if not np.all(np.isfinite(position)):
        raise PlanError('hold_position: holds NaN or inf')
    if gain.size != l * 2 * n:
        raise PlanError(f'hold_gain: {gain.size} values, expected {l} x '
                        f'{2 * n} = {l * 2 * n}')
    if not np.all(np.isfinite(gain)):
        raise PlanError('hold_gain: holds NaN or inf')
    if not (math.isfinite(period) and period > 0.0):
        raise PlanError(f'hold_period: must be > 0 with a hold_gain, got '
                        f'{period}')
    if not (math.isfinite(region) and region > 0.0):
        raise PlanError(f'hold_region: must be > 0 with a hold_gain, got '
                        f'{region}')
    cols = list(order) + [n + i for i in order]
    return Hold(position=position[list(order)],
                gain=gain.reshape(l, 2 * n)[:, cols], period=period,
                region=region)


def arrays_from_msg(msg) -> PlanArrays:
    """The fields :func:`tracked_from_arrays` reads, from a SwingUpPlan
    message; refuses a plan of more than MAX_PLAN_POINTS points."""
    jt, ts = msg.joint_trajectory, msg.task_space_trajectory
    for what, points in (('joint_trajectory', jt.points),
                         ('task_space_trajectory', ts.points)):
        if len(points) > MAX_PLAN_POINTS:
            raise PlanError(f'{what}: {len(points)} points, more than the '
                            f'{MAX_PLAN_POINTS} a plan may have')
    return PlanArrays(
        joint_pattern=msg.joint_pattern,
        joint_names=list(jt.joint_names) or list(msg.joint_names),
        task_space=ts.task_space,
        coordinate_names=tuple(ts.coordinate_names),
        coordinate_units=tuple(ts.coordinate_units),
        t=np.array([seconds_of(p.time_from_start) for p in jt.points]),
        t_task=np.array([seconds_of(p.time_from_start) for p in ts.points]),
        joint={f: rows_of(getattr(p, f) for p in jt.points)
               for f in ('positions', 'velocities', 'accelerations',
                         'effort')},
        task={f: rows_of(getattr(p, f) for p in ts.points)
              for f in ('y', 'y_dot', 'y_ddot')},
        feedback_kind=int(msg.feedback_kind),
        feedback_gains=np.asarray(msg.feedback_gains, dtype=float),
        feedback_period=msg.feedback_period,
        hold_position=np.asarray(msg.hold_position, dtype=float),
        hold_gain=np.asarray(msg.hold_gain, dtype=float),
        hold_period=msg.hold_period, hold_region=msg.hold_region,
        seed=int(msg.seed), goal_level=int(msg.goal_level_requested),
        key=plan_key(msg))


def reference_from_msg(robot: Robot, msg) -> TrackedPlan:
    """The plan as a ReferenceTrajectory in the robot's joint order."""
    return tracked_from_arrays(robot, arrays_from_msg(msg))


def tracked_from_arrays(robot: Robot, a: PlanArrays) -> TrackedPlan:
    """The plan of ``a`` checked against ``robot``, as a TrackedPlan in the
    robot's joint order; raises PlanError naming the field."""
    if a.joint_pattern.upper() != robot.pattern:
        raise PlanError(f'joint_pattern: the plan is for '
                        f'{a.joint_pattern!r}, this robot is '
                        f'{robot.pattern!r}')
    names = list(a.joint_names)
    if sorted(names) != sorted(robot.joint_names):
        raise PlanError(f'joint_names: {names} are not the joints '
                        f'{list(robot.joint_names)}')
    order = [names.index(name) for name in robot.joint_names]
    if a.task_space not in TASK_SPACES:
        raise PlanError(f'task_space_trajectory.task_space: unknown '
                        f'{a.task_space!r}; known: {sorted(TASK_SPACES)}')
    t, t_task = np.asarray(a.t, dtype=float), np.asarray(a.t_task, float)
    if not t.size:
        raise PlanError('joint_trajectory: no points')
    if t.size > MAX_PLAN_POINTS:
        raise PlanError(f'joint_trajectory: {t.size} points, more than the '
                        f'{MAX_PLAN_POINTS} a plan may have')
    if t_task.size != t.size:
        raise PlanError(f'task_space_trajectory: {t_task.size} points '
                        f'but joint_trajectory has {t.size}')
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise PlanError('joint_trajectory: time_from_start must increase')
    if np.max(np.abs(t - t_task)) > 1e-9:
        raise PlanError('task_space_trajectory: its times differ from '
                        'joint_trajectory')
    n = robot.n
    cols = {f: _rows(a.joint[f], f, n, 'joint_trajectory')[:, order]
            for f in ('positions', 'velocities', 'accelerations', 'effort')}
    p = len(a.coordinate_names)
    task = make_task_space(a.task_space)
    dim = (task.dim if isinstance(task, PointPolar)
           else len(task.names_for(robot)))
    if dim == 0:
        raise PlanError(f'task_space_trajectory.task_space: '
                        f'{a.task_space} has no coordinates on '
                        f'{robot.pattern}')
    if dim != p:
        raise PlanError(f'task_space_trajectory.coordinate_names: '
                        f'{a.task_space} has {dim} coordinates, the '
                        f'plan names {p}')
    task_rows = {f: _rows(a.task[f], f, p, 'task_space_trajectory')
                 for f in ('y', 'y_dot', 'y_ddot')}
    tau = cols['effort']
    if np.any(tau[:, robot.passive] != 0.0):
        raise PlanError('joint_trajectory.effort: non-zero torque on a '
                        'passive joint')
    if t.size == 1:       # a single point: hold it (at() needs two samples)
        t = np.array([0.0, 1e-9])
        cols = {k: np.repeat(v, 2, 0) for k, v in cols.items()}
        task_rows = {k: np.repeat(v, 2, 0) for k, v in task_rows.items()}
    kind = int(a.feedback_kind)
    if kind not in FEEDBACK_KINDS:
        raise PlanError(f'feedback_kind: unknown {kind}; known: '
                        f'{sorted(FEEDBACK_KINDS)} (FEEDBACK_TASK_'
                        f'ACCELERATION, FEEDBACK_JOINT_TORQUE)')
    if kind == FEEDBACK_JOINT_TORQUE:
        gains, period = _feedback(a, robot.actuated.size, n, order,
                                  float(t[-1] - t[0]), 'l')
        if gains is None:
            raise PlanError('feedback_gains: FEEDBACK_JOINT_TORQUE plans '
                            'need their gains (there is no task-space PD to '
                            'fall back on)')
    else:
        gains, period = _feedback(a, p, n, order, float(t[-1] - t[0]))
    hold = _hold(a, robot, order)
    traj = ReferenceTrajectory(
        t=t - t[0], y=task_rows['y'], dy=task_rows['y_dot'],
        ddy=task_rows['y_ddot'], q=cols['positions'], dq=cols['velocities'],
        ddq=cols['accelerations'], tau=cols['effort'],
        feedback_gains=gains, feedback_period=period)
    return TrackedPlan(trajectory=traj, task=a.task_space,
                       coordinate_names=tuple(a.coordinate_names),
                       coordinate_units=tuple(a.coordinate_units),
                       seed=int(a.seed), goal_level=int(a.goal_level),
                       key=a.key, feedback_kind=kind, hold=hold)


def _array(name: str, x, shape) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != tuple(shape) and a.size == int(np.prod(shape)) \
            and a.ndim == 1:
        a = a.reshape(shape)
    if a.shape != tuple(shape):
        raise ValueError(f'{name}: need shape {tuple(shape)}, got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: holds NaN or inf')
    return a


def _pattern_sizes(msg) -> Tuple[int, int]:
    pattern = msg.joint_pattern.upper()
    if not pattern or set(pattern) - {'P', 'A'}:
        raise ValueError(f'joint_pattern: set it before the gains (got '
                         f'{msg.joint_pattern!r})')
    return len(pattern), pattern.count('A')


def fill_feedback(msg, kind: int, gains, period: float) -> None:
    """Write feedback_kind, feedback_gains and feedback_period into the
    SwingUpPlan ``msg`` (its joint_pattern set; joints in its joint order,
    the pattern's, as plan_to_msg writes them): ``gains`` (k, p, 2n) for
    FEEDBACK_TASK_ACCELERATION, (k, l, 2n) for FEEDBACK_JOINT_TORQUE, gain
    i held from i * ``period`` s. Raises ValueError for a malformed
    argument, naming it."""
    import array
    n, l = _pattern_sizes(msg)
    if kind not in FEEDBACK_KINDS:
        raise ValueError(f'feedback_kind: unknown {kind!r}; known: '
                         f'{sorted(FEEDBACK_KINDS)}')
    K = np.asarray(gains, dtype=float)
    if K.ndim != 3 or K.shape[2] != 2 * n or K.shape[0] == 0 or (
            kind == FEEDBACK_JOINT_TORQUE and K.shape[1] != l):
        rows = 'l' if kind == FEEDBACK_JOINT_TORQUE else 'p'
        raise ValueError(f'feedback_gains: need shape (k, {rows}, {2 * n}) '
                         f'with k >= 1' + (f', l = {l}' if rows == 'l'
                                           else '') + f', got {K.shape}')
    if not np.all(np.isfinite(K)):
        raise ValueError('feedback_gains: holds NaN or inf')
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f'feedback_period: must be > 0, got {period}')
    msg.feedback_kind = int(kind)
    msg.feedback_period = float(period)
    msg.feedback_gains = array.array('d', K.ravel())


def fill_hold(msg, position, gain, period: float, region: float) -> None:
    """Write hold_position (n), hold_gain ((l, 2n) row-major), hold_period
    and hold_region into the SwingUpPlan ``msg`` (its joint_pattern set;
    joints in its joint order). Raises ValueError for a malformed argument,
    naming it."""
    import array
    n, l = _pattern_sizes(msg)
    position = _array('hold_position', position, (n,))
    gain = _array('hold_gain', gain, (l, 2 * n))
    for name, x in (('hold_period', period), ('hold_region', region)):
        if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
            raise ValueError(f'{name}: must be finite and > 0, got {x!r}')
    msg.hold_position = array.array('d', position)
    msg.hold_gain = array.array('d', gain.ravel())
    msg.hold_period = float(period)
    msg.hold_region = float(region)


# --- the planner's result -> SwingUpPlan ---------------------------------------

UNITS = {'angle': 'rad', 'radius': 'm'}


def plan_to_msg(robot, outcome, *, seed: int, header,
                verify_step: float, segment_tolerance: float) -> SwingUpPlan:
    plan = outcome.plan
    res = plan.result
    opts = res.options
    tr = plan.trajectory
    msg = SwingUpPlan()
    msg.header = header
    msg.joint_pattern = robot.pattern
    msg.joint_names = list(robot.joint_names)
    msg.torque_limits = robot.torque_limits.tolist()
    msg.torque_margin = float(opts.torque_margin)
    msg.seed = int(seed)
    msg.goal_level_requested = int(opts.goal.level)
    jt = msg.joint_trajectory
    jt.header = header
    jt.joint_names = list(robot.joint_names)
    ts = msg.task_space_trajectory
    ts.task_space = plan.task
    ts.coordinate_names = list(plan.task_names)
    ts.coordinate_units = [UNITS[c] for c in PLANNING_TASKS[plan.task][1]]
    for k in range(tr.t.size):
        stamp = duration_of(tr.t[k])
        jt.points.append(JointTrajectoryPoint(
            positions=tr.q[k].tolist(), velocities=tr.dq[k].tolist(),
            accelerations=tr.ddq[k].tolist(), effort=tr.tau[k].tolist(),
            time_from_start=stamp))
        ts.points.append(TaskSpacePoint(
            y=tr.y[k].tolist(), y_dot=tr.dy[k].tolist(),
            y_ddot=tr.ddy[k].tolist(), time_from_start=stamp))
    if tr.feedback_gains is not None:
        fill_feedback(msg, SwingUpPlan.FEEDBACK_JOINT_TORQUE
                      if plan.feedback_kind == 'joint_torque'
                      else SwingUpPlan.FEEDBACK_TASK_ACCELERATION,
                      tr.feedback_gains, float(tr.feedback_period))
    if plan.hold is not None:
        h = plan.hold
        fill_hold(msg, h.position, h.gain, h.period, h.region)
    p = kernels.chain_params(robot)
    yq, _, _, _ = kernels.point_polar_batch(p, res.q[-1:], res.dq[-1:], 'com',
                                            ('angle', 'radius'))
    energy = kernels.energy_batch(p, res.q[-1:], res.dq[-1:])[0]
    msg.statistics = PlannerStatistics(
        nodes_simulated=int(res.stats.children_simulated),
        nodes_kept_per_depth=[int(x) for x in res.stats.nodes_per_depth],
        depth_reached=int(res.stats.depth_reached),
        step_duration=float(opts.step_duration),
        planning_time=float(outcome.planning_time),
        final_goal_error=float(res.goal_error),
        final_r_com_ratio=float(yq[0, 1] / robot.straight_com_radius()),
        final_energy_error=float(energy - kernels.upright_energy(p)),
        goal_level_reached=int(res.level),
        joint_winding=res.q[-1].tolist(),
        max_joint_winding=np.max(np.abs(tr.q), axis=0).tolist(),
        com_angle_range=com_angle_range(robot, tr.q))
    ref = plan.refinement
    if ref is not None:
        st = msg.statistics
        st.refine_warm_start = ref.warm_start
        st.refine_iterations = int(ref.iterations)
        st.refine_time = float(ref.time)
        if ref.final is not None:
            st.refine_cost = float(ref.final.cost)
            st.refine_max_defect = float(ref.final.max_defect)
    v = PlanVerification(integration_step=float(verify_step),
                         segment_tolerance=float(segment_tolerance))
    seg, cl = outcome.segments, outcome.closed_loop
    v.performed = seg is not None
    if seg is not None:
        v.segments_ok = bool(seg.ok)
        v.segment_max_error = float(seg.max_error)
        lim = robot.torque_limits[robot.actuated]
        v.max_torque_ratio = float(np.max(np.abs(res.tau[:, robot.actuated])
                                          / lim)) if res.tau.size else 0.0
    if cl is not None:
        v.closed_loop_ok = bool(cl.level >= opts.goal.level)
        v.closed_loop_goal_level = int(cl.level)
        v.hold_duration = float(getattr(cl, 'hold_duration', 0.0))
        v.final_deviation = float(getattr(cl, 'final_deviation', 0.0))
    v.message = '' if outcome.success else outcome.message
    msg.verification = v
    return msg
