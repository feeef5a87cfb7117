"""Swing-up planning benchmark: each configuration over several seeds.

    python bench/plan_bench.py                      # the full table (long)
    python bench/plan_bench.py --only PAAAA --seeds 5
    python bench/plan_bench.py --quick              # 2 seeds, short budget

Prints, per configuration: how many seeds the search brought to goal level
1, 2, 3 ("found"), how many plans passed both checks (segments and closed
loop: "verified"), median and worst wall time of the search, median wall
time of the whole request (search, then, for a plan that reached the
goal, the segment check, the feedback design and the closed-loop check),
children simulated (with the default lazy evaluation only those Algorithm 2
could keep, in whole batches and at least max(2 B, 256) per depth: see
tspfl_planner.search._evaluate_depth), simulations per second and the ratio
to the paper's ~1.9 million.
Targets, PAAAA at level 1: under 10 s median at the paper's N, K,
D; under 1 s with tuned settings. Timings on a shared 2-core machine vary
(+-40 %); compare rows of the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

from tspfl_core.model import Robot
from tspfl_planner.planning import plan_swing_up
from tspfl_planner.search import SearchOptions

PAPER_SIMULATIONS = 1.9e6

TUNED = SearchOptions()                       # the paper's energy metric
COM = TUNED.with_overrides(energy='com')      # COM-energy metric
EVERY = COM.with_overrides(evaluation='all')  # every child simulated
LITERAL = SearchOptions.paper_literal()
#: (label, pattern, options, robot keyword arguments); "tuned" rows use the
#: search settings of config/<robot>.yaml
CONFIGS = [
    ('AAAAA tuned (COM energy)', 'AAAAA', COM, {}),
    ('AAAAA COM, every child', 'AAAAA', EVERY, {}),
    ('AAAAA total energy', 'AAAAA', TUNED, {}),
    ('AAAAA paper-literal', 'AAAAA', LITERAL, {}),
    ('PAAAA tuned (COM energy)', 'PAAAA', COM, {}),
    ('PAAAA COM, every child', 'PAAAA', EVERY, {}),
    ('PAAAA total energy', 'PAAAA', TUNED, {}),
    ('PAAAA paper-literal', 'PAAAA', LITERAL, {}),
    ('PAAAA fast (N=5, K=4, COM)', 'PAAAA',
     COM.with_overrides(actions_per_dim=5, branching=4.0), {}),
    ('PAAAA fast (N=7, K=4, COM)', 'PAAAA',
     COM.with_overrides(actions_per_dim=7, branching=4.0), {}),
    ('PAAAA fast (N=7, K=3, COM)', 'PAAAA',
     COM.with_overrides(actions_per_dim=7, branching=3.0), {}),
    ('PAAAA fast (N=7, K=2, COM)', 'PAAAA',
     COM.with_overrides(actions_per_dim=7, branching=2.0), {}),
    ('PAAAA N=5 K=8 hdrm 0.2 tol 1e-4', 'PAAAA',
     COM.with_overrides(actions_per_dim=5, branching=8.0, goal_headroom=0.2,
                        tolerance=1e-4), {}),
    ('PAPAA tuned (COM energy)', 'PAPAA', COM, {}),
    ('PAPAA COM, every child', 'PAPAA', EVERY, {}),
    ('PAPAA paper-literal', 'PAPAA', LITERAL, {}),
    ('PAPAP tuned (COM energy)', 'PAPAP', COM, {}),
    ('PAPAP COM, every child', 'PAPAP', EVERY, {}),
    ('PAPAP paper-literal', 'PAPAP', LITERAL, {}),
    ('PAAAA level 2 (COM energy)', 'PAAAA', COM.with_overrides(
        depth_limit=200, goal=TUNED.goal.__class__(level=2)), {}),
    ('PA Acrobot, theta_com', 'PA', TUNED.with_overrides(
        task='theta_com', action_half_width=(1.5,), depth_limit=200), {}),
    ('PA Acrobot, theta_end', 'PA', TUNED.with_overrides(
        task='theta_end', action_half_width=(1.5,), depth_limit=200), {}),
    ('PAA 3-link', 'PAA', TUNED, {}),
    ('PAAAAAA 7-link (COM energy)', 'PAAAAAA', COM, {}),
    ('PAAAA 1-DOF theta_com', 'PAAAA',
     TUNED.with_overrides(task='theta_com', action_half_width=(1.5,)), {}),
]


def run(label, pattern, opts, robot_kw, seeds, max_time):
    robot = Robot.from_pattern(pattern, **robot_kw)
    opts = opts.with_overrides(max_time=max_time)
    z = np.zeros(robot.n)
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        out = plan_swing_up(robot, z, z, opts, seed=seed)
        wall = time.perf_counter() - t0
        res = out.plan.result
        rows.append(dict(seed=seed, level=res.level, verified=out.success,
                         search_time=res.stats.wall_time, wall=wall,
                         sims=res.stats.children_simulated,
                         per_depth=res.stats.candidates
                         / max(res.stats.depth_reached, 1),
                         rate=res.stats.simulations_per_second,
                         depth=res.stats.depth_reached,
                         winding=float(np.max(res.winding[1:]))
                         if robot.n > 1 else 0.0,
                         message=out.message))
        print(f'  {label:32s} seed {seed}: level {res.level}, verified '
              f'{out.success}, search {res.stats.wall_time:6.1f} s, depth '
              f'{res.stats.depth_reached}: {out.message[:110]}',
              file=sys.stderr, flush=True)
    return rows


def table(results):
    head = (f'{"configuration":32s} {"seeds":>5s} {"L1":>3s} {"L2":>3s} '
            f'{"L3":>3s} {"verif":>5s} {"median s":>8s} {"worst s":>8s} '
            f'{"total s":>7s} '
            f'{"sims (med)":>10s} {"cand/depth":>10s} {"sims/s":>8s} '
            f'{"/1.9M":>6s} {"wind":>5s}')
    lines = [head, '-' * len(head)]
    for label, rows in results:
        times = [r['search_time'] for r in rows]
        sims = statistics.median(r['sims'] for r in rows)
        rate = statistics.median(r['rate'] for r in rows)
        count = [sum(r['level'] >= k for r in rows) for k in (1, 2, 3)]
        lines.append(
            f'{label:32s} {len(rows):5d} {count[0]:3d} {count[1]:3d} '
            f'{count[2]:3d} {sum(r["verified"] for r in rows):5d} '
            f'{statistics.median(times):8.1f} {max(times):8.1f} '
            f'{statistics.median(r["wall"] for r in rows):7.1f} '
            f'{sims:10.0f} '
            f'{statistics.median(r["per_depth"] for r in rows):10.0f} '
            f'{rate:8.0f} {sims / PAPER_SIMULATIONS:6.2f} '
            f'{statistics.median(r["winding"] for r in rows):5.1f}')
    lines.append('L1..L3: seeds whose search reached goal level 1..3; verif: '
                 'plans that passed the segment and closed-loop checks; '
                 'median/worst s: the search; total s: median of the whole '
                 'request (the checks run only for plans that reached the '
                 'goal); '
                 'cand/depth: node-action pairs per depth (B N^p, whatever '
                 'the number of links); wind: median largest |q_i| (i >= 2, '
                 'rad) along the plan.')
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--max-time', type=float, default=60.0,
                    help='s per search (timeouts count as failures)')
    ap.add_argument('--only', default='',
                    help='run configurations whose label contains this '
                         '(several: comma-separated)')
    ap.add_argument('--quick', action='store_true',
                    help='2 seeds and a 30 s budget')
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.max_time = 2, 30.0
    results = []
    load0 = os.getloadavg()[0]
    for label, pattern, opts, kw in CONFIGS:
        if args.only and not any(part in label
                                 for part in args.only.split(',')):
            continue
        results.append((label, run(label, pattern, opts, kw,
                                   range(args.seeds), args.max_time)))
    print(table(results))
    print(f'load average (1 min) {load0:.1f} at the start, '
          f'{os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores')


if __name__ == '__main__':
    main()
