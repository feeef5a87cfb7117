"""How long a request takes to be answered against its max_planning_time,
for overrides that make the work per depth large.

    python bench/budget_bench.py                 # every case, budget 1 s
    python bench/budget_bench.py --budget 2 --only huge-B

Each case runs ``planning.plan_swing_up`` as the planner node does (node
defaults, the request's overrides, 3 attempts) and prints the wall time
from the call to the answer, the budget, the overshoot, the code and the
message. The search checks the clock between pieces of a depth
(``search.NODE_CHUNK`` nodes, children in pieces of about
``search.CHUNK_SECONDS``), the checks where they poll, so the overshoot is
about one piece plus the densified plan of the best leaf. Wall time on a
shared 2-core machine varies; compare rows of one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tspfl_core.model import Robot
from tspfl_planner import planning
from tspfl_planner.balanced import BalanceOptions
from tspfl_planner.planner_parameters import NODE_DEFAULTS
from tspfl_planner.planning import VerifyOptions, plan_swing_up

CODES = {getattr(planning, n): n for n in dir(planning)
         if n.startswith('ERROR_')}

#: (label, pattern, SearchOptions overrides)
CASES = [
    ('defaults', 'PAAAA', {}),
    ('B=4e5 N=5', 'PAAAA', dict(nodes_per_depth=400_000,
                                actions_per_dim=5)),
    ('B=2e5 N=7', 'PAAAA', dict(nodes_per_depth=200_000,
                                actions_per_dim=7)),
    ('B=4e5 N=5 all', 'PAAAA', dict(nodes_per_depth=400_000,
                                    actions_per_dim=5, evaluation='all')),
    ('B=4e5 rk4 1ms', 'PAAAA', dict(nodes_per_depth=400_000,
                                    actions_per_dim=5, integrator='rk4',
                                    substep=0.001)),
    ('dT=5s B=2000', 'PAAAA', dict(step_duration=5.0, nodes_per_depth=2000,
                                   depth_limit=100000)),
    ('Acrobot B=1e6 N=9', 'PA', dict(task='theta_com',
                                     action_half_width=(1.5,),
                                     actions_per_dim=9,
                                     nodes_per_depth=1_000_000,
                                     depth_limit=200)),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--budget', type=float, default=1.0, help='s')
    ap.add_argument('--only', default='', help='cases whose label has this')
    ap.add_argument('--seed', type=int, default=1)
    args = ap.parse_args()
    print(f'{"case":18s} {"budget":>7s} {"answer":>7s} {"over":>6s}  code: '
          f'message')
    for label, pattern, overrides in CASES:
        if args.only and args.only not in label:
            continue
        robot = Robot.from_pattern(pattern)
        opts = NODE_DEFAULTS.with_overrides(max_time=args.budget,
                                            **overrides).validate()
        planning.warm_up(robot, opts, BalanceOptions())   # as the node does
        z = np.zeros(robot.n)
        t0 = time.perf_counter()
        out = plan_swing_up(robot, z, z, opts, seed=args.seed,
                            verify=VerifyOptions(), attempts=3)
        took = time.perf_counter() - t0
        print(f'{label:18s} {args.budget:7.2f} {took:7.2f} '
              f'{took - args.budget:+6.2f}  {CODES[out.code]}: '
              f'{out.message[:90]}', flush=True)


if __name__ == '__main__':
    main()
