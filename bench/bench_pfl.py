"""Benchmark: task-space PFL law and forward dynamics, from Python.

    python bench/bench_pfl.py [--repeat 25] [--number 500] [--baseline DIR]

(with the workspace built, or PYTHONPATH=src/tspfl_sim:src/tspfl_controller).
Prints one table row per case: the best and the median over ``--repeat``
rounds of ``--number`` calls, in microseconds per call. Best-of is the
figure to compare (it is the least disturbed by other load on a shared
machine); both are CPU time of this process (time.process_time), so time
spent descheduled does not count. They include the harness (about 0.3 us,
its own row). The robot is the paper's PAAAA (2 kg,
0.2 m, 0.05 kg m^2, 2 N m); the task is the 2-DOF template
(theta_com, r_com); the calls cycle over 64 random generic states.

Target: the law under 50 us per evaluation. Also timed, each
beside its Pinocchio reference: the nodes' compiled RK4 step
(tspfl_core.chain) and tracking law (tracking.TrackingLaw).

``--baseline DIR`` also times the law cases from another source tree (DIR
holds src/tspfl_sim and src/tspfl_controller, e.g. made by
``git worktree add /tmp/base HEAD~1`` or ``git archive``), imported
alongside this one, the two interleaved round by round in the same process:
a before/after comparison that a noisy shared machine disturbs alike.
"""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import sys
import statistics
import time
import timeit

import numpy as np
import pinocchio as pin

from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.dynamics import rk4_step
from tspfl_core.model import Robot
from tspfl_core.pfl import pfl_map, task_space_pfl
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import (Reference, TrackingGains, TrackingLaw,
                                 tracking_control)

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


_PACKAGES = ('tspfl_sim', 'tspfl_controller')


def _load_baseline(root):
    """(Robot, make_task_space, pfl_map, task_space_pfl) imported from the
    source tree ``root``, next to the already imported current modules."""
    def ours(name):
        return name.split('.')[0] in _PACKAGES
    current = {k: m for k, m in sys.modules.items() if ours(k)}
    for k in current:
        del sys.modules[k]
    dirs = [os.path.join(root, 'src', p) for p in _PACKAGES]
    for d in dirs:
        if not os.path.isdir(d):
            raise SystemExit(f'--baseline: {d} is missing')
    sys.path[:0] = dirs
    try:
        model = importlib.import_module('tspfl_core.model')
        space = importlib.import_module('tspfl_core.task_space')
        law = importlib.import_module('tspfl_core.pfl')
    finally:
        del sys.path[:len(dirs)]
        for k in [k for k in sys.modules if ours(k)]:
            del sys.modules[k]
        sys.modules.update(current)
    if not os.path.abspath(law.__file__).startswith(os.path.abspath(root)):
        raise SystemExit(f'--baseline: imported {law.__file__}, not from {root}')
    return model.Robot, space.make_task_space, law.pfl_map, law.task_space_pfl


def _law_cases(Robot, make_task_space, pfl_map, task_space_pfl):
    """(robot, task, [(name, fn(q, dq))]): the law cases held to the
    target, built from the given implementation (this tree's or a
    baseline's)."""
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    v = np.array([0.5, -0.2])
    return robot, task, [
        ("pfl_map, null_space='none'          (law)",
         lambda q, dq: pfl_map(robot, q, dq, task)),
        ("pfl_map, null_space='min_torque'    (law)",
         lambda q, dq: pfl_map(robot, q, dq, task, null_space='min_torque')),
        ("task_space_pfl, 'none' (law + tau(v), limits)",
         lambda q, dq: task_space_pfl(robot, q, dq, task, v)),
        ("task_space_pfl, 'min_torque'",
         lambda q, dq: task_space_pfl(robot, q, dq, task, v,
                                      null_space='min_torque')),
    ]


def compare(root, number, repeat):
    """Baseline vs current law cases, interleaved round by round."""
    _, _, old = _law_cases(*_load_baseline(root))
    robot, _, new = _law_cases(Robot, make_task_space, pfl_map,
                               task_space_pfl)
    states = _states(robot)
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    print(f'before = {root}, after = this tree; {repeat} interleaved rounds '
          f'x {number} calls per case; load average {load:.2f}')
    print(f'{"case":48s} {"before best/median us":>22s} '
          f'{"after best/median us":>21s}  target (after)')
    failures = 0
    for (name, f_old), (_, f_new) in zip(old, new):
        rounds = {'old': [], 'new': []}
        for _ in range(repeat):
            rounds['old'].append(_time(f_old, states, number, 1)[0])
            rounds['new'].append(_time(f_new, states, number, 1)[0])
        (bo, mo), (bn, mn) = [(min(r), statistics.median(r))
                              for r in (rounds['old'], rounds['new'])]
        ok = bn < TARGET_US
        failures += not ok
        print(f'{name:48s} {bo:10.1f} {mo:10.1f}  {bn:10.1f} {mn:10.1f}  '
              f'{"OK" if ok else "OVER"} (< {TARGET_US:.0f} us)')
    if failures:
        print(f'{failures} law case(s) over the {TARGET_US:.0f} us target')
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=25)
    ap.add_argument('--number', type=int, default=500)
    ap.add_argument('--baseline', metavar='DIR',
                    help='also time the law from this source tree, '
                         'interleaved (before/after)')
    args = ap.parse_args(argv)
    if args.baseline:
        return compare(args.baseline, args.number, args.repeat)

    robot, task, law_cases = _law_cases(Robot, make_task_space, pfl_map,
                                        task_space_pfl)
    model, data = robot.model, robot.data
    states = _states(robot)
    tau = robot.full_torque([0.3, -0.2, 0.1, 0.05])
    for q, dq in states:     # the law must be valid at the benchmark states
        assert pfl_map(robot, q, dq, task).rank_ok
    # the tracking law: the controller's defaults, a reference near each
    # state (the plan's torque as feed-forward), compiled wherever it can be
    chain, gains = chain_params(robot), TrackingGains()
    tracking_law = TrackingLaw(robot, task, gains)
    refs = {id(q): Reference(np.array([2.0, 0.5]), np.zeros(2), np.zeros(2),
                             q + 0.05, dq, np.zeros(robot.n), tau)
            for q, dq in states}

    cases = [('harness only (state lookup, empty call)',
              lambda q, dq: None, False)]
    cases += [(name, fn, True) for name, fn in law_cases]
    cases += [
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
        ('one chain.rk4_steps step (compiled), dt = 1 ms',
         lambda q, dq: rk4_steps(chain, q, dq, tau, 1e-3), False),
        ('tracking_control (the reference law)',
         lambda q, dq: tracking_control(robot, task, q, dq, refs[id(q)],
                                        gains), False),
        ('TrackingLaw (compiled: the nodes\' law)',
         lambda q, dq: tracking_law(q, dq, refs[id(q)]), False),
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
