"""The controller node's parameters (besides robot.*), as one schema (no
rclpy), and what they make: the core's settings, the tracking gains and the
re-plan settings.

Writable ones (``read_only=False``) are applied at run time
(``parameters.watch``): the gains to the plan tracked (its law rebuilt)
and to later ones, the thresholds and periods from the next control step.
"""

from __future__ import annotations

from typing import Any, Dict

from tspfl_controller.controller_core import HOLD_REGIONS, CoreSettings
from tspfl_core.estimation import ESTIMATORS, EstimatorSettings
from tspfl_controller.plan_relay import PARAM as RELAY_PARAM
from tspfl_controller.supervision import ReplanSettings
from tspfl_core.tracking import TrackingGains
from tspfl_ros.parameters import Param

_G = TrackingGains()
_R = ReplanSettings()
_E = EstimatorSettings()
_C = CoreSettings()

PARAMETERS = [
    Param('control_period', 0.002,
          's of sim time: the law is recomputed when the joint-state stamp '
          'advanced this much; states in between are answered with the '
          'held command', low=1e-6, high=1.0),
    Param('auto_start', True, 'start tracking a plan as soon as it arrives '
          'on /plan (else wait for ~/start)', read_only=False),
    Param('joint_state_timeout', 0.5, 's of wall time without /joint_states '
          'after which the controller commands zero torque', low=1e-3,
          high=3600.0, read_only=False),
    Param('state_period', 0.01, 's of sim time between /controller_state '
          'messages (0 = every control cycle); a change of mode is always '
          'published', low=0.0, high=3600.0, read_only=False),
    Param('target_period', 0.04, 's of sim time between /task_target '
          'messages (0 = none)', low=0.0, high=3600.0, read_only=False),
    Param('gains.kp', [float(_G.kp)], '1/s^2, PD on the task coordinates y: '
          'one value or one per coordinate', low=0.0, read_only=False),
    Param('gains.kd', [float(_G.kd)], '1/s, PD on y: one or one per '
          'coordinate', low=0.0, read_only=False),
    Param('gains.kp_joint', float(_G.kp_joint), '1/s^2, null-space PD '
          "toward the plan's actuated joints (Theorem 2)", low=0.0,
          read_only=False),
    Param('gains.kd_joint', float(_G.kd_joint), '1/s, null-space PD toward '
          "the plan's actuated joints", low=0.0, read_only=False),
    Param('gains.feedforward', bool(_G.feedforward), "add the plan's torque "
          'as feed-forward', read_only=False),
    Param('gains.plan_feedback', bool(_G.plan_feedback), 'along a plan that '
          'carries feedback gains (a time-varying LQR the planner '
          'designed), use them for v instead of PD on y', read_only=False),
    Param('gains.damping', float(_G.damping), 'lambda of the damped '
          'pseudo-inverse of Jbar near rank loss (units of Jbar)', low=0.0,
          read_only=False),
    Param('gains.rank_threshold', float(_G.rank_threshold), 'units of Jbar: '
          'sigma_min(Jbar) below this counts as rank loss', low=0.0,
          read_only=False),
    Param('safety.rank_grace', 0.1, 's of sim time (and as many control '
          'cycles) Jbar may stay rank-degenerate (damped law) before zero '
          'torque', low=0.0, high=3600.0, read_only=False),
    Param('replan.enabled', bool(_R.enabled), 're-plan from the actual '
          'state when tracking fails', read_only=False),
    Param('replan.error_threshold', [float(x) for x in _R.error_threshold],
          'per task coordinate (rad, m): re-plan when |y_d - y| stays above '
          'it for replan.error_duration; one value or one per coordinate; '
          '0 = never', low=0.0, read_only=False),
    Param('replan.error_duration', float(_R.error_duration), 's of sim time '
          'the error must stay above its threshold', low=0.0,
          read_only=False),
    Param('replan.saturation_fraction', float(_R.saturation_fraction),
          'share of the control cycles within replan.window with a clipped '
          'torque that triggers a re-plan, in [0, 1] (> 1: never)', low=0.0,
          read_only=False),
    Param('replan.window', float(_R.window), 's of sim time over which '
          'saturation is counted', low=0.0, read_only=False),
    Param('replan.min_interval', float(_R.min_interval), 's of sim time '
          'between two re-plan requests', low=0.0, read_only=False),
    Param('replan.max_attempts', int(_R.max_attempts), 're-plan requests at '
          'most per controller run', low=0, read_only=False),
    Param('replan.max_planning_time', 20.0, 's, max_planning_time of a '
          're-plan request (0 = planner default)', low=0.0, high=3600.0,
          read_only=False),
    Param('replan.goal_level', 0, "goal level of a re-plan (0 = the current "
          "plan's)", low=0, high=4, read_only=False),
    Param('replan.hold_simulation', False, 'lockstep only: withhold the '
          'answer to the state a re-plan starts from until the plan arrives '
          '(planning takes no sim time); never in realtime'),
    Param('replan.timeout', 120.0, 's of wall time to wait for a re-plan '
          'answer', low=1e-3, high=1e6, read_only=False),
    Param('replan.latency', _C.replan_latency, 's of sim time a re-plan is '
          'expected to take: it is asked for from the state the model '
          'predicts then under the current law, and starts then (0 = from '
          'the state of the request, when it arrives)', low=0.0, high=60.0),
    Param('replan.service', '/plan_swing_up', 'name of the planning '
          'service'),
    Param('estimator.kind', _E.kind, "what the law sees of /joint_states: "
          "'none' (the measurement as it is), 'lowpass' (first-order "
          "filters), 'ekf' (an extended Kalman filter on the chain's own "
          "dynamics with the torques sent: for noisy or quantized sensors)",
          choices=ESTIMATORS),
    Param('estimator.use_velocity', _E.use_velocity, 'use the measured '
          'velocities (false: positions alone; the filter makes the '
          'velocities)'),
    Param('estimator.cutoff', _E.cutoff, "Hz, 'lowpass' cut-off",
          low=0.0, high=1e6),
    Param('estimator.position_noise', _E.position_noise, "rad, 'ekf': "
          'standard deviation of the measured positions', low=0.0,
          high=1.0),
    Param('estimator.velocity_noise', _E.velocity_noise, "rad/s, 'ekf': "
          'standard deviation of the measured velocities', low=0.0,
          high=1e3),
    Param('estimator.encoder_counts', _E.encoder_counts, "counts per turn "
          "of the encoders ('ekf': the quantization adds to the position "
          "noise; 0: none)", low=0, high=2 ** 31),
    Param('estimator.process_noise', _E.process_noise, "rad/s^2, 'ekf': "
          'white joint acceleration the model does not explain (model '
          'error, friction, torque noise)', low=0.0, high=1e6),
    Param('estimator.disturbance', _E.disturbance, "N m/sqrt(s), 'ekf': "
          'drift of a torque per joint the model misses (estimated with '
          'the state: friction, mass errors; 0 = none)', low=0.0, high=1e6),
    Param('estimator.measurement_delay', _E.measurement_delay, 's, known '
          'age of each joint state (whole control periods): predicted '
          'forward with the model', low=0.0, high=10.0),
    Param('estimator.actuation_delay', _E.actuation_delay, 's, known delay '
          'from a command to its torque (whole control periods): the law '
          'computes the torque for the state and plan time when it acts',
          low=0.0, high=10.0),
    Param('estimator.physics_step', _C.physics_step, "s, RK4 step of the "
          "estimator's model (the simulator's physics_step)", low=1e-6,
          high=1.0),
    Param('hold.dwell', _C.hold_dwell, 's of sim time the state (estimate)'
          ' must stay outside the hold region before balancing gives up: '
          'never on one sample', low=0.0, high=10.0, read_only=False),
    Param('hold.region', _C.hold_region, "how leaving the upright is "
          "judged: 'basin' (the hold law would not bring the estimate back:"
          " simulated on the model whenever it is outside the law's linear "
          "region, docs/design.md) or 'box' (some joint beyond the plan's "
          "hold region, rad and rad/s)", choices=HOLD_REGIONS),
    Param('hold.while_replanning', _C.hold_while_replanning, 'after leaving'
          ' the hold region with re-planning on, keep the hold law on until '
          'the new plan arrives (false: zero torque)', read_only=False),
    RELAY_PARAM,
    Param('serialized_io', True, 'take /joint_states and publish '
          '/effort_command serialized (rclpy raw subscription, publish of '
          'bytes: the same messages, no Python message objects per cycle); '
          'false = plain messages'),
]

