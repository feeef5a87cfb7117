"""The RealAIGym double-pendulum v2 benchmarks (performance and
robustness score) for the acrobot and the pendubot with their published
parameters, run with this project's planner and controller.

For each robot one goal-level-4 plan (config/<robot>.yaml, planned once
and cached under the temporary directory) is made into the /plan message
the planner node publishes and read back as the controller reads it;
every run then drives ``ControllerCore`` (the controller node's logic:
the plan's TVLQR, then the hold LQR at the top; ``--feedback
task_acceleration`` tracks the same plan by task-space PFL instead;
``--replan`` lets the controller re-plan, planned in the worker) in
lockstep with
``tspfl_core.simulator.Simulator`` at RealAIGym's 2 ms RK4 step (physics
step 0.002 s, one step per control period), the plant built from
RealAIGym's parameters (bench/realaigym.py). The controller is configured
as the controller node is from the same file (its controller: section:
the estimator, the hold region), one configuration for every run of a
robot: it is never told a run's noise, delay or parameters.

    python bench/robustness_bench.py --quick
    python bench/robustness_bench.py --robots acrobot,pendubot --jobs 2
    python bench/robustness_bench.py --robots pendubot --criteria perf,delay
    python bench/robustness_bench.py --estimator none --hold-dwell 0.05
    python bench/robustness_bench.py --est use_velocity=true
    python bench/robustness_bench.py --feedback task_acceleration
    python bench/robustness_bench.py --replan --replan-latency 1.0
    python bench/robustness_bench.py --check

Criteria: perf (the v2 performance score), model (10 parameters x 21
values), vnoise (velocity noise, 21 levels x 10), tnoise (torque noise,
21 x 10), response (torque response, 21), delay (21), pulses (50 random
Gaussian pulse profiles). ``--quick`` runs every 4th value of each sweep
(6 of 21 levels, 3 repetitions of the noise levels, 10 pulse profiles).
``--check`` recomputes the published scores from the published criteria
and per-run results and exits.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import math
import multiprocessing
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import realaigym as rg  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CACHE = Path(tempfile.gettempdir()) / f'tspfl-realaigym-{os.getuid()}'


# --- the robot and its plan ------------------------------------------------------

def config_of(name: str) -> dict:
    return yaml.safe_load((ROOT / 'config' / f'{name}.yaml').read_text())


def robot_of(name: str):
    """The robot as every node builds it from config/<name>.yaml."""
    from tspfl_core.model import Robot, make_spec
    s = config_of(name)['/**']['ros__parameters']
    return Robot(make_spec(s['robot.pattern'], mass=s['robot.mass'],
                           length=s['robot.length'],
                           inertia=s['robot.inertia'],
                           com_distance=s['robot.com_distance'],
                           torque_limit=s['robot.torque_limit']))


def planner_options(name: str):
    """The planner node's NodeOptions from config/<name>.yaml."""
    from tspfl_planner.planner_parameters import default_values, node_options
    return node_options({**default_values(),
                         **config_of(name)['planner']['ros__parameters']})


