"""Balanced swing-ups (goal level 4): success, time, and robustness.

For each robot and seed, one planning request as the planner node makes it
(search options from config/<robot>.yaml, the node's refinement and
balance defaults), in this process. Then, for every verified plan, check
(b) again with the start perturbed and the plant's masses and inertias off
while the controller keeps the nominal plan and gains (it is not told).

    python bench/balance_bench.py --robots PAAAA --seeds 1-10
    python bench/balance_bench.py --robots PA --seeds 1-3 --guesses linear
    python bench/balance_bench.py --robots PAPAA --seeds 1 --linear-duration 12
    python bench/balance_bench.py --robots PAAAA --seeds 1 --max-joint-speed 8
    python bench/balance_bench.py --robots PAAAA --seeds 1 --multiplier-step primal

Prints one table of requests and one of robustness; the limit it is
judged against is printed with it (median request time under 60 s).
"speed" is the plan's fastest joint, max |q_i'| over the plan in rad/s.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from tspfl_core.goals import GoalSpec, LEVEL_BALANCED, com_angle_range
from tspfl_core.model import Robot
from tspfl_planner.balanced import check_balanced
from tspfl_planner.planner_parameters import default_values, node_options
from tspfl_planner.planning import VerifyOptions, plan_swing_up
from tspfl_planner.search import SearchOptions

ROOT = Path(__file__).resolve().parents[1]
LIMIT_MEDIAN = 60.0     # s, the target for a whole PAAAA request
OFFSETS = (0.01, 0.05)  # rad added to every joint of the start
MASS_ERRORS = (-0.01, 0.01, 0.05)


def planner_params(pattern: str) -> dict:
    cfg = yaml.safe_load((ROOT / 'config' / f'{pattern.lower()}.yaml')
                         .read_text())
    return cfg['planner']['ros__parameters']


def search_options(pattern: str) -> SearchOptions:
    params = planner_params(pattern)
    search = {k.split('.', 1)[1]: v for k, v in params.items()
              if k.startswith('search.')}
    if 'action_half_width' in search:
        search['action_half_width'] = tuple(search['action_half_width'])
    goal = {k.split('.', 1)[1]: v for k, v in params.items()
            if k.startswith('goal.')}
    goal['level'] = LEVEL_BALANCED
    return SearchOptions().with_overrides(goal=GoalSpec(**goal), **search)


def plant_with_mass_error(pattern: str, error: float) -> Robot:
    s = Robot.from_pattern(pattern).spec
    return Robot.from_pattern(
        pattern, mass=[m * (1 + error) for m in s.masses],
        length=list(s.lengths),
        inertia=[i * (1 + error) for i in s.inertias],
        com_distance=list(s.com_distances),
        torque_limit=list(s.torque_limits))


def seeds_of(text: str):
    if '-' in text:
        a, b = text.split('-')
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(',')]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='PAAAA')
    ap.add_argument('--seeds', default='1-10')
    ap.add_argument('--guesses', default='',
                    help="warm starts in order, 'search' and 'linear' "
                         "(default: refine.guesses of the robot's config)")
    ap.add_argument('--linear-duration', type=float, default=0.0,
                    help='s, horizon of the straight-line guess (default: '
                         "refine.linear_duration of the robot's config)")
    ap.add_argument('--max-time', type=float, default=900.0,
                    help='s, budget of one request')
    ap.add_argument('--max-joint-speed', type=float, default=0.0,
                    help="rad/s, the refinement's bound on every |q_i'| "
                         '(refine.max_joint_speed; default 0: none)')
    ap.add_argument('--multiplier-step', default='',
                    help="IPOPT's alpha_for_y (refine.multiplier_step; "
                         "default: the robot's config, else its default)")
    ap.add_argument('--coarse-substeps', type=int, default=0,
                    help='RK4 steps per interval of the first solve '
                         '(refine.coarse_substeps; default: its default)')
    args = ap.parse_args(argv)
    verify = VerifyOptions()
    rows, robust = [], []
    for pattern in args.robots.split(','):
        # the planner node's own options from the config, then the flags
        base = node_options({**default_values(),
                             **planner_params(pattern)}).balance
        r = base.refine
        balance = replace(base, refine=replace(
            r, shooting=replace(r.shooting, multiplier_step=(
                args.multiplier_step or r.shooting.multiplier_step)),
            guesses=(tuple(args.guesses.split(',')) if args.guesses
                     else r.guesses),
            linear_duration=args.linear_duration or r.linear_duration,
            max_joint_speed=args.max_joint_speed,
            coarse_substeps=args.coarse_substeps or r.coarse_substeps))
        robot = Robot.from_pattern(pattern)
        opts = search_options(pattern).with_overrides(max_time=args.max_time)
        z = np.zeros(robot.n)
        for seed in seeds_of(args.seeds):
            t0 = time.perf_counter()
            out = plan_swing_up(robot, z, z, opts, seed=seed, verify=verify,
                                balance=balance,
                                log=lambda m: print(f'  {m}',
                                                    file=sys.stderr))
            wall = time.perf_counter() - t0
            plan = out.plan
            ref = plan.refinement if plan is not None else None
            q = plan.trajectory.q if plan is not None else np.zeros((1, 1))
            dq = plan.trajectory.dq if plan is not None else np.zeros(1)
            row = dict(robot=pattern, seed=seed, ok=out.success, wall=wall,
                       level=out.level,
                       warm=ref.warm_start if ref else '-',
                       iterations=ref.iterations if ref else 0,
                       solves='+'.join(str(x.iterations) for x in ref.solves)
                       if ref else '',
                       duration=plan.duration if plan is not None else 0.0,
                       refine_time=ref.time if ref else 0.0,
                       winding=float(np.max(np.abs(q[:, 1:])))
                       if q.shape[1] > 1 else 0.0,
                       speed=float(np.max(np.abs(dq))),
                       com_turns=com_angle_range(robot, q) / (2 * math.pi)
                       if plan is not None else 0.0,
                       peak=float(np.max(out.closed_loop.max_torque))
                       if out.closed_loop is not None else math.nan,
                       message=out.message)
            rows.append(row)
            print(f'{pattern} seed {seed}: {"OK" if out.success else "no"} '
                  f'in {wall:.1f} s: {out.message[:160]}', file=sys.stderr,
                  flush=True)
            if not out.success:
                continue
            cases = [(f'offset {d:g} rad', robot, np.full(robot.n, d))
                     for d in OFFSETS]
            cases += [(f'mass {100 * e:+g} %', plant_with_mass_error(
                pattern, e), None) for e in MASS_ERRORS]
            for label, plant, offset in cases:
                cl = check_balanced(robot, plan, physics_step=verify.fine_step,
                                    control_period=verify.control_period,
                                    hold_time=balance.hold_time,
                                    goal=plan.result.options.goal,
                                    plant=plant, start_offset=offset)
                robust.append(dict(robot=pattern, seed=seed, case=label,
                                   ok=cl.level >= LEVEL_BALANCED,
                                   deviation=cl.final_deviation,
                                   peak=float(np.max(cl.max_torque))))
    print('\nRequests (goal level 4, one per seed)')
    print(f'{"robot":6s} {"seed":>4s} {"ok":>3s} {"time s":>7s} '
          f'{"warm":>6s} {"iter":>5s} {"refine s":>8s} {"wind rad":>8s} '
          f'{"COM turns":>9s} {"peak Nm":>7s} {"speed":>6s} {"plan s":>6s}  '
          f'solves')
    for r in rows:
        print(f'{r["robot"]:6s} {r["seed"]:4d} {"yes" if r["ok"] else "no":>3s}'
              f' {r["wall"]:7.1f} {r["warm"]:>6s} {r["iterations"]:5d} '
              f'{r["refine_time"]:8.1f} {r["winding"]:8.2f} '
              f'{r["com_turns"]:9.2f} {r["peak"]:7.2f} {r["speed"]:6.2f} '
              f'{r["duration"]:6.2f}'
              f'  {r["solves"]}')
    for pattern in args.robots.split(','):
        mine = [r for r in rows if r['robot'] == pattern]
        ok = [r for r in mine if r['ok']]
        times = [r['wall'] for r in mine]
        print(f'{pattern}: {len(ok)} of {len(mine)} verified balanced; '
              f'request time median {statistics.median(times):.1f} s, worst '
              f'{max(times):.1f} s (limit: median under {LIMIT_MEDIAN:g} s: '
              f'{"met" if statistics.median(times) < LIMIT_MEDIAN else "not met"})'
              f'; iterations median '
              f'{statistics.median([r["iterations"] for r in mine]):.0f}')
    if robust:
        print('\nRobustness of the verified plans (check (b) again, the '
              'controller not told)')
        for case in sorted({r['case'] for r in robust}):
            sel = [r for r in robust if r['case'] == case]
            print(f'  {case:16s} balanced after the hold: '
                  f'{sum(r["ok"] for r in sel)} of {len(sel)}; worst '
                  f'deviation {max(r["deviation"] for r in sel):.2e} rad; '
                  f'peak torque {max(r["peak"] for r in sel):.2f} N m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
