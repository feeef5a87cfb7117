"""Balanced swing-ups of the 5-link robots in an imperfect world.

One balanced plan per robot (goal level 4, config/<robot>.yaml's planner
settings, seed 1; kept in bench/.cache/ so a rerun skips the planning),
then the controller node's own logic (``ControllerCore``: the plan's
TVLQR, then the hold LQR, with the estimator chosen) runs it on the
simulator's plant (``tspfl_core.simulator.Simulator``) with one
imperfection at a time: velocity noise, position noise, delay of the
measurement, every link's mass and inertia off at once (random signs),
viscous friction, torque noise and torque response, and pushes at the
top. A case passes when every link is within 0.3 rad of upright at rest
at the end (10 s after the plan) on the true state.

    python bench/chain_robustness_bench.py --robots PAAAA
    python bench/chain_robustness_bench.py --robots PAAAA,PAPAA --estimator ekf
    python bench/chain_robustness_bench.py --robots PAAAA --cases vnoise --estimator none

The controller is configured once per run (``--estimator``, ``--dwell``)
and never told a case's noise level or delay.
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from run_header import run_header

from tspfl_controller.controller_core import ControllerCore, CoreSettings
from tspfl_controller.supervision import ReplanSettings
from tspfl_core.estimation import EstimatorSettings
from tspfl_core.goals import upright_deviation
from tspfl_core.model import Robot
from tspfl_core.perturbation import (ActuatorSettings, Perturbations, Push,
                                     SensorSettings)
from tspfl_core.plant import Plant, plant_links
from tspfl_core.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / 'bench' / '.cache'
PHYSICS_STEP, PERIOD = 0.001, 0.002
HOLD_TIME = 10.0          # s simulated after the plan
UPRIGHT = 0.3             # rad, every link, and rad/s, every joint, at the end


def balanced_plan(pattern: str, max_joint_speed: float = 0.0):
    """The robot's balanced plan from hanging at rest as the controller
    receives it (a TrackedPlan), planned once and cached; with
    ``max_joint_speed`` > 0 (rad/s) the refinement bounds every |q_i'|
    (refine.max_joint_speed)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    tail = f'_speed{max_joint_speed:g}' if max_joint_speed > 0 else ''
    path = CACHE / f'balanced_{pattern.lower()}_seed1{tail}.pickle'
    if path.exists():
        return pickle.loads(path.read_bytes())
    sys.path.insert(0, str(ROOT / 'bench'))
    from balance_bench import planner_params, search_options
    from builtin_interfaces.msg import Time  # noqa: F401 (message package)
    from std_msgs.msg import Header
    from tspfl_planner.planner_parameters import default_values, node_options
    from tspfl_planner.planning import VerifyOptions, plan_swing_up
    from tspfl_ros.messages import plan_to_msg, reference_from_msg
    robot = Robot.from_pattern(pattern)
    balance = node_options({**default_values(),
                            **planner_params(pattern)}).balance
    if max_joint_speed > 0:
        balance = replace(balance, refine=replace(
            balance.refine, max_joint_speed=max_joint_speed))
    verify = VerifyOptions()
    z = np.zeros(robot.n)
    t0 = time.perf_counter()
    out = plan_swing_up(robot, z, z, search_options(pattern), seed=1,
                        verify=verify, balance=balance)
    if not out.success:
        raise SystemExit(f'{pattern}: no balanced plan: {out.message}')
    print(f'{pattern}: planned in {time.perf_counter() - t0:.1f} s',
          file=sys.stderr)
    msg = plan_to_msg(robot, out, seed=1, header=Header(),
                      verify_step=verify.fine_step,
                      segment_tolerance=verify.segment_tolerance)
    tracked = reference_from_msg(robot, msg)
    path.write_bytes(pickle.dumps(tracked))
    return tracked


def scaled_links(robot: Robot, rng, fraction: float) -> Robot:
    """Every link's mass and inertia off by +-fraction (random signs)."""
    s = robot.spec
    signs = rng.choice([-1.0, 1.0], size=(2, robot.n))
    return plant_links(robot,
                       mass=[m * (1 + fraction * g)
                             for m, g in zip(s.masses, signs[0])],
                       inertia=[i * (1 + fraction * g)
                                for i, g in zip(s.inertias, signs[1])])


def cases(robot: Robot, only):
    """(criterion, label, plant, perturbations, pushes) for every case."""
    n = robot.n
    out = []
    for sigma in (0.01, 0.05, 0.1, 0.2, 0.3, 0.5):
        out.append(('vnoise', f'velocity noise {sigma:g} rad/s', None,
                    Perturbations(seed=1, sensor=SensorSettings(
                        velocity_noise=sigma)), ()))
    for sigma in (0.001, 0.005, 0.01):
        out.append(('qnoise', f'position noise {sigma:g} rad', None,
                    Perturbations(seed=1, sensor=SensorSettings(
                        position_noise=sigma)), ()))
    out.append(('qnoise', 'encoder 4096/turn, differentiated', None,
                Perturbations(seed=1, sensor=SensorSettings(
                    encoder_counts=4096, velocity_source='differentiated')),
                ()))
    for delay in (0.01, 0.02, 0.04):
        out.append(('delay', f'measurement delay {delay * 1e3:g} ms', None,
                    Perturbations(sensor=SensorSettings(delay=delay)), ()))
    rng = np.random.default_rng(7)
    for k in range(10):
        out.append(('model', f'mass and inertia +-10 % draw {k + 1}',
                    Plant.make(scaled_links(robot, rng, 0.10)), None, ()))
    for k in range(3):
        out.append(('model', f'mass and inertia +-25 % draw {k + 1}',
                    Plant.make(scaled_links(robot, rng, 0.25)), None, ()))
    for b in (0.01, 0.05, 0.1):
        out.append(('friction', f'viscous {b:g} N m s/rad', Plant.make(
            robot, viscous=b), None, ()))
    out.append(('friction', 'Coulomb 0.05 N m', Plant.make(
        robot, coulomb=0.05), None, ()))
    for sigma in (0.1, 0.4):
        out.append(('torque', f'torque noise {sigma:g} N m', None,
                    Perturbations(seed=1, actuator=ActuatorSettings(
                        torque_noise=sigma)), ()))
    for k in (0.5, 1.5):
        out.append(('torque', f'torque response {k:g}', None,
                    Perturbations(actuator=ActuatorSettings(response=k)),
                    ()))
    for joint, amp in ((1, 0.5), (1, 1.0), (0, 0.5)):
        out.append(('push', f'push {amp:g} N m 0.1 s on joint {joint + 1}',
                    None, None, ((joint, amp),)))
    return [c for c in out if not only or c[0] in only]


