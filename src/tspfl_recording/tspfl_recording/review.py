"""tspfl_review: what happened in recorded runs, as numbers and figures.

    tspfl_review BAG [BAG ...] [-o DIR] [--urdf FILE | --pattern PAAAA]
                 [--tolerance RAD] [--no-gif] [--json FILE]
    python -m tspfl_recording.review BAG ...

BAG: a bag directory written by tspfl_record (or by ``ros2 bag record -s
mcap``), or a bare ``.mcap`` file; any rosbag2 MCAP bag with a
sensor_msgs/JointState topic will do. Prints, per bag: topics, types,
counts, rates and duration; the plan's statistics (/plan); the swing-up
outcome (did theta_com reach vertical, when, the final error); the balance
at the upright (when every link arrived within 0.02 rad of upright and
stayed to the end, how long it stayed, the final deviation and rates, the
COM's unwound angle range, max |q_i| for i >= 2:
:mod:`tspfl_core.metrics`, the same code as the bringup's summary); max |torque| per joint against its limit; the RMS task-space
tracking error the controller reported (/controller_state); and checks of
the recorded /joint_states that need nothing but the model: the passive
effort exactly 0 on every sample, |effort| within the limits, and the
dynamics consistent (each sample integrated with the recorded effort held
to the next one, Pinocchio's RK4 at 1 ms, against the next sample). When
the bag also holds the simulator's true state (/sim/true_joint_states: its
robot was imperfect, /joint_states is what its sensors measured), the RMS
and largest difference between the measured and the true positions and
velocities at the stamps both have.
Writes to DIR (default: ``<first bag>_review`` next to it):

- ``theta_com.png``: theta_com over time, every bag overlaid (the paper's
  Fig. 4); the true one dashed where the bag has it;
- ``task_tracking.png``: desired against actual task coordinates and the
  error, from /controller_state (Fig. 2);
- ``torques.png``: the torque applied per actuated joint (/joint_states
  effort) and commanded (/effort_command), with the limits, and the true
  joint torque (motor and push) where the bag has it;
- ``poses.png``: a strip of poses of the chain over the run (Fig. 6);
- ``upright_deviation.png``: max over links of |theta_i - pi| over time (log
  scale), with the plan's end and the arrival upright marked (and the true
  state's, dashed, where the bag has it);
- ``swing_up.gif``: the motion, animated (Pillow);
- ``summary.txt`` and ``summary.json``: the printed summary.

With several bags, the per-bag figures get the bag's name as a prefix.

The chain's model (for theta_com and the poses) is, in this order: --urdf;
the URDF the simulator published on /robot_description; --pattern with the
paper's link parameters; the plan's joint pattern with the paper's link
parameters (a warning says so). theta_com is computed from the joint
states with the shared model (``tspfl_core.model.Robot``,
``tspfl_core.task_space`` 'com_polar').

Times are sim time (the messages' header stamps), t = 0 at the start of
tracking (the first /controller_state in MODE_TRACKING, minus its
plan_time), else at the first joint state. A bag cut off by a killed
recorder is reviewed up to where it ends, with a warning.

Exit code: 0 reviewed; 2 bad input (not a bag, no joint states, bad option).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from tspfl_core.goals import GoalSpec, wrap
from tspfl_core.metrics import (BalanceMetrics, RunMetrics, balance_metrics,
                                com_polar, dynamics_consistency, effort_checks,
                                format_balance, rms, upright_deviation)
from tspfl_recording.bag_reader import Bag, BagReadError, read_bag
from tspfl_ros.stamps import seconds_of

JOINT_STATE = 'sensor_msgs/msg/JointState'
TRUE_JOINT_STATES = '/sim/true_joint_states'
CONTROLLER_STATE = 'tspfl_msgs/msg/ControllerState'
PLAN = 'tspfl_msgs/msg/SwingUpPlan'
STRING = 'std_msgs/msg/String'
MODE_TRACKING, MODE_HOLDING, MODE_BALANCING = 1, 2, 4
FIGURES = ('theta_com.png', 'task_tracking.png', 'torques.png', 'poses.png',
           'upright_deviation.png', 'swing_up.gif')


class ReviewError(ValueError):
    """A bag that cannot be reviewed (the message says why)."""


@dataclass
class Run:
    """One bag, decoded into arrays."""
    name: str
    bag: Bag
    warnings: List[str]
    joint_topic: str
    joint_names: List[str]
    t: np.ndarray                    # (k,) s, from t0
    q: np.ndarray                    # (k, n) rad
    dq: np.ndarray                   # (k, n) rad/s
    effort: np.ndarray               # (k, n) N m
    t0: float                        # s, stamp of t = 0
    t0_source: str
    stamps: bool                     # t from header stamps (else log time)
    robot: object = None             # tspfl_core.model.Robot or None
    robot_source: str = ''
    torque_limits: Optional[np.ndarray] = None
    theta: Optional[np.ndarray] = None   # (k,) rad, theta_com
    r: Optional[np.ndarray] = None       # (k,) m, r_com
    cmd_t: Optional[np.ndarray] = None   # /effort_command
    cmd: Optional[np.ndarray] = None     # (k2, n), nan where not commanded
    cs: Dict[str, np.ndarray] = field(default_factory=dict)
    cs_names: List[str] = field(default_factory=list)
    cs_units: List[str] = field(default_factory=list)
    plans: list = field(default_factory=list)
    repeated: int = 0                # joint states dropped as a repeated stamp
    plan_end: Optional[float] = None         # s, end of the last plan tracked
    balancing_start: Optional[float] = None  # s, first MODE_BALANCING report
    # the simulator's true state (/sim/true_joint_states), when recorded
    true_t: Optional[np.ndarray] = None      # (k3,) s, from t0
    true_q: Optional[np.ndarray] = None      # (k3, n) rad
    true_dq: Optional[np.ndarray] = None     # (k3, n) rad/s
    true_effort: Optional[np.ndarray] = None  # (k3, n) N m, motor + push
    true_theta: Optional[np.ndarray] = None  # (k3,) rad, theta_com


# -- loading --------------------------------------------------------------------

def _pick_joint_topic(bag: Bag, wanted: str = '') -> str:
    if wanted:
        t = bag.topics.get(wanted)
        if t is None or t.type != JOINT_STATE:
            raise ReviewError(f'{bag.path}: no {JOINT_STATE} topic {wanted}')
        return wanted
    names = [t.name for t in bag.of_type(JOINT_STATE) if t.count]
    if '/joint_states' in names:
        return '/joint_states'
    names = [n for n in names if n != '/effort_command']
    if not names:
        raise ReviewError(f'{bag.path}: no {JOINT_STATE} messages (topics: '
                          + ', '.join(f'{t.name} [{t.type}]'
                                      for t in bag.topics.values()) + ')')
    return names[0]


def _robot(bag: Bag, args, plans, warnings):
    """(Robot or None, where it came from)."""
    from tspfl_core.model import ModelSpecError, Robot, from_urdf, make_spec
    if args.urdf:
        try:
            return Robot(from_urdf(Path(args.urdf).read_text())), \
                f'--urdf {args.urdf}'
        except (OSError, ModelSpecError, ValueError) as exc:
            raise ReviewError(f'--urdf {args.urdf}: {exc}') from None
    desc = bag.topics.get('/robot_description')
    if desc is not None and desc.messages:
        try:
            return Robot(from_urdf(desc.messages[-1][1].data)), \
                '/robot_description (URDF)'
        except (ModelSpecError, ValueError) as exc:
            warnings.append(f'/robot_description: not a chain the model '
                            f'reads ({exc})')
    pattern = args.pattern or (plans[-1].joint_pattern if plans else '')
    if pattern:
        try:
            robot = Robot(make_spec(pattern))
        except (ModelSpecError, ValueError) as exc:
            raise ReviewError(f'pattern {pattern!r}: {exc}') from None
        source = ('--pattern' if args.pattern else "the plan's pattern")
        warnings.append(f'no URDF in the bag: {pattern} with the paper\'s '
                        f'link parameters assumed (from {source}); '
                        f'theta_com is only right if the run used them')
        return robot, f'{pattern} from {source}, paper link parameters'
    warnings.append('no robot model (no /robot_description, no plan, no '
                    '--urdf/--pattern): theta_com and poses not computed')
    return None, ''


def _order(names, robot_names, warnings, what):
    """Index array mapping robot joint order to message order, or None."""
    names = list(names)
    if robot_names is None:
        return None
    if set(robot_names) <= set(names):
        return np.array([names.index(n) for n in robot_names])
    if len(names) == len(robot_names):
        warnings.append(f'{what}: joint names {names} are not the model\'s '
                        f'{list(robot_names)}: taken in order')
        return np.arange(len(names))
    raise ReviewError(f'{what}: joints {names} do not match the model\'s '
                      f'{list(robot_names)}')


def load_run(path, args) -> Run:
    bag = read_bag(path, decode=['/robot_description'],
                   decode_types=[JOINT_STATE, CONTROLLER_STATE, PLAN])
    warnings = list(bag.warnings)
    topic = _pick_joint_topic(bag, args.joint_topic)
    msgs = bag.topics[topic].messages
    if not msgs:
        raise ReviewError(f'{bag.path}: {topic} has no decodable messages')
    plans = [m for _, m in bag.topics['/plan'].messages] \
        if '/plan' in bag.topics else []
    if not plans:
        for t in bag.of_type(PLAN):
            plans += [m for _, m in t.messages]
    robot, robot_source = _robot(bag, args, plans, warnings)

    t_abs, q, dq, effort, names, repeated, use_stamps = _joint_series(
        msgs, topic, robot, warnings)

    # controller state
    cs, cs_names, cs_units = {}, [], []
    cs_msgs = []
    plan_end = balancing_start = None
    for t in bag.of_type(CONTROLLER_STATE):
        cs_msgs += [m for _, m in t.messages]
    t0, t0_source = float(t_abs[0]), 'the first joint state'
    if cs_msgs:
        cs_msgs.sort(key=lambda m: seconds_of(m.header.stamp))
        tracking = [m for m in cs_msgs if m.mode == MODE_TRACKING]
        if tracking:
            m = tracking[0]
            t0 = seconds_of(m.header.stamp) - seconds_of(m.plan_time)
            t0_source = 'the start of tracking (/controller_state)'
        if tracking and plans:
            m = tracking[-1]      # the last plan tracked: the last on /plan
            pts = plans[-1].joint_trajectory.points
            if pts:
                start = seconds_of(m.header.stamp) - seconds_of(m.plan_time)
                plan_end = start + seconds_of(pts[-1].time_from_start) - t0
        balancing = [m for m in cs_msgs if m.mode == MODE_BALANCING]
        if balancing:
            balancing_start = seconds_of(balancing[0].header.stamp) - t0
        ref = [m for m in cs_msgs if len(m.y_desired)]
        if ref:
            cs_names = list(ref[-1].task_coordinate_names)
            cs_units = list(ref[-1].task_coordinate_units)
            p = len(ref[-1].y_desired)
            ref = [m for m in ref if len(m.y_desired) == p and len(m.y) == p
                   and len(m.y_error) == p]
            cs['t'] = np.array([seconds_of(m.header.stamp) for m in ref]) - t0
            cs['mode'] = np.array([m.mode for m in ref])
            for key in ('y_desired', 'y', 'y_error'):
                cs[key] = np.array([list(getattr(m, key)) for m in ref],
                                   float)
    run = Run(name=_bag_name(bag.path), bag=bag, warnings=warnings,
              joint_topic=topic, joint_names=names, t=t_abs - t0, q=q, dq=dq,
              effort=effort, t0=t0, t0_source=t0_source, stamps=use_stamps,
              robot=robot, robot_source=robot_source, cs=cs,
              cs_names=cs_names, cs_units=cs_units, plans=plans,
              repeated=repeated, plan_end=plan_end,
              balancing_start=balancing_start)
    if robot is not None:
        run.torque_limits = np.array(robot.torque_limits, float)
    elif plans and len(plans[-1].torque_limits) == q.shape[1]:
        run.torque_limits = np.array(list(plans[-1].torque_limits), float)

    # effort commands
    if '/effort_command' in bag.topics and \
            bag.topics['/effort_command'].messages:
        cmsgs = sorted(bag.topics['/effort_command'].messages,
                       key=lambda x: seconds_of(x[1].header.stamp))
        col = {name: i for i, name in enumerate(names)}
        ct, rows = [], []
        for _, m in cmsgs:
            row = np.full(len(names), np.nan)
            for name, e in zip(m.name, m.effort):
                if name in col:
                    row[col[name]] = e
            ct.append(seconds_of(m.header.stamp) - t0)
            rows.append(row)
        run.cmd_t, run.cmd = np.array(ct), np.array(rows)

    if robot is not None:
        run.theta, run.r = com_polar(robot, q, np.nan_to_num(dq))

    # the simulator's true state, beside the measured one
    true = bag.topics.get(TRUE_JOINT_STATES)
    if topic != TRUE_JOINT_STATES and true is not None and true.messages:
        try:
            tt, tq, tdq, te, tnames, _, _ = _joint_series(
                true.messages, TRUE_JOINT_STATES, robot, warnings)
        except ReviewError as exc:
            warnings.append(f'{TRUE_JOINT_STATES} left out: {exc}')
        else:
            if tnames != names:
                warnings.append(f'{TRUE_JOINT_STATES} left out: joints '
                                f'{tnames}, {topic} has {names}')
            else:
                run.true_t, run.true_q, run.true_dq = tt - t0, tq, tdq
                run.true_effort = te
                if robot is not None:
                    run.true_theta, _ = com_polar(robot, tq,
                                                  np.nan_to_num(tdq))
    return run


def _joint_series(msgs, topic, robot, warnings):
    """JointState messages as (t, q, dq, effort, names, repeated,
    use_stamps): sorted by stamp, one per stamp (lockstep resends repeat
    one), in the model's joint order when there is a model."""
    stamps = np.array([seconds_of(m.header.stamp) for _, m in msgs])
    use_stamps = bool(np.any(stamps != 0.0))
    if not use_stamps:
        warnings.append(f'{topic}: header stamps are zero: receive time used')
        stamps = np.array([ns * 1e-9 for ns, _ in msgs])
    names = list(msgs[0][1].name)
    n = len(msgs[0][1].position)
    keep, seen = [], set()
    for i in np.argsort(stamps, kind='stable'):
        m = msgs[i][1]
        if stamps[i] in seen or len(m.position) != n:
            continue
        seen.add(stamps[i])
        keep.append(i)
    repeated = len(msgs) - len(keep)     # lockstep resends, or size changes
    q = np.array([list(msgs[i][1].position) for i in keep], float)
    dq = np.array([list(msgs[i][1].velocity) or [np.nan] * n for i in keep],
                  float)
    effort = np.array([list(msgs[i][1].effort) or [np.nan] * n
                       for i in keep], float)
    t_abs = stamps[keep]
    if robot is not None:
        idx = _order(names, robot.joint_names, warnings, topic)
        q, dq, effort = q[:, idx], dq[:, idx], effort[:, idx]
        names = list(robot.joint_names)
        if q.shape[1] != robot.n:
            raise ReviewError(f'{topic}: {q.shape[1]} joints, the model has '
                              f'{robot.n}')
    return t_abs, q, dq, effort, names, repeated, use_stamps