BY_NAME = {p.name: p for p in PARAMETERS}


def _gain(values):
    v = [float(x) for x in values]
    if not v:
        raise ValueError('need at least one value')
    return v[0] if len(v) == 1 else tuple(v)


def tracking_gains(p: Dict[str, Any]) -> TrackingGains:
    try:
        kp, kd = _gain(p['gains.kp']), _gain(p['gains.kd'])
    except ValueError as exc:
        raise ValueError(f'gains.kp/kd: {exc}') from None
    return TrackingGains(
        kp=kp, kd=kd, kp_joint=float(p['gains.kp_joint']),
        kd_joint=float(p['gains.kd_joint']),
        feedforward=bool(p['gains.feedforward']),
        plan_feedback=bool(p['gains.plan_feedback']),
        damping=float(p['gains.damping']),
        rank_threshold=float(p['gains.rank_threshold']))


def replan_settings(p: Dict[str, Any]) -> ReplanSettings:
    return ReplanSettings(
        enabled=bool(p['replan.enabled']),
        error_threshold=tuple(float(x) for x in p['replan.error_threshold']),
        saturation_fraction=float(p['replan.saturation_fraction']),
        error_duration=float(p['replan.error_duration']),
        window=float(p['replan.window']),
        min_interval=float(p['replan.min_interval']),
        max_attempts=int(p['replan.max_attempts'])).validate()


def core_settings(p: Dict[str, Any]) -> CoreSettings:
    return CoreSettings(
        control_period=float(p['control_period']),
        joint_state_timeout=float(p['joint_state_timeout']),
        state_period=float(p['state_period']),
        target_period=float(p['target_period']),
        rank_grace=float(p['safety.rank_grace']),
        auto_start=bool(p['auto_start']),
        replan_timeout=float(p['replan.timeout']),
        hold_simulation=bool(p['replan.hold_simulation']),
        max_planning_time=float(p['replan.max_planning_time']),
        replan_latency=float(p['replan.latency']),
        goal_level=int(p['replan.goal_level']),
        estimator=EstimatorSettings(
            kind=p['estimator.kind'],
            use_velocity=bool(p['estimator.use_velocity']),
            cutoff=float(p['estimator.cutoff']),
            position_noise=float(p['estimator.position_noise']),
            velocity_noise=float(p['estimator.velocity_noise']),
            encoder_counts=int(p['estimator.encoder_counts']),
            process_noise=float(p['estimator.process_noise']),
            disturbance=float(p['estimator.disturbance']),
            measurement_delay=float(p['estimator.measurement_delay']),
            actuation_delay=float(p['estimator.actuation_delay'])),
        physics_step=float(p['estimator.physics_step']),
        hold_dwell=float(p['hold.dwell']),
        hold_region=p['hold.region'],
        hold_while_replanning=bool(p['hold.while_replanning'])).validate()

