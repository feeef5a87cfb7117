"""Benchmark: task-space PFL law and forward dynamics, from Python.

    python bench/bench_pfl.py [--repeat 25] [--number 500]

(with the workspace built, or PYTHONPATH=src/tspfl_sim:src/tspfl_controller).
Prints one table row per case: the best and the median over ``--repeat``
rounds of ``--number`` calls, in microseconds per call. Best-of is the
figure to compare (it is the least disturbed by other load on a shared
machine); both are CPU time of this process (time.process_time), so time
spent descheduled does not count. They include the harness (about 0.3 us,
its own row). The robot is the paper's PAAAA (2 kg,
0.2 m, 0.05 kg m^2, 2 N m); the task is the 2-DOF template
(theta_com, r_com); the calls cycle over 64 random generic states.

Target (issue 3): the law under 50 us per evaluation.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import timeit

import numpy as np
import pinocchio as pin

from tspfl_controller.pfl import pfl_map, task_space_pfl
from tspfl_controller.task_space import make_task_space
from tspfl_sim.dynamics import rk4_step
from tspfl_sim.model import Robot

TARGET_US = 50.0


def _states(robot, count=64, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = rng.uniform(-np.pi, np.pi, robot.n)
        dq = rng.normal(0.0, 2.0, robot.n)
        out.append((q, dq))
    return out


def _time(fn, states, number, repeat):
    k = len(states)
    it = iter(range(10 ** 12))

    def call():
        q, dq = states[next(it) % k]
        fn(q, dq)

    rounds = timeit.repeat(call, number=number, repeat=repeat,
                           timer=time.process_time)
    per = [r / number * 1e6 for r in rounds]
    return min(per), statistics.median(per)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=25)
    ap.add_argument('--number', type=int, default=500)
    args = ap.parse_args(argv)

    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    model, data = robot.model, robot.data
    states = _states(robot)
    v = np.array([0.5, -0.2])
    tau = robot.full_torque([0.3, -0.2, 0.1, 0.05])
    for q, dq in states:     # the law must be valid at the benchmark states
        assert pfl_map(robot, q, dq, task).rank_ok

    cases = [
        ('harness only (state lookup, empty call)',
         lambda q, dq: None, False),
        ("pfl_map, null_space='none'          (law)",
         lambda q, dq: pfl_map(robot, q, dq, task), True),
        ("pfl_map, null_space='min_torque'    (law)",
         lambda q, dq: pfl_map(robot, q, dq, task, null_space='min_torque'),
         True),
        ("task_space_pfl, 'none' (law + tau(v), limits)",
         lambda q, dq: task_space_pfl(robot, q, dq, task, v), True),
        ("task_space_pfl, 'min_torque'",
         lambda q, dq: task_space_pfl(robot, q, dq, task, v,
                                      null_space='min_torque'), True),
        ("pfl_map, 'min_torque', damping=1e-4",
         lambda q, dq: pfl_map(robot, q, dq, task, null_space='min_torque',
                               damping=1e-4), False),
        ("pfl_map, 'reference', damping=1e-4",
         lambda q, dq: pfl_map(robot, q, dq, task, null_space='reference',
                               ddq2_ref=np.zeros(4), damping=1e-4), False),
        ('forward dynamics: pin.aba',
         lambda q, dq: pin.aba(model, data, q, dq, tau), False),
        ('one rk4_step (4 x pin.aba), dt = 1 ms',
         lambda q, dq: rk4_step(robot, q, dq, tau, 1e-3), False),
        ('  part: pin.crba + pin.nonLinearEffects',
         lambda q, dq: (pin.crba(model, data, q),
                        pin.nonLinearEffects(model, data, q, dq)), False),
        ('  part: task.evaluate (y, dy, J, drift)',
         lambda q, dq: task.evaluate(robot, q, dq), False),
    ]
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    print(f'tspfl bench: PAAAA, com_polar (p = 2, l = 4), '
          f'{args.repeat} x {args.number} calls per case; pin '
          f'{pin.__version__}, numpy {np.__version__}, python '
          f'{platform.python_version()}, {os.cpu_count()} CPUs, '
          f'load average {load:.2f}')
    print(f'{"case":48s} {"best us":>9s} {"median us":>10s}  target')
    failures = 0
    for name, fn, is_law in cases:
        best, med = _time(fn, states, args.number, args.repeat)
        verdict = ''
        if is_law:
            ok = best < TARGET_US
            failures += not ok
            verdict = f'{"OK" if ok else "OVER"} (< {TARGET_US:.0f} us)'
        print(f'{name:48s} {best:9.1f} {med:10.1f}  {verdict}')
    if failures:
        print(f'{failures} law case(s) over the {TARGET_US:.0f} us target')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