def measured_vs_true(run: Run) -> Optional[dict]:
    """The measured (/joint_states) against the true joint states at the
    stamps both have: RMS and largest |difference| over every joint and
    sample, positions (rad) and velocities (rad/s); None without a true
    state."""
    if run.true_t is None:
        return None
    common, i, j = np.intersect1d(np.round(run.t, 9), np.round(run.true_t, 9),
                                  return_indices=True)
    out = {'topic': TRUE_JOINT_STATES, 'samples': int(common.size)}
    for key, a, b in (('position', run.q, run.true_q),
                      ('velocity', run.dq, run.true_dq)):
        d = a[i] - b[j]
        ok = common.size and np.all(np.isfinite(d))
        out[f'{key}_rms'] = float(np.sqrt(np.mean(d * d))) if ok else None
        out[f'{key}_max'] = float(np.max(np.abs(d))) if ok else None
    return out


def _bag_name(path: Path) -> str:
    path = Path(path)
    return path.stem if path.is_file() else path.name


# -- numbers --------------------------------------------------------------------

def summarize(run: Run, tolerance: float) -> dict:
    """Everything the review prints, as plain data (also summary.json)."""
    bag = run.bag
    s = {
        'bag': str(bag.path),
        'files': [str(f) for f in bag.files],
        'finished': bag.finished,
        'truncated': bag.truncated,
        'warnings': list(run.warnings),
        'message_count': bag.message_count,
        'duration': bag.duration,        # s of receive time, all topics
        'start_ns': bag.start_ns,
        'topics': {t.name: {'type': t.type, 'count': t.count,
                            'rate': t.rate, 'duration': t.duration}
                   for t in sorted(bag.topics.values(),
                                   key=lambda t: t.name)},
        'joint_topic': run.joint_topic,
        'joint_names': run.joint_names,
        'joint_samples': int(run.t.size),
        'joint_repeated_stamps': run.repeated,
        'sim_duration': float(run.t[-1] - run.t[0]) if run.t.size else 0.0,
        't0': run.t0,
        't0_source': run.t0_source,
        'robot': run.robot_source,
        'pattern': run.robot.pattern if run.robot is not None else None,
    }
    s['plans'] = [_plan_summary(p) for p in run.plans]
    limits = run.torque_limits
    passive = None
    if run.robot is None and limits is not None:
        passive = np.flatnonzero(limits == 0)
    metrics = RunMetrics(run.robot, GoalSpec(theta_tolerance=tolerance),
                         t_start=None, plan_end=run.plan_end, limits=limits,
                         passive=passive, n=run.q.shape[1])
    metrics.extend(run.t, run.q, run.dq, run.effort)
    m = metrics.swing_up()
    # swing-up outcome
    out = {'tolerance': tolerance}
    if run.robot is not None:
        out.update({
            'reached_vertical': m.time_vertical is not None,
            'time_reached': m.time_vertical,
            'final_error': m.final_theta_error,
            'final_time': float(run.t[-1]),
            'best_error': m.best_theta_error,
            'time_best': m.time_best,
            'final_r_com_ratio': m.final_r_com_ratio,
            'goal_level_reached': m.level_reached,
            'time_level1': m.level_times.get(1),
            'final_goal_level': m.final_level,
        })
    s['outcome'] = out
    # torques
    tq = {'joints': run.joint_names,
          'max_applied': np.nan_to_num(m.max_torque).tolist(),
          'limits': None if limits is None else limits.tolist()}
    if run.cmd is not None and run.cmd.size:
        a = np.abs(run.cmd)
        mc = np.where(np.all(np.isnan(a), axis=0), np.nan,
                      np.nanmax(np.where(np.isnan(a), -1.0, a), axis=0))
        tq['max_commanded'] = [None if not np.isfinite(x) else float(x)
                               for x in mc]
    if limits is not None:
        tq['within_limits'] = m.torque_within_limits
    s['torque'] = tq
    # the balance at the upright, and the checks of the recorded joint states
    s['balance'] = metrics.balance().to_dict()
    s['balance']['balancing_start'] = run.balancing_start
    s['checks'] = check_joint_states(run)
    s['measured_vs_true'] = measured_vs_true(run)
    # tracking error as the controller reported it
    if run.cs:
        mode = run.cs['mode']
        e = run.cs['y_error']
        s['tracking'] = {
            'coordinates': run.cs_names, 'units': run.cs_units,
            'samples_tracking': int(np.sum(mode == MODE_TRACKING)),
            'rms_tracking': rms(e[mode == MODE_TRACKING]),
            'samples_with_reference': int(len(mode)),
            'rms_with_reference': rms(e),
            'max_abs_tracking': (np.max(np.abs(e[mode == MODE_TRACKING]),
                                        axis=0).tolist()
                                 if np.any(mode == MODE_TRACKING) else []),
        }
    else:
        s['tracking'] = None
    return s


