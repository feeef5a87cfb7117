"""Goal level 2 for PAAAA (not reached yet): the settings tried.

    python bench/level2_tries.py [--seeds 3] [--only 'K=8,speed']

Each row is the COM-energy search with goal level 2 (which turns the
whirl bound |q_i| <= pi, i >= 2, on as a hard constraint along every step),
D = 200 unless the row says otherwise, and one change; each seed runs the
whole request (search, and the checks if the goal was met). Prints, per row
and seed, the level reached, the depth and how the search ended. No row has
reached level 2 (docs/planner.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tspfl_core.goals import GoalSpec
from tspfl_core.model import Robot
from tspfl_planner.planning import plan_swing_up
from tspfl_planner.search import SearchOptions

BASE = SearchOptions(energy='com', depth_limit=200, max_time=60.0,
                     goal=GoalSpec(level=2))
#: (label, overrides of BASE)
TRIES = [
    ('K=8', dict(branching=8.0)),
    ('K=20', dict(branching=20.0)),
    ('K=8, dT=0.05 s, D=400', dict(branching=8.0, step_duration=0.05,
                                   depth_limit=400)),
    ('speed <= 10 rad/s', dict(max_joint_speed=10.0)),
    ('speed <= 10 rad/s, goal_weight 1, D=300',
     dict(max_joint_speed=10.0, goal_weight=1.0, depth_limit=300)),
    ('speed <= 15 rad/s, D=300', dict(max_joint_speed=15.0, depth_limit=300)),
    ('posture_weight 1', dict(posture_weight=1.0)),
    ('pruning_alpha 1', dict(pruning_alpha=1.0)),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--only', default='',
                    help='rows whose label contains this (comma-separated)')
    args = ap.parse_args(argv)
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    print(f'{"settings":40s} {"seed":>4s} {"level":>5s} {"depth":>5s} '
          f'{"search s":>8s} {"children":>9s}  outcome')
    for label, kw in TRIES:
        if args.only and not any(part in label
                                 for part in args.only.split(',')):
            continue
        opts = BASE.with_overrides(**kw)
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            out = plan_swing_up(robot, z, z, opts, seed=seed)
            res = out.plan.result
            print(f'{label:40s} {seed:4d} {res.level:5d} '
                  f'{res.stats.depth_reached:5d} {res.stats.wall_time:8.1f} '
                  f'{res.stats.children_simulated:9d}  {res.message[:60]} '
                  f'({time.perf_counter() - t0:.1f} s in all)', flush=True)


if __name__ == '__main__':
    main()