def plan_for(name: str, log=print, feedback: str = 'joint_torque'):
    """(TrackedPlan, summary): the robot's goal-level-4 plan as the
    controller reads it from /plan, planned as the planner node plans a
    request with config/<name>.yaml (cached by the file's content).

    ``feedback``: 'joint_torque', the balanced plan's own TVLQR on the
    actuated torques, or 'task_acceleration', the same plan tracked by
    the task-space PFL law with the planner's TVLQR on the task
    acceleration (tspfl_planner.feedback; the hold at the end is the
    same)."""
    text = (ROOT / 'config' / f'{name}.yaml').read_bytes()
    key = hashlib.sha256(text + feedback.encode()).hexdigest()[:16]
    path = CACHE / f'{name}-{key}.pkl'
    if path.exists():
        with open(path, 'rb') as f:
            return pickle.load(f)
    from std_msgs.msg import Header
    from tspfl_planner.planning import plan_swing_up
    from tspfl_ros.messages import plan_to_msg, reference_from_msg
    robot = robot_of(name)
    opts = planner_options(name)
    z = np.zeros(robot.n)
    t0 = time.perf_counter()
    out = plan_swing_up(robot, z, z, opts.search, seed=opts.seed,
                        verify=opts.verify, balance=opts.balance,
                        attempts=opts.attempts,
                        log=lambda m: log(f'  {m}'))
    wall = time.perf_counter() - t0
    if not out.success or out.plan is None:
        raise SystemExit(f'{name}: no verified plan: {out.message}')
    if feedback == 'task_acceleration':
        from tspfl_planner.feedback import design_feedback
        plan, v = out.plan, opts.verify
        plan.trajectory.feedback_gains = design_feedback(
            robot, plan.trajectory, plan.task, v.gains,
            period=v.control_period, physics_step=v.fine_step,
            options=v.feedback)
        plan.trajectory.feedback_period = v.control_period
        plan.feedback_kind = feedback
    msg = plan_to_msg(robot, out, seed=out.seed, header=Header(),
                      verify_step=opts.verify.fine_step,
                      segment_tolerance=opts.verify.segment_tolerance)
    tracked = reference_from_msg(robot, msg)
    summary = dict(level=int(out.level), duration=float(out.plan.duration),
                   feedback=feedback, task=out.plan.task,
                   planning_time=wall, message=out.message,
                   hold_region=float(tracked.hold.region))
    CACHE.mkdir(mode=0o700, exist_ok=True)
    with open(path, 'wb') as f:
        pickle.dump((tracked, summary), f)
    return tracked, summary


# --- one run ---------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Case:
    """One simulation of the protocol."""
    robot: str
    criterion: str
    index: int = 0              # the value's index in its sweep
    rep: int = 0                # repetition (noise levels)
    key: str = ''               # model parameter
    value: float = 0.0          # the swept value
    seed: int = 0


def controller_settings(name: str, estimator: str = '', est_kw=None,
                        hold_dwell=None, replan: bool = False,
                        replan_latency=None):
    """(CoreSettings, TrackingGains, ReplanSettings) as the controller node
    makes them from
    config/<name>.yaml (its defaults, then the file's '/**' and controller
    sections) at RealAIGym's 2 ms period and physics step; ``estimator``
    (a kind), ``est_kw`` (EstimatorSettings fields) and ``hold_dwell``
    override the file."""
    from tspfl_controller import controller_parameters as cp
    p = {prm.name: prm.default for prm in cp.PARAMETERS}
    cfg = config_of(name)
    for section in ('/**', 'controller'):
        p.update(cfg.get(section, {}).get('ros__parameters', {}))
    p.update({'control_period': rg.DT, 'target_period': 0.0,
              'estimator.physics_step': rg.DT})
    if estimator:
        p['estimator.kind'] = estimator
    for key, value in (est_kw or {}).items():
        p[f'estimator.{key}'] = value
    if hold_dwell is not None:
        p['hold.dwell'] = hold_dwell
    p['replan.enabled'] = replan
    if replan_latency is not None:
        p['replan.latency'] = replan_latency
    return cp.core_settings(p), cp.tracking_gains(p), cp.replan_settings(p)


def estimator_overrides(items) -> dict:
    """{field: value} from ['name=value', ...], typed as EstimatorSettings'
    defaults; ValueError naming the item."""
    from tspfl_core.estimation import EstimatorSettings
    defaults = {f.name: f.default
                for f in dataclasses.fields(EstimatorSettings)}
    out = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or name not in defaults or name == 'kind':
            raise ValueError(f'{item!r}: not NAME=VALUE with NAME one of '
                             f'{sorted(set(defaults) - {"kind"})}')
        d = defaults[name]
        if isinstance(d, bool):
            if text.lower() not in ('true', 'false'):
                raise ValueError(f'{item!r}: {name} is true or false')
            out[name] = text.lower() == 'true'
        else:
            try:
                out[name] = type(d)(text)
            except ValueError:
                raise ValueError(f'{item!r}: {name} is a '
                                 f'{type(d).__name__}') from None
    return out