def check_joint_states(run: Run) -> dict:
    """The recorded /joint_states checked on their own: passive effort
    exactly 0, |effort| within the limits, the dynamics consistent (needs
    the model, velocities and efforts)."""
    out = {'effort': None, 'dynamics': None, 'dynamics_skipped': ''}
    if run.robot is not None:
        passive, limits = run.robot.passive, run.robot.torque_limits
    elif run.torque_limits is not None:
        limits = run.torque_limits
        passive = np.flatnonzero(limits == 0)
    else:
        limits = passive = None
    if limits is not None:
        out['effort'] = effort_checks(run.effort, passive, limits).to_dict()
    if run.robot is None:
        out['dynamics_skipped'] = 'no robot model'
    elif not (np.all(np.isfinite(run.dq)) and np.all(np.isfinite(run.effort))):
        out['dynamics_skipped'] = 'joint states without velocity or effort'
    else:
        out['dynamics'] = dynamics_consistency(run.robot, run.t, run.q, run.dq,
                                               run.effort).to_dict()
    return out


def _plan_summary(p) -> dict:
    st = p.statistics
    pts = p.joint_trajectory.points
    d = {
        'pattern': p.joint_pattern, 'seed': int(p.seed),
        'goal_level_requested': int(p.goal_level_requested),
        'duration': (pts[-1].time_from_start.sec
                     + 1e-9 * pts[-1].time_from_start.nanosec) if pts else 0.0,
        'points': len(pts),
        'torque_limits': list(p.torque_limits),
    }
    for key in ('nodes_simulated', 'depth_reached', 'step_duration',
                'planning_time', 'final_goal_error', 'final_r_com_ratio',
                'final_energy_error', 'goal_level_reached'):
        d[key] = getattr(st, key, None)
    d['nodes_kept_per_depth'] = list(getattr(st, 'nodes_kept_per_depth', []))
    d['joint_winding'] = list(getattr(st, 'joint_winding', []))
    v = p.verification
    d['verification'] = {k: getattr(v, k, None) for k in (
        'performed', 'segments_ok', 'segment_max_error', 'max_torque_ratio',
        'closed_loop_ok', 'closed_loop_goal_level', 'message')}
    return d


