"""Fully populated tspfl_msgs samples, shared by the tests and the helper processes.

Every field of every sample holds a non-default value (``unpopulated_fields``
checks that), so a round trip that dropped or zeroed a field would show.
Values are deterministic functions of a seed, so two processes build the
same message independently and can compare what they received.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tspfl_msgs.msg import (ControllerState, PlannerStatistics,
                            PlanVerification, SwingUpPlan, TaskSpacePoint,
                            TaskSpaceTrajectory)
from tspfl_msgs.srv import PlanSwingUp

PATTERN = 'PAAAA'
JOINTS = [f'joint{i + 1}' for i in range(len(PATTERN))]
LIMITS = [0.0 if c == 'P' else 2.0 for c in PATTERN]


def _duration(t: float) -> Duration:
    sec = int(math.floor(t))
    return Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def _values(seed: int, k: int, n: int, scale: float = 1.0) -> list[float]:
    # exact binary fractions, never zero
    return [scale * ((seed % 7) + 1 + 0.125 * (k + 1) + 0.5 * (i + 1)) for i in range(n)]


def make_plan(seed: int = 1, start_position=None,
              balanced: bool = False) -> SwingUpPlan:
    """A plan with every field set; ``balanced``: a goal-level-4 plan
    (joint-torque gains and a hold), else a task-acceleration one."""
    n = len(PATTERN)
    points = []
    task_points = []
    for k in range(3):
        positions = _values(seed, k, n, 0.25)
        if k == 0 and start_position is not None and len(start_position) == n:
            positions = [float(x) for x in start_position]
        effort = [0.0 if c == 'P' else 0.5 + 0.25 * i + 0.125 * k for i, c in enumerate(PATTERN)]
        # effort is exactly 0 on passive joints by design; the rest populated
        points.append(JointTrajectoryPoint(
            positions=positions,
            velocities=_values(seed, k, n, -0.5),
            accelerations=_values(seed, k, n, 2.0),
            effort=effort,
            time_from_start=_duration(1.25 + 0.5 * k)))
        task_points.append(TaskSpacePoint(
            y=_values(seed, k, 2, 0.75),
            y_dot=_values(seed, k, 2, -1.5),
            y_ddot=_values(seed, k, 2, 3.0),
            time_from_start=_duration(1.25 + 0.5 * k)))
    header = Header(stamp=Time(sec=1000 + seed, nanosec=250_000_000), frame_id='pivot')
    l = PATTERN.count('A')
    plan = SwingUpPlan(
        header=header,
        joint_pattern=PATTERN,
        joint_names=list(JOINTS),
        torque_limits=list(LIMITS),
        torque_margin=0.875,
        seed=seed,
        goal_level_requested=SwingUpPlan.GOAL_LEVEL_NO_WHIRL,
        joint_trajectory=JointTrajectory(header=header, joint_names=list(JOINTS), points=points),
        task_space_trajectory=TaskSpaceTrajectory(
            task_space='com_polar',
            coordinate_names=['theta_com', 'r_com'],
            coordinate_units=['rad', 'm'],
            points=task_points),
        # two 2 x 2n gains, held 0.5 s each (the plan is 1 s long)
        feedback_period=0.5,
        feedback_gains=_values(seed, 11, 2 * 2 * 2 * n, 1.5),
        statistics=PlannerStatistics(
            nodes_simulated=1_900_000 + seed,
            nodes_kept_per_depth=[121, 242, 242],
            depth_reached=3,
            step_duration=0.15,
            planning_time=12.5,
            final_goal_error=0.0625,
            final_r_com_ratio=0.9375,
            final_energy_error=-0.25,
            goal_level_reached=SwingUpPlan.GOAL_LEVEL_COM_UPRIGHT,
            joint_winding=_values(seed, 9, n, 0.5),
            max_joint_winding=_values(seed, 10, n, 0.75),
            com_angle_range=3.5,
            refine_warm_start='search',
            refine_iterations=140,
            refine_time=33.5,
            refine_cost=7.25,
            refine_max_defect=1e-10),
        verification=PlanVerification(
            performed=True,
            integration_step=0.001,
            segments_ok=True,
            segment_max_error=1e-6,
            segment_tolerance=1e-4,
            max_torque_ratio=0.875,
            closed_loop_ok=True,
            closed_loop_goal_level=SwingUpPlan.GOAL_LEVEL_COM_UPRIGHT,
            message='closed loop reached level 1, not the requested 2',
            hold_duration=10.0,
            final_deviation=1e-9),
    )
    if balanced:
        # two l x 2n joint-torque gains, and the hold of the upright
        plan.feedback_kind = SwingUpPlan.FEEDBACK_JOINT_TORQUE
        plan.feedback_gains = _values(seed, 11, 2 * l * 2 * n, 1.5)
        plan.hold_position = [math.pi] + [0.0] * (n - 1)
        plan.hold_position[1] = 2 * math.pi
        plan.hold_gain = _values(seed, 13, l * 2 * n, 2.5)
        plan.hold_period = 0.002
        plan.hold_region = 0.3
        plan.goal_level_requested = SwingUpPlan.GOAL_LEVEL_BALANCED
    return plan


def make_request(seed: int = 1) -> PlanSwingUp.Request:
    n = len(PATTERN)
    return PlanSwingUp.Request(
        start_position=_values(seed, 0, n, 0.125),
        start_velocity=_values(seed, 1, n, -0.25),
        max_planning_time=30.5,
        seed=seed,
        goal_level=PlanSwingUp.Request.GOAL_LEVEL_STRAIGHT,
        depth_limit=65,
        actions_per_dim=11,
        nodes_per_depth=242,
        step_duration=0.15,
        pruning_alpha=0.75,
        torque_margin=0.875,
    )


def make_response(request: PlanSwingUp.Request,
                  balanced: bool = False) -> PlanSwingUp.Response:
    """What the trivial test server answers to a valid request (a failure with a plan attached)."""
    plan = make_plan(request.seed, start_position=request.start_position,
                     balanced=balanced)
    return PlanSwingUp.Response(
        success=False,
        error_code=PlanSwingUp.Response.ERROR_CLOSED_LOOP_FAILED,
        message=f'trivial test server: plan for seed {request.seed} attached',
        plan=plan,
        goal_level_reached=plan.statistics.goal_level_reached,
    )


def make_controller_state(seed: int = 1) -> ControllerState:
    n = len(PATTERN)
    return ControllerState(
        header=Header(stamp=Time(sec=7, nanosec=1_000_000), frame_id='pivot'),
        mode=ControllerState.MODE_TRACKING,
        status='tracking plan 2',
        joint_names=list(JOINTS),
        task_coordinate_names=['theta_com', 'r_com'],
        task_coordinate_units=['rad', 'm'],
        plan_time=_duration(2.25),
        replan_count=2,
        replan_attempts=3,
        replan_pending=True,
        plan_feedback=True,
        compute_time=0.000125,
        y_desired=_values(seed, 0, 2),
        y_desired_dot=_values(seed, 1, 2),
        y_desired_ddot=_values(seed, 2, 2),
        position=_values(seed, 3, n),
        velocity=_values(seed, 4, n),
        estimator='ekf',
        estimated_position=_values(seed, 11, n),
        estimated_velocity=_values(seed, 12, n),
        y=_values(seed, 5, 2),
        y_dot=_values(seed, 6, 2),
        y_error=_values(seed, 7, 2, -0.01),
        y_dot_error=_values(seed, 8, 2, -0.02),
        v=_values(seed, 9, 2),
        effort_requested=[0.0] + _values(seed, 10, n - 1),
        effort=[0.0] + [2.0] * (n - 1),
        saturated=[True] * n,
        rank_margin=0.0625,
        rank_threshold=0.001,
    )


def _is_msg(value) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def unpopulated_fields(msg, path: str = '', allowed: frozenset = frozenset()) -> list[str]:
    """Dotted paths of the fields of ``msg`` (recursively) that hold a default value.

    Empty strings and sequences, all-zero (or all-False) arrays and scalars
    equal to a fresh message's count as default. ``allowed`` names fields
    whose default is the meaningful value in this sample (e.g. ``success``).
    """
    missing = []
    fresh = type(msg)()
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        here = f'{path}.{name}' if path else name
        if name in allowed:
            continue
        if _is_msg(value):
            missing += unpopulated_fields(value, here, allowed)
        elif isinstance(value, str):
            if value == '':
                missing.append(here)
        elif hasattr(value, '__len__'):
            if len(value) == 0:
                missing.append(here)
            elif _is_msg(value[0]):
                for i, item in enumerate(value):
                    missing += unpopulated_fields(item, f'{here}[{i}]', allowed)
            elif not any(value):
                missing.append(here)
        elif value == getattr(fresh, name):
            missing.append(here)
    return missing