def run_case(robot, tracked, settings, plant, perturbations, pushes):
    """(passed, final deviation rad, final speed rad/s, mode at the end)."""
    sim = Simulator(robot, PHYSICS_STEP, tracked.trajectory.q[0],
                    tracked.trajectory.dq[0], plant=plant,
                    perturbations=perturbations,
                    period_steps=round(PERIOD / PHYSICS_STEP))
    core = ControllerCore(robot, settings, replan=ReplanSettings(
        enabled=False))
    duration = tracked.trajectory.duration
    for joint, amp in pushes:       # 1 s after the plan's end, at the top
        sim.push(Push(joint, amp, duration + 1.0, 0.1))
    core.plan_received(core.prepare(tracked), 'bench')
    tau = np.zeros(robot.n)
    steps = int(round((duration + HOLD_TIME) / PERIOD))
    for _ in range(steps):
        q, dq = sim.measured
        o = core.joint_state(sim.time_ns, q, dq, now=0.0)
        if o.commands:
            tau = o.commands[-1][1]
        try:
            sim.advance(tau, round(PERIOD / PHYSICS_STEP))
        except ValueError:
            return False, math.inf, math.inf, core.mode
    dev = upright_deviation(sim.q)
    speed = float(np.max(np.abs(sim.dq)))
    return dev < UPRIGHT and speed < UPRIGHT, dev, speed, core.mode


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='PAAAA')
    ap.add_argument('--cases', default='',
                    help='comma-separated criteria (vnoise, qnoise, delay, '
                         'model, friction, torque, push); default all')
    ap.add_argument('--estimator', default='ekf',
                    choices=('none', 'lowpass', 'ekf'))
    ap.add_argument('--dwell', type=float, default=0.02,
                    help='s, hold.dwell')
    ap.add_argument('--process-noise', type=float, default=1.0,
                    help='rad/s^2, estimator.process_noise')
    ap.add_argument('--position-noise', type=float, default=1e-3,
                    help='rad, estimator.position_noise')
    ap.add_argument('--velocity-noise', type=float, default=0.1,
                    help='rad/s, estimator.velocity_noise')
    ap.add_argument('--positions-only', action='store_true',
                    help='estimator.use_velocity false')
    ap.add_argument('--max-joint-speed', type=float, default=0.0,
                    help="rad/s, the plan's bound on every |q_i'| "
                         '(refine.max_joint_speed; 0: none)')
    ap.add_argument('--disturbance', type=float, default=0.0,
                    help='N m/sqrt(s), estimator.disturbance')
    args = ap.parse_args(argv)
    only = set(args.cases.split(',')) if args.cases else set()
    print(run_header('bench/chain_robustness_bench.py', argv), flush=True)
    # the controller's one configuration: a Kalman filter that expects a
    # little noise; it is not told any case's level
    estimator = EstimatorSettings(
        kind=args.estimator, position_noise=args.position_noise,
        velocity_noise=args.velocity_noise,
        process_noise=args.process_noise,
        use_velocity=not args.positions_only, disturbance=args.disturbance)
    settings = CoreSettings(estimator=estimator, hold_dwell=args.dwell,
                            physics_step=PHYSICS_STEP)
    for pattern in args.robots.split(','):
        robot = Robot.from_pattern(pattern)
        tracked = balanced_plan(pattern, args.max_joint_speed)
        fastest = float(np.max(np.abs(tracked.trajectory.dq)))
        print(f'\n{pattern}: plan {tracked.trajectory.duration:.2f} s, '
              f'fastest joint {fastest:.1f} rad/s, estimator {estimator}, '
              f'dwell {args.dwell:g} s')
        print(f'  {"case":44s} {"ok":>3s} {"dev rad":>9s} {"speed":>8s}')
        passed = {}
        for crit, label, plant, pert, pushes in cases(robot, only):
            t0 = time.perf_counter()
            ok, dev, speed, mode = run_case(robot, tracked, settings, plant,
                                            pert, pushes)
            passed.setdefault(crit, []).append(ok)
            print(f'  {label:44s} {"yes" if ok else "no":>3s} {dev:9.2e} '
                  f'{speed:8.2e}  ({time.perf_counter() - t0:.0f} s)',
                  flush=True)
        print('  ' + ', '.join(f'{c} {sum(v)}/{len(v)}'
                               for c, v in passed.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