def _f(x, fmt='{:.3f}'):
    return 'n/a' if x is None else fmt.format(x)


def format_summary(s: dict) -> str:
    L = [f'=== {s["bag"]} ===']
    for w in s['warnings']:
        L.append(f'WARNING: {w}')
    rate = ((s['joint_samples'] - 1) / s['sim_duration']
            if s['sim_duration'] > 0 else 0.0)
    L.append(f'{s["message_count"]} messages over {s["duration"]:.2f} s '
             f'(receive time); {s["joint_samples"]} joint states over '
             f'{s["sim_duration"]:.3f} s of sim time ({rate:.0f} Hz of sim '
             f'time); t = 0 at {s["t0_source"]}')
    L.append('rates below are per second of receive (wall) time')
    L.append(f'{"topic":<22} {"type":<36} {"count":>7} {"rate Hz":>9}')
    for name, t in s['topics'].items():
        L.append(f'{name:<22} {t["type"]:<36} {t["count"]:>7} '
                 f'{t["rate"]:>9.1f}')
    L.append(f'model: {s["robot"] or "none"}')
    for i, p in enumerate(s['plans']):
        v = p['verification']
        L.append(
            f'plan {i + 1}/{len(s["plans"])}: {p["pattern"]} seed '
            f'{p["seed"]}, {p["duration"]:.2f} s ({p["points"]} points), '
            f'planned in {_f(p["planning_time"], "{:.2f}")} s, '
            f'{p["nodes_simulated"]} nodes simulated, depth '
            f'{p["depth_reached"]} x {_f(p["step_duration"], "{:.3f}")} s; '
            f'goal level {p["goal_level_reached"]} (requested '
            f'{p["goal_level_requested"]}), final |theta_com - pi| '
            f'{_f(p["final_goal_error"])} rad, r_com ratio '
            f'{_f(p["final_r_com_ratio"], "{:.2f}")}, energy error '
            f'{_f(p["final_energy_error"])} J; verified: segments '
            f'{v["segments_ok"]}, closed loop {v["closed_loop_ok"]}')
    if not s['plans']:
        L.append('plan: none in the bag')
    o = s['outcome']
    if 'reached_vertical' in o:
        if o['reached_vertical']:
            L.append(f'swing-up: theta_com reached vertical (within '
                     f'{o["tolerance"]:g} rad of pi) at t = '
                     f'{o["time_reached"]:.3f} s')
        else:
            L.append(f'swing-up: theta_com did NOT reach vertical (within '
                     f'{o["tolerance"]:g} rad); closest '
                     f'{o["best_error"]:.3f} rad at t = {o["time_best"]:.3f} s')
        lvl = o.get('goal_level_reached')
        L.append(f'  final |theta_com - pi| = {o["final_error"]:.3f} rad at '
                 f't = {o["final_time"]:.3f} s, r_com '
                 f'{o["final_r_com_ratio"]:.2f} of straight'
                 + ('' if lvl is None else
                    f'; goal level reached {lvl}'
                    + (f' (level 1 first at t = {o["time_level1"]:.3f} s)'
                       if o.get('time_level1') is not None else '')
                    + f', at the end {o["final_goal_level"]}'))
    tq = s['torque']
    lim = tq['limits']
    parts = []
    for i, name in enumerate(tq['joints']):
        txt = f'{name} {tq["max_applied"][i]:.3f}'
        if lim is not None:
            txt += f'/{lim[i]:.2f}'
        if tq.get('max_commanded') and tq['max_commanded'][i] is not None:
            txt += f' (cmd {tq["max_commanded"][i]:.3f})'
        parts.append(txt)
    L.append('max |torque| applied/limit N m: ' + ', '.join(parts)
             + ('' if tq.get('within_limits', True) else '  BEYOND A LIMIT'))
    if s.get('balance') is not None:
        b = dict(s['balance'])
        bal = b.pop('balancing_start', None)
        L += format_balance(BalanceMetrics(**b))
        if bal is not None:
            L.append(f'  the controller balanced (MODE_BALANCING) from t = '
                     f'{bal:.3f} s')
    L += format_checks(s.get('checks'))
    mt = s.get('measured_vs_true')
    if mt:
        L.append(f'measured vs true ({mt["topic"]}, {mt["samples"]} common '
                 f'stamps): position RMS {_f(mt["position_rms"], "{:.3g}")}'
                 f' rad, max {_f(mt["position_max"], "{:.3g}")} rad; '
                 f'velocity RMS {_f(mt["velocity_rms"], "{:.3g}")} rad/s, '
                 f'max {_f(mt["velocity_max"], "{:.3g}")} rad/s')
    tr = s['tracking']
    if tr:
        L.append('RMS tracking error (y_d - y, /controller_state, while '
                 f'tracking, {tr["samples_tracking"]} samples): ' + ', '.join(
                     f'{n} {e:.4f} {u}' for n, e, u in zip(
                         tr['coordinates'], tr['rms_tracking'], tr['units']))
                 + '; with holding: ' + ', '.join(
                     f'{e:.4f}' for e in tr['rms_with_reference']))
    else:
        L.append('RMS tracking error: no /controller_state in the bag')
    return '\n'.join(L)