def replanned(name: str, robot, request, reference):
    """The planner node's answer to the controller's ``request`` (a
    ReplanRequest), planned here with config/<name>.yaml's settings and the
    plan tracked as the 'plan' warm start: (TrackedPlan or None, message,
    wall s)."""
    from dataclasses import replace as _replace
    from std_msgs.msg import Header
    from tspfl_planner.planning import plan_swing_up
    from tspfl_ros.messages import plan_to_msg, reference_from_msg
    opts = planner_options(name)
    search = opts.search.with_overrides(
        goal=_replace(opts.search.goal, level=request.goal_level),
        max_time=request.max_planning_time)
    t0 = time.perf_counter()
    out = plan_swing_up(robot, request.q, request.dq, search,
                        seed=request.seed, verify=opts.verify,
                        balance=opts.balance, attempts=1,
                        reference=reference)
    wall = time.perf_counter() - t0
    if not out.success:
        return None, out.message, wall
    msg = plan_to_msg(robot, out, seed=out.seed, header=Header(),
                      verify_step=opts.verify.fine_step,
                      segment_tolerance=opts.verify.segment_tolerance)
    return reference_from_msg(robot, msg), out.message, wall


def simulate(robot, tracked, settings, case: Case, response_model: str):
    """(T, X, U) of one 10 s run with the controller's ``settings``
    (CoreSettings, TrackingGains, ReplanSettings): X (5001, 4) the true
    states, U (5000, 2) the torque applied over each step (pulses
    included). With re-planning on, a re-plan the controller asks for is
    planned here (:func:`replanned`) and answered after as much sim time
    as it took of wall time (rounded up to whole steps); the simulation
    runs on meanwhile, the controller holding as it does while it waits."""
    from tspfl_controller.controller_core import ControllerCore
    from tspfl_core.perturbation import (ActuatorSettings, Perturbations,
                                         Push, SensorSettings)
    from tspfl_core.simulator import Simulator
    p = rg.PARAMS
    sensor, actuator, pulses, k_resp = {}, {}, [], 1.0
    c = case.criterion
    if c == 'model':
        p = rg.varied(case.key, case.value)
    elif c == 'vnoise':
        sensor = dict(velocity_noise=case.value)
    elif c == 'tnoise':
        actuator = dict(torque_noise=case.value)
    elif c == 'response':
        k_resp = case.value
        if response_model == 'tspfl':
            actuator = dict(response=case.value)
    elif c == 'delay':
        sensor = dict(delay=rg.delay_steps(case.value) * rg.DT)
    elif c == 'pulses':
        pulses = rg.pulse_profile(np.random.default_rng(case.seed))
    pert = Perturbations(seed=case.seed, sensor=SensorSettings(**sensor),
                         actuator=ActuatorSettings(**actuator))
    sim = Simulator(robot, rg.DT, plant=rg.plant_of(robot, p),
                    perturbations=pert, period_steps=1)
    for pulse in pulses:
        # RealAIGym's plant drops the torque on the passive joint
        if robot.spec.pattern[pulse.joint] == 'A':
            sim.push(Push(pulse.joint, pulse.amplitude, pulse.center,
                          pulse.sigma, 'gaussian'))
    core = ControllerCore(robot, *settings)
    pending = None              # (step it arrives, token, tracked, message)
    own_response = c == 'response' and response_model == 'realaigym'
    limits = robot.torque_limits
    X = np.empty((rg.STEPS + 1, 4))
    U = np.zeros((rg.STEPS, 2))
    applied = np.zeros(robot.n)
    q, dq = sim.measured
    core.joint_state(0, q, dq, 0.0)
    o = core.plan_received(core.prepare(tracked), 'bench')
    for k in range(rg.STEPS):
        X[k, :2], X[k, 2:] = sim.q, sim.dq
        if k:
            q, dq = sim.measured
            o = core.joint_state(sim.time_ns, q, dq, k * rg.DT)
        if o.replan is not None and pending is None:
            req = o.replan
            core.replan_sent(req.token, k * rg.DT)
            new, why, wall = replanned(case.robot, robot, req,
                                       core.plan.traj if core.plan else None)
            pending = (k + max(1, math.ceil(wall / rg.DT)), req.token, new,
                       why)
        if pending is not None and k >= pending[0]:
            _, token, new, why = pending
            pending = None
            active = core.prepare_replan(token, new) if new else None
            done = core.replan_done(token, k * rg.DT, active, failure=why)
            if done is not None and done.commands:
                o = done
        cmd = o.command[1] if o.commands else np.zeros(robot.n)
        if own_response:
            # RealAIGym's response acts on the torque applied last (clipped)
            cmd = np.clip(applied + k_resp * (cmd - applied), -limits, limits)
            applied = cmd
        sim.advance(cmd, 1)
        U[k] = sim.tau + sim.push_torque
    X[-1, :2], X[-1, 2:] = sim.q, sim.dq
    T = np.arange(rg.STEPS + 1) * rg.DT
    return T, X, U


