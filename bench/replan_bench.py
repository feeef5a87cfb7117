"""Re-plans from states near a plan: how often and how fast a balanced
re-plan comes back, warm-started from the plan ('plan' guess) against the
guesses without it.

For each robot: its balanced plan from hanging at rest (config/<robot>.yaml's
planner settings with goal level 4, as the planner node plans the
request), then
``--starts`` seeded starts, each a state of the plan at a uniform random
time of its swing (before it arrives upright at rest: from there on a
push is the hold's to absorb, or too large for any plan near this one)
with every joint moved by up to +-``--angle`` rad and +-``--rate`` rad/s
(angles wrapped into [-pi, pi], as the controller sends them). Each
start is planned twice, as the planner node would: with the plan as its
reference (refine.guesses with 'plan' first), and without ('linear', then
'search'). A re-plan counts when it passes both checks (verified
balanced). Times are whole requests (refinement and checks), in this
process, on this machine.

    python bench/replan_bench.py --robots acrobot,paaaa --starts 10
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from run_header import run_header

ROOT = Path(__file__).resolve().parents[1]
#: limits: the median request time from a start near the plan (s)
LIMITS = {'PA': 1.0, 'PAAAA': 3.0}


def robot_and_options(name: str):
    from tspfl_core.model import Robot, make_spec
    from tspfl_planner.planner_parameters import default_values, node_options
    cfg = yaml.safe_load((ROOT / 'config' / f'{name}.yaml').read_text())
    s = cfg['/**']['ros__parameters']
    kw = {k: s[f'robot.{k}'] for k in ('mass', 'length', 'inertia',
                                       'com_distance', 'torque_limit')
          if f'robot.{k}' in s}
    robot = Robot(make_spec(s['robot.pattern'], **kw))
    # balanced plans (goal level 4) whatever the file's goal.level
    opts = node_options({**default_values(),
                         **cfg['planner']['ros__parameters'],
                         'goal.level': 4})
    return robot, opts


def arrival_time(traj, angle: float = 0.01, rate: float = 0.1) -> float:
    """s, from when on the plan stays within ``angle`` rad of upright
    (every link) and ``rate`` rad/s (every joint)."""
    from tspfl_core.goals import upright_deviation
    out = np.array([upright_deviation(q) > angle or np.max(np.abs(dq)) > rate
                    for q, dq in zip(traj.q, traj.dq)])
    moving = np.nonzero(out)[0]
    return float(traj.t[moving[-1] + 1]) if moving.size and \
        moving[-1] + 1 < traj.t.size else float(traj.duration)


def request(robot, opts, q0, dq0, guesses, reference=None):
    from tspfl_planner.planning import plan_swing_up
    balance = replace(opts.balance, refine=replace(opts.balance.refine,
                                                   guesses=guesses))
    t0 = time.perf_counter()
    out = plan_swing_up(robot, q0, dq0, opts.search, seed=opts.seed,
                        verify=opts.verify, balance=balance, attempts=1,
                        reference=reference)
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='acrobot,paaaa')
    ap.add_argument('--starts', type=int, default=10)
    ap.add_argument('--angle', type=float, default=0.2, help='rad')
    ap.add_argument('--rate', type=float, default=1.0, help='rad/s')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--without', action='store_true',
                    help="also plan each start without the 'plan' guess")
    args = ap.parse_args(argv)
    print(run_header('bench/replan_bench.py', argv), flush=True)
    rows = []
    for name in args.robots.split(','):
        robot, opts = robot_and_options(name)
        z = np.zeros(robot.n)
        base, wall = request(robot, opts, z, z, ('linear', 'search'))
        if not base.success:
            print(f'{name}: no plan from hanging: {base.message}')
            continue
        traj = base.plan.trajectory
        arrival = arrival_time(traj)
        print(f'\n{name} ({robot.pattern}): the plan from hanging, '
              f'{traj.duration:.2f} s, upright at rest from t = '
              f'{arrival:.2f} s, planned in {wall:.1f} s')
        rng = np.random.default_rng(args.seed)
        kinds = [('plan', ('plan', 'linear', 'search'))]
        if args.without:
            kinds.append(('no plan', ('linear', 'search')))
        got = {k: [] for k, _ in kinds}
        for i in range(args.starts):
            t = float(rng.uniform(0.0, arrival))
            s = traj.at(t)
            q0 = s.q + rng.uniform(-args.angle, args.angle, robot.n)
            dq0 = s.dq + rng.uniform(-args.rate, args.rate, robot.n)
            q0 = (q0 + np.pi) % (2 * np.pi) - np.pi
            for kind, guesses in kinds:
                out, wall = request(robot, opts, q0, dq0, guesses,
                                    reference=traj)
                got[kind].append((out.success, wall))
                print(f'  start {i + 1:2d} at t = {t:5.2f} s  {kind:8s} '
                      f'{"balanced" if out.success else "failed":8s} '
                      f'{wall:6.2f} s  {out.message[:110]}', flush=True)
        for kind, _ in kinds:
            ok = [w for s, w in got[kind] if s]
            walls = [w for _, w in got[kind]]
            rows.append((name, robot.pattern, kind, len(ok), len(walls),
                         float(np.median(walls)),
                         float(np.median(ok)) if ok else float('nan')))
    print('\nrobot     pattern  guess     balanced  median s  median s '
          '(balanced)  limit')
    for name, pattern, kind, k, n, med, med_ok in rows:
        limit = LIMITS.get(pattern)
        judged = ('' if limit is None or kind != 'plan' else
                  f'{limit:g} s: {"met" if med < limit else "not met"}')
        print(f'{name:9s} {pattern:8s} {kind:9s} {k:2d} of {n:<3d} '
              f'{med:8.2f}  {med_ok:8.2f}            {judged}')
    print(f'load at the end {os.getloadavg()[0]:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