def format_checks(c) -> List[str]:
    if not c:
        return []
    L = []
    e = c.get('effort')
    if e is None:
        L.append('check effort:   n/a (no torque limits known)')
    else:
        L.append('check effort:   passive effort '
                 + ('exactly 0 on every sample' if e['passive_zero'] else
                    f'NOT ZERO (max {e["passive_max"]:.3g} N m)')
                 + '; |effort| '
                 + ('within the limits' if e['within_limits'] else
                    'BEYOND A LIMIT')
                 + f' (largest {100 * e["worst_ratio"]:.0f}% of a limit, '
                 f'{e["samples"]} samples)')
    d = c.get('dynamics')
    if d is None:
        L.append(f'check dynamics: n/a ({c.get("dynamics_skipped") or "?"})')
    else:
        other = (f', {d["other_periods"]} at another spacing'
                 if d['other_periods'] else '')
        L.append(f'check dynamics: '
                 + ('consistent' if d['consistent'] else 'NOT CONSISTENT')
                 + f': {d["intervals"]} intervals of '
                 f'{1e3 * d["period"]:g} ms{other} integrated with the '
                 f'recorded effort (Pinocchio RK4, {1e3 * d["step"]:g} ms): '
                 f'largest mismatch {d["max_position_error"]:.2g} rad, '
                 f'{d["max_velocity_error"]:.2g} rad/s (tolerance '
                 f'{d["tolerance"]:g})'
                 + ('' if d['consistent'] else
                    f'; {d["failing_intervals"]} intervals beyond it, the '
                    f'worst from t = {_f(d["worst_time"])} s'))
    return L