_WORKER = {}


def _init(names, settings, response_model, plans):
    """A worker's robots, plans and settings."""
    _WORKER.update(robots={r: robot_of(r) for r in names},
                   plans=plans,
                   settings=settings, response_model=response_model)


def run_case(case: Case):
    """(case, success, final state, wall s) in a worker."""
    w = _WORKER
    robot = w['robots'][case.robot]
    tracked = w['plans'][case.robot]
    t0 = time.perf_counter()
    try:
        _, X, _ = simulate(robot, tracked, w['settings'][case.robot], case,
                           w['response_model'])
        final = X[-1]
    except Exception as exc:        # a diverged integration: a failure
        print(f'{case}: {exc!r}', file=sys.stderr)
        final = np.full(4, np.nan)
    ok = bool(np.all(np.isfinite(final))) and rg.final_success(final)
    return case, ok, final, time.perf_counter() - t0


# --- the sweeps ------------------------------------------------------------------

def cases_for(robot: str, criterion: str, quick: bool, seed: int):
    idx = list(range(0, rg.N_VAR, 4)) if quick else list(range(rg.N_VAR))
    reps = 3 if quick else rg.REPETITIONS
    base = seed * 1_000_003 + (0 if robot == 'acrobot' else 500_000)
    out = []
    if criterion == 'model':
        for key, values in rg.model_sweep().items():
            out += [Case(robot, 'model', i, 0, key, float(values[i]))
                    for i in idx]
    elif criterion in ('vnoise', 'tnoise'):
        levels = rg.VNOISE_LEVELS if criterion == 'vnoise' else \
            rg.TNOISE_LEVELS
        off = 10_000 if criterion == 'vnoise' else 20_000
        out += [Case(robot, criterion, i, r, value=float(levels[i]),
                     seed=base + off + 100 * i + r)
                for i in idx for r in range(reps)]
    elif criterion in ('response', 'delay'):
        values = rg.RESPONSES if criterion == 'response' else rg.DELAYS
        out += [Case(robot, criterion, i, value=float(values[i]))
                for i in idx]
    elif criterion == 'pulses':
        n = 10 if quick else rg.PULSE_PROFILES
        out += [Case(robot, 'pulses', i, seed=base + 30_000 + i)
                for i in range(n)]
    return out


def fraction_of(criterion: str, results) -> tuple:
    """(fraction, detail) from [(case, ok)] of one robot and criterion."""
    if criterion == 'model':
        per = {}
        for case, ok in sorted(results, key=lambda r: (r[0].key,
                                                       r[0].index)):
            per.setdefault(case.key, []).append(ok)
        detail = ' '.join(f'{k} {"".join("1" if s else "0" for s in per[k])}'
                          for k in rg.MODEL_KEYS if k in per)
        return rg.criterion_fraction('model', per), detail
    if criterion in ('vnoise', 'tnoise'):
        per = {}
        for case, ok in results:
            per.setdefault(case.index, []).append(ok)
        levels = [per[i] for i in sorted(per)]
        detail = ' '.join(str(sum(x)) for x in levels) + \
            f' (of {len(levels[0])})'
        return rg.criterion_fraction(criterion, levels), detail
    bits = [ok for _, ok in sorted(results, key=lambda r: r[0].index)]
    return rg.criterion_fraction(criterion, bits), \
        ''.join('1' if b else '0' for b in bits)


