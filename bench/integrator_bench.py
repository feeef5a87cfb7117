#!/usr/bin/env python3
"""Child integration in the search: cost against accuracy, on real states.

    source .venv/bin/activate
    python bench/integrator_bench.py [--robot PAAAA] [--depth 40]

States, torques and held segments are taken from a search: every 50th child
of each depth of a PAAAA search with the default options, but every child
simulated (evaluation='all'), so they include the whirling states of a
swing-up. Each integrator integrates all of them
over one dT (0.15 s); the error is the largest |q| or |q'| difference at the
segment's end from the same kernel's RK4 at 0.2 ms, and "> tol" counts the
segments that would miss the planner's segment check (5e-3 rad, rad/s).
CPU time (both threads' process time, not wall time: the machine is
shared) per child. Compare rows of one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tspfl_core import kernels
from tspfl_core.model import Robot
from tspfl_planner import search as search_module
from tspfl_planner.search import SearchOptions

SEGMENT_TOLERANCE = 5e-3
ROWS = [
    ('rk4 10 ms (paper-literal)', dict(integrator='rk4', substep=0.01)),
    ('rk4 5 ms, <= 0.25 rad/step', dict(integrator='rk4', substep=0.005,
                                        angle_step=0.25)),
    ('dopri5 tol 1e-4', dict(integrator='dopri5', substep=0.03,
                             tolerance=1e-4)),
    ('dopri5 tol 3e-5 (default)', dict(integrator='dopri5', substep=0.03,
                                       tolerance=3e-5)),
    ('dopri5 tol 1e-5', dict(integrator='dopri5', substep=0.03,
                             tolerance=1e-5)),
]


def harvest(robot, depth, seed):
    """Every 50th child the search integrates, over ``depth`` depths."""
    got = []
    original = kernels.simulate_batch

    def recording(p, q, dq, tau, **kw):
        got.append((q[::50].copy(), dq[::50].copy(), tau[::50].copy()))
        return original(p, q, dq, tau, **kw)
    search_module.kernels.simulate_batch = recording
    try:
        z = np.zeros(robot.n)
        # every child simulated: each batch is then one whole depth
        search_module.search(robot, z, z, SearchOptions(
            depth_limit=depth, max_time=600.0, evaluation='all'), seed=seed)
    finally:
        search_module.kernels.simulate_batch = original
    return tuple(np.vstack([g[i] for g in got]) for i in range(3))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robot', default='PAAAA')
    ap.add_argument('--depth', type=int, default=40)
    ap.add_argument('--seed', type=int, default=1)
    args = ap.parse_args(argv)
    robot = Robot.from_pattern(args.robot)
    p = kernels.chain_params(robot)
    q, dq, tau = harvest(robot, args.depth, args.seed)
    dT = SearchOptions().step_duration
    ref_q, ref_dq, *_ = kernels.simulate_batch(p, q, dq, tau, duration=dT,
                                               substep=0.0002)
    print(f'{len(q)} segments of {dT} s from a {args.robot} search '
          f'(depth {args.depth}, seed {args.seed}); reference RK4 0.2 ms')
    print(f'{"integrator":30s} {"CPU us/child":>12s} {"steps":>6s} '
          f'{"err median":>10s} {"err p99":>8s} {"err max":>8s} '
          f'{"> tol":>7s}')
    for label, kw in ROWS:
        kernels.simulate_batch(p, q[:4], dq[:4], tau[:4], duration=dT, **kw)
        t0 = time.process_time()
        q1, dq1, _, _, counts = kernels.simulate_batch(p, q, dq, tau,
                                                       duration=dT, **kw)
        cpu = time.process_time() - t0
        err = np.maximum(np.abs(q1 - ref_q).max(1),
                         np.abs(dq1 - ref_dq).max(1))
        err = np.where(np.isfinite(err), err, np.inf)
        print(f'{label:30s} {cpu / len(q) * 1e6:12.1f} {counts.mean():6.1f} '
              f'{np.median(err):10.1e} {np.percentile(err, 99):8.1e} '
              f'{err.max():8.1e} {100 * np.mean(err > SEGMENT_TOLERANCE):6.2f}%')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