# -- figures --------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> bool:
    """Lay out, write and close a figure; True (it was written)."""
    fig.tight_layout()
    fig.savefig(path)
    _plt().close(fig)
    return True


def fig_theta_com(runs: List[Run], path: Path, tolerance: float) -> bool:
    runs = [r for r in runs if r.theta is not None]
    if not runs:
        return False
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 3.8), dpi=100)
    lo, hi = 0.0, 0.0
    for r in runs:
        y = np.unwrap(r.theta)
        lo, hi = min(lo, y.min()), max(hi, y.max())
        line, = ax.plot(r.t, y, lw=1.3, label=r.name)
        if r.true_theta is not None:
            ax.plot(r.true_t, np.unwrap(r.true_theta), '--', lw=1.0,
                    color=line.get_color(), label=f'{r.name} (true)')
    # upright is every odd multiple of pi on the unwrapped angle
    for k in range(int(np.floor((lo / np.pi - 1) / 2)),
                   int(np.ceil((hi / np.pi + 1) / 2)) + 1):
        up = (2 * k + 1) * np.pi
        if lo - 1.0 <= up <= hi + 1.0:
            ax.axhline(up, color='k', lw=0.8, ls='--')
            ax.axhspan(up - tolerance, up + tolerance, color='g', alpha=0.15)
    ax.set_xlabel('t [s] (sim time from the start of tracking)')
    ax.set_ylabel(r'$\theta_{com}$ [rad] (unwrapped)')
    ax.set_title(r'$\theta_{com}$ over time; dashed: upright (odd '
                 r'multiples of $\pi$), ' f'band: $\\pm${tolerance:g} rad')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='best')
    return _save(fig, path)