# --- the tables ------------------------------------------------------------------

def header_lines(argv) -> list:
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'],
                                cwd=ROOT, capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain',
                                '--untracked-files=no'], cwd=ROOT,
                               capture_output=True, text=True).stdout
        commit += ' (with uncommitted changes)' if dirty.strip() else ''
    except (OSError, subprocess.CalledProcessError):
        commit = 'unknown'
    load = ', '.join(f'{x:.2f}' for x in os.getloadavg())
    now = datetime.datetime.now(datetime.timezone.utc)
    return [f'command: python bench/robustness_bench.py {" ".join(argv)}',
            f'date: {now:%Y-%m-%d %H:%M} UTC; commit {commit}; load average '
            f'(1, 5, 15 min) {load} on {os.cpu_count()} cores']


def perf_table(robot: str, ours: dict) -> list:
    rows = [f'\nPerformance v2, {robot} (S = success (1 - 1/5 sum '
            f'tanh(pi c_i / n_i)), n = 20 s, 60 J, 20 N^2 m^2 s, 0.1 N m, '
            f'400 rad^2/s)',
            f'{"controller":24s} {"succ":>4s} {"t_up s":>7s} {"energy J":>9s} '
            f'{"tau cost":>9s} {"smooth":>9s} {"vel cost":>9s} '
            f'{"score":>6s}']
    entries = [(n, rg.published_perf_criteria(robot, n),
                rg.PUBLISHED_PERF[robot][n][-2])
               for n in rg.PUBLISHED_PERF[robot]]
    entries.append(('tspfl (ours)', ours, f'{rg.performance_score(ours):.3f}'))
    entries.sort(key=lambda e: -float(e[2]))
    for name, c, score in entries:
        rows.append(f'{name:24s} {c["success"]:4d} {c["swingup_time"]:7.3f} '
                    f'{c["energy"]:9.4f} {c["tau_cost"]:9.4f} '
                    f'{c["tau_smoothness"]:9.6f} {c["velocity_cost"]:9.4f} '
                    f'{score:>6s}')
    scores = [float(e[2]) for e in entries if e[0] != 'tspfl (ours)']
    rows.append(f'published median {np.median(scores):.3f}; max |tau| '
                f'{ours["max_tau"]:.2f} N m')
    return rows


def rob_table(robot: str, ours: dict, details: dict, quick: bool) -> list:
    med, best = rg.published_median(robot), rg.published_best(robot)
    cols = [c for c in rg.CRITERIA if c in ours]
    rows = [f'\nRobustness v2, {robot} (% of runs; noise: % of levels with '
            f'more than half of the repetitions a success)'
            + (' [--quick: a subset of each sweep]' if quick else ''),
            f'{"":24s} ' + ' '.join(f'{rg.CRITERION_NAMES[c]:>13s}'
                                    for c in rg.CRITERIA) + f' {"score":>6s}']

    def line(name, f, score):
        return f'{name:24s} ' + ' '.join(
            f'{100 * f[c]:13.1f}' if c in f else f'{"-":>13s}'
            for c in rg.CRITERIA) + f' {score:>6s}'
    full = len(cols) == len(rg.CRITERIA)
    rows.append(line('tspfl (ours)', ours, f'{rg.robustness_score(ours):.3f}'
                     if full else '-'))
    rows.append(line('published best', best, '%.3f' % max(
        float(v[2]) for v in rg.PUBLISHED_ROB[robot].values())))
    rows.append(line('published median', med, '%.3f' % np.median(
        [float(v[2]) for v in rg.PUBLISHED_ROB[robot].values()])))
    for name, (_, _, score) in rg.PUBLISHED_ROB[robot].items():
        rows.append(line(f'  {name}', rg.published_fractions(robot, name),
                         score))
    target = rg.TARGETS[robot]
    below = [rg.CRITERION_NAMES[c] for c in cols if ours[c] < med[c] - 1e-12]
    if full:
        s = rg.robustness_score(ours)
        rows.append(f'target: score above {target:.2f}: '
                    f'{"met" if s > target else "not met"} ({s:.3f}); '
                    f'no criterion below the published median: '
                    f'{"met" if not below else "not met: " + ", ".join(below)}')
    else:
        rows.append(f'criteria below the published median: '
                    f'{", ".join(below) or "none"}')
    for c in cols:
        rows.append(f'  {c}: {details[c]}')
    return rows


def check() -> int:
    """The published scores recomputed from the published data."""
    bad = 0
    print('Performance v2: the score from the published criteria '
          '(5 digits: the criteria are rounded)')
    for robot in rg.PUBLISHED_PERF:
        for name, e in rg.PUBLISHED_PERF[robot].items():
            s = rg.performance_score(rg.published_perf_criteria(robot, name))
            ok = f'{s:.3f}' == e[-2]
            bad += not ok
            print(f'  {robot:8s} {name:24s} {s:.5f} published {e[-2]} '
                  f'({e[-1]:.5f}) {"match" if ok else "DIFFERENT"}')
    print('Robustness v2: fractions from the per-run results, the score '
          'from the fractions')
    for robot in rg.PUBLISHED_ROB:
        for name, (d, _, score) in rg.PUBLISHED_ROB[robot].items():
            f = rg.fractions_of_pattern(rg.PUBLISHED_PATTERNS[
                f'{robot}_{d}'])
            pct = tuple(round(100 * f[c], 1) for c in rg.CRITERIA)
            same = (f == rg.published_fractions(robot, name) and
                    pct == rg.PUBLISHED_ROB_PERCENT[(robot, name)])
            s = rg.robustness_score(f)
            ok = same and f'{s:.3f}' == score
            bad += not ok
            print(f'  {robot:8s} {name:24s} {" ".join(f"{x:5.1f}" for x in pct)}'
                  f'  {s:.3f} published {score} '
                  f'{"match" if ok else "DIFFERENT"}')
    print('all match' if not bad else f'{bad} differ')
    return 1 if bad else 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='acrobot,pendubot')
    ap.add_argument('--criteria', default='perf,' + ','.join(rg.CRITERIA))
    ap.add_argument('--quick', action='store_true',
                    help='every 4th value, 3 repetitions, 10 pulse profiles')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--estimator', default='',
                    choices=('', 'none', 'lowpass', 'ekf'),
                    help="the controller's estimator.kind (default: the "
                         "robot's config file's)")
    ap.add_argument('--hold-dwell', type=float, default=None,
                    help='s outside the hold region before the controller '
                         'leaves balancing (hold.dwell; default: the '
                         "robot's config file's)")
    ap.add_argument('--est', action='append', default=[],
                    metavar='NAME=VALUE',
                    help='an EstimatorSettings field (the estimator.* '
                         'parameter without its prefix), e.g. '
                         'use_velocity=false, disturbance=2; repeatable')
    ap.add_argument('--response-model', default='realaigym',
                    choices=('realaigym', 'tspfl'),
                    help="torque response: RealAIGym's on the torque applied "
                         "last, or tspfl_core.perturbation.Actuator's")
    ap.add_argument('--feedback', default='joint_torque',
                    choices=('joint_torque', 'task_acceleration'),
                    help="the plan's feedback: its joint-torque TVLQR, or "
                         'the task-space PFL law with a TVLQR on the task '
                         'acceleration')
    ap.add_argument('--replan', action='store_true',
                    help="re-planning on: the controller's re-plans are "
                         'planned in the worker and arrive after the '
                         'planning time (wall time as sim time)')
    ap.add_argument('--replan-latency', type=float, default=None,
                    help="s, the controller's replan.latency (default: the "
                         "robot's config file's)")
    ap.add_argument('--check', action='store_true',
                    help='recompute the published scores and exit')
    ap.add_argument('--out', default='',
                    help='also write the tables to this file')
    args = ap.parse_args(argv)
    if args.check:
        return check()
    robots = args.robots.split(',')
    criteria = args.criteria.split(',')
    for r in robots:
        if r not in rg.ROBOTS:
            ap.error(f'--robots: {r!r} is not one of {list(rg.ROBOTS)}')
    for c in criteria:
        if c != 'perf' and c not in rg.CRITERIA:
            ap.error(f'--criteria: {c!r} is not perf or one of '
                     f'{list(rg.CRITERIA)}')
    try:
        est_kw = estimator_overrides(args.est)
    except ValueError as exc:
        ap.error(f'--est: {exc}')
    settings = {r: controller_settings(r, args.estimator, est_kw,
                                       args.hold_dwell, args.replan,
                                       args.replan_latency)
                for r in robots}
    lines = header_lines(argv)
    for r in robots:
        lines.append(f'{r} controller (config/{r}.yaml, re-planning '
                     f'{"on" if args.replan else "off"}): '
                     f'{settings[r][0].estimator}; hold region '
                     f'{settings[r][0].hold_region}, dwell '
                     f'{settings[r][0].hold_dwell:g} s')
    print('\n'.join(lines), flush=True)
    plans, robs, summaries = {}, {}, {}
    for r in robots:
        robs[r] = robot_of(r)
        plans[r], summaries[r] = plan_for(
            r, log=lambda m: print(m, file=sys.stderr),
            feedback=args.feedback)
        s = summaries[r]
        lines.append(f'{r} ({robs[r].pattern}): plan {s["duration"]:.2f} s, '
                     f'goal level {s["level"]}, task {s["task"]}, tracked '
                     f'with {s["feedback"]} feedback, hold region '
                     f'{s["hold_region"]:g}: {s["message"]}')
        print(lines[-1], flush=True)
    shared = (robots, settings, args.response_model, plans)
    if 'perf' in criteria:
        for r in robots:
            T, X, U = simulate(robs[r], plans[r], settings[r],
                               Case(r, 'perf'), args.response_model)
            # RealAIGym's CSV rows: the last state dropped
            c = rg.performance_criteria(T[:-1], X[:-1], U)
            c['final_ok'] = rg.final_success(X[-1])
            lines += perf_table(r, c)
            print('\n'.join(perf_table(r, c)), flush=True)
    cases = [case for r in robots for c in criteria if c != 'perf'
             for case in cases_for(r, c, args.quick, args.seed)]
    if cases:
        t0 = time.perf_counter()
        results = []
        print(f'{len(cases)} runs on {args.jobs} worker(s)', file=sys.stderr,
              flush=True)
        if args.jobs > 1:
            # spawned (numba's OpenMP layer in this process forbids fork),
            # one thread each: --jobs is the CPU used
            os.environ['NUMBA_NUM_THREADS'] = '1'
            ctx = multiprocessing.get_context('spawn')
            with ctx.Pool(args.jobs, initializer=_init,
                          initargs=shared) as pool:
                for i, res in enumerate(pool.imap_unordered(
                        run_case, cases, chunksize=2)):
                    results.append(res)
                    if (i + 1) % 50 == 0:
                        print(f'  {i + 1}/{len(cases)} in '
                              f'{time.perf_counter() - t0:.0f} s',
                              file=sys.stderr, flush=True)
        else:
            _init(*shared)
            results = [run_case(c) for c in cases]
        wall = time.perf_counter() - t0
        for r in robots:
            ours, details = {}, {}
            for c in criteria:
                sel = [(case, ok) for case, ok, _, _ in results
                       if case.robot == r and case.criterion == c]
                if sel:
                    ours[c], details[c] = fraction_of(c, sel)
            table = rob_table(r, ours, details, args.quick)
            lines += table
            print('\n'.join(table), flush=True)
        per = np.median([w for *_, w in results])
        lines.append(f'\n{len(cases)} runs in {wall:.0f} s on {args.jobs} '
                     f'worker(s) (median {per:.2f} s per 10 s run); load '
                     f'average at the end '
                     f'{", ".join(f"{x:.2f}" for x in os.getloadavg())}')
        print(lines[-1])
    if args.out:
        Path(args.out).write_text('\n'.join(lines) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