def fig_task(run: Run, path: Path) -> bool:
    if not run.cs:
        return False
    plt = _plt()
    cs = run.cs
    p = cs['y'].shape[1]
    fig, axes = plt.subplots(p + 1, 1, figsize=(7.5, 2.2 * (p + 1)), dpi=100,
                             sharex=True)
    for i in range(p):
        name = run.cs_names[i] if i < len(run.cs_names) else f'y{i}'
        unit = run.cs_units[i] if i < len(run.cs_units) else ''
        yd, y = cs['y_desired'][:, i], cs['y'][:, i]
        if unit == 'rad':
            yd, y = np.unwrap(yd), np.unwrap(y)
        ax = axes[i]
        ax.plot(cs['t'], yd, 'k--', lw=1.2, label='desired $y_d$')
        ax.plot(cs['t'], y, 'C0', lw=1.0, label='actual $y$')
        ax.set_ylabel(f'{name} [{unit}]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    ax = axes[-1]
    for i in range(p):
        name = run.cs_names[i] if i < len(run.cs_names) else f'y{i}'
        ax.plot(cs['t'], cs['y_error'][:, i], lw=1.0, label=name)
    ax.set_ylabel('$y_d - y$')
    ax.set_xlabel('t [s]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='best')
    axes[0].set_title(f'{run.name}: task space, desired vs actual '
                      '(/controller_state)')
    return _save(fig, path)


def fig_torques(run: Run, path: Path) -> bool:
    plt = _plt()
    n = run.effort.shape[1]
    if run.robot is not None:
        joints = [int(i) for i in run.robot.actuated]
    elif run.torque_limits is not None:
        joints = [i for i in range(n) if run.torque_limits[i] > 0]
    else:
        joints = list(range(n))
    joints = joints or list(range(n))
    fig, axes = plt.subplots(len(joints), 1, figsize=(7.5, 1.7 * len(joints)
                                                      + 0.8),
                             dpi=100, sharex=True, squeeze=False)
    for ax, j in zip(axes[:, 0], joints):
        ax.plot(run.t, run.effort[:, j], 'C0', lw=1.0,
                label='applied (/joint_states)')
        if run.cmd is not None:
            ax.plot(run.cmd_t, run.cmd[:, j], 'C1', lw=0.6, alpha=0.7,
                    label='commanded (/effort_command)')
        if run.true_effort is not None:
            ax.plot(run.true_t, run.true_effort[:, j], 'C2--', lw=0.8,
                    label=f'true, motor + push ({TRUE_JOINT_STATES})')
        if run.torque_limits is not None and run.torque_limits[j] > 0:
            for k in (-1, 1):
                ax.axhline(k * run.torque_limits[j], color='r', ls='--',
                           lw=0.8)
        ax.set_ylabel(f'{run.joint_names[j]}\n[N m]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc='upper right')
    axes[0, 0].set_title(f'{run.name}: joint torques; dashed: limits')
    axes[-1, 0].set_xlabel('t [s]')
    return _save(fig, path)


def fig_upright(run: Run, path: Path) -> bool:
    """max over links of |theta_i - pi| over time, log scale, with the
    tolerance, the plan's end and the arrival marked."""
    if run.t.size == 0:
        return False
    plt = _plt()
    dev = upright_deviation(run.q)
    m = balance_metrics(run.t, run.q, run.dq, None,
                        plan_end=run.plan_end)
    fig, ax = plt.subplots(figsize=(7.5, 3.8), dpi=100)
    ax.semilogy(run.t, np.maximum(dev, 1e-16), 'C0', lw=1.0,
                label=r'max$_i$ $|\theta_i - \pi|$')
    if run.true_q is not None:
        ax.semilogy(run.true_t, np.maximum(upright_deviation(run.true_q),
                                           1e-16), 'C1--', lw=0.8,
                    label='true state')
    ax.axhline(m.tolerance, color='g', ls='--', lw=0.8,
               label=f'{m.tolerance:g} rad')
    if run.plan_end is not None:
        ax.axvline(run.plan_end, color='k', ls=':', lw=1.2,
                   label=f"the plan's end ({run.plan_end:.2f} s)")
    if m.arrived:
        ax.axvline(m.time_arrived, color='r', ls='--', lw=1.0,
                   label=f'arrived ({m.time_arrived:.2f} s; '
                         f'{m.time_upright:.1f} s upright)')
    ax.set_xlabel('t [s] (sim time from the start of tracking)')
    ax.set_ylabel('deviation from upright [rad]')
    ax.set_title(f'{run.name}: upright deviation (absolute link angles '
                 r'$\theta_i$)')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=7, loc='best')
    return _save(fig, path)


def chain_points(robot, q) -> np.ndarray:
    """(n + 1, 2) joint and tip positions (horizontal, vertical), m."""
    import pinocchio as pin
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, np.asarray(q, float))
    pts = [data.oMi[j].translation[1:3].copy()
           for j in range(1, model.njoints)]
    pts.append(pin.updateFramePlacement(model, data, robot.tip_frame)
               .translation[1:3].copy())
    return np.array(pts)


def _com(robot, q) -> np.ndarray:
    import pinocchio as pin
    return np.array(pin.centerOfMass(robot.model, robot.data,
                                     np.asarray(q, float)))[1:3]


def fig_poses(run: Run, path: Path, count: int = 10) -> bool:
    if run.robot is None:
        return False
    plt = _plt()
    robot = run.robot
    reach = max(robot.reach, 1e-3)
    idx = np.unique(np.linspace(0, len(run.t) - 1, count).round().astype(int))
    fig, axes = plt.subplots(1, len(idx), figsize=(1.1 * len(idx) + 0.4, 1.75),
                             dpi=100, squeeze=False)
    for ax, i in zip(axes[0], idx):
        pts = chain_points(robot, run.q[i])
        com = _com(robot, run.q[i])
        ax.plot(0, 0, 'ks', ms=3)
        ax.plot(pts[:, 0], pts[:, 1], '-', color='0.2', lw=2)
        for j, c in enumerate(robot.pattern):
            ax.plot(*pts[j], 'o', ms=4,
                    color='tab:red' if c == 'A' else 'tab:blue')
        ax.plot(*com, 'o', ms=5, color='gold', mec='k', mew=0.5)
        ax.set_xlim(-1.1 * reach, 1.1 * reach)
        ax.set_ylim(-1.1 * reach, 1.1 * reach)
        ax.set_aspect('equal')
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f't={run.t[i]:.2f}s', fontsize=7)
    fig.suptitle(f'{run.name}: poses (red: actuated joint, blue: passive, '
                 f'gold: COM)', fontsize=8)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.78,
                        wspace=0.08)
    fig.savefig(path)
    plt.close(fig)
    return True


def write_gif(run: Run, path: Path, size: int = 320,
              max_frames: int = 200, fps: float = 15.0) -> bool:
    if run.robot is None or len(run.t) < 2:
        return False
    from PIL import Image, ImageDraw
    robot = run.robot
    span = float(run.t[-1] - run.t[0])
    step = max(1.0 / fps, span / max_frames)
    times = np.arange(run.t[0], run.t[-1] + 1e-9, step)
    idx = np.searchsorted(run.t, times).clip(0, len(run.t) - 1)
    scale = 0.45 * size / max(robot.reach, 1e-3)
    cx, cy = size / 2, size / 2

    def px(p):
        return (cx + scale * p[0], cy - scale * p[1])

    frames = []
    for i in idx:
        img = Image.new('RGB', (size, size), 'white')
        d = ImageDraw.Draw(img)
        pts = [px(p) for p in chain_points(robot, run.q[i])]
        d.ellipse([cx - scale * robot.reach, cy - scale * robot.reach,
                   cx + scale * robot.reach, cy + scale * robot.reach],
                  outline=(225, 225, 225))
        d.line(pts, fill=(40, 40, 40), width=4)
        for j, c in enumerate(robot.pattern):
            x, y = pts[j]
            col = (214, 39, 40) if c == 'A' else (31, 119, 180)
            d.ellipse([x - 5, y - 5, x + 5, y + 5], fill=col)
        x, y = px(_com(robot, run.q[i]))
        d.ellipse([x - 6, y - 6, x + 6, y + 6], fill=(255, 200, 0),
                  outline=(0, 0, 0))
        label = f'{run.name[:28]}  t = {run.t[i]:.2f} s'
        if run.theta is not None:
            label += f'\ntheta_com = {wrap(run.theta[i]):+.2f} rad'
        d.multiline_text((6, 4), label, fill=(0, 0, 0))
        frames.append(img.quantize(colors=32))
    frames[0].save(path, save_all=True, append_images=frames[1:],
                   duration=max(20, int(round(1000 * step))), loop=0,
                   optimize=True)
    return True


# -- command line -----------------------------------------------------------------

def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog='tspfl_review', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Figures: ' + ', '.join(FIGURES))
    ap.add_argument('bags', nargs='+', metavar='BAG',
                    help='bag directory or .mcap file (several: theta_com '
                         'overlaid)')
    ap.add_argument('-o', '--out', default='',
                    help='directory for the figures and summary (default: '
                         '<first bag>_review)')
    ap.add_argument('--urdf', default='', help='robot model (URDF file) to '
                    'use instead of the bag\'s /robot_description')
    ap.add_argument('--pattern', default='', help='robot pattern (paper link '
                    'parameters) when the bag has no URDF')
    ap.add_argument('--joint-topic', default='',
                    help='JointState topic (default /joint_states, else the '
                         'first JointState topic)')
    ap.add_argument('--tolerance', type=float, default=0.1,
                    help='rad: theta_com counts as vertical within this of pi')
    ap.add_argument('--no-gif', action='store_true',
                    help='skip the animated GIF')
    ap.add_argument('--gif-size', type=int, default=320,
                    help='pixels, width and height of the GIF')
    ap.add_argument('--gif-frames', type=int, default=200,
                    help='at most this many GIF frames (15 per second of '
                         'sim time below that)')
    ap.add_argument('--no-figures', action='store_true',
                    help='print the summary only')
    ap.add_argument('--json', default='',
                    help='also write the summaries (a list) to this file')
    ap.add_argument('--verbose', action='store_true')
    args = ap.parse_args(argv)
    if not (math.isfinite(args.tolerance) and args.tolerance > 0):
        ap.error('--tolerance: must be > 0')
    if not (64 <= args.gif_size <= 2000 and 2 <= args.gif_frames <= 5000):
        ap.error('--gif-size: 64..2000 pixels; --gif-frames: 2..5000')
    return args


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault('MPLBACKEND', 'Agg')
    if argv is None:     # a command: quiet end when piped into head
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    runs, summaries = [], []
    for path in args.bags:
        try:
            run = load_run(path, args)
        except (BagReadError, ReviewError) as exc:
            print(f'tspfl_review: {exc}', file=sys.stderr)
            return 2
        runs.append(run)
        s = summarize(run, args.tolerance)
        summaries.append(s)
        print(format_summary(s), flush=True)
    if not args.no_figures:
        first = Path(args.bags[0])
        out = Path(args.out) if args.out else first.parent / (
            _bag_name(first) + '_review')
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f'tspfl_review: cannot create {out}: {exc.strerror}',
                  file=sys.stderr)
            return 2
        written = []
        if fig_theta_com(runs, out / 'theta_com.png', args.tolerance):
            written.append(out / 'theta_com.png')
        for run in runs:
            prefix = f'{run.name}_' if len(runs) > 1 else ''
            for name, fn in (('task_tracking.png', fig_task),
                             ('torques.png', fig_torques),
                             ('poses.png', fig_poses),
                             ('upright_deviation.png', fig_upright)):
                if fn(run, out / (prefix + name)):
                    written.append(out / (prefix + name))
            if not args.no_gif and write_gif(
                    run, out / (prefix + 'swing_up.gif'), size=args.gif_size,
                    max_frames=args.gif_frames):
                written.append(out / (prefix + 'swing_up.gif'))
        text = '\n\n'.join(format_summary(s) for s in summaries)
        (out / 'summary.txt').write_text(text + '\n')
        (out / 'summary.json').write_text(json.dumps(
            summaries if len(summaries) > 1 else summaries[0], indent=1,
            default=_json_default))
        print('figures: ' + ', '.join(str(p) for p in written)
              + f'; summary in {out / "summary.txt"}', flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(summaries, indent=1,
                                              default=_json_default))
    return 0


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


if __name__ == '__main__':
    sys.exit(main())
