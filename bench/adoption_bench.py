"""The controller's command gaps while plans arrive, and a started
controller's time to its first command (run inside the environment:
``source setup_env.sh``).

    python bench/adoption_bench.py [--points 2000 100000] [--repeat 3]
                                   [--starts 3]

Gaps: the simulator in realtime (500 Hz states, 0.1 s command timeout),
the controller tracking a short plan; then plans of each ``--points`` size
(synthetic, valid PAAAA plans, 1 ms between knots) are published on /plan,
``--repeat`` times each. A subscriber in this process stamps every
/effort_command with its wall time of arrival; the table gives the
percentiles of the gaps between consecutive commands from the publication
of a plan until 1 s after the controller logged its adoption (and, as the
baseline, in the 2 s before the first plan). Gaps include this process's
own scheduling: on an idle machine the baseline's median is the 2 ms
period. The last two columns are the simulator's own view, from
/sim/status (every 0.1 s): the oldest its held command got in sim time
(``command_age_max``) and the periods it integrated with zero torque
because the command was older than the 0.1 s timeout
(``command_timeouts``).

First command: the simulator in lockstep (holding its t = 0 state) and a
plan on /plan (transient local), then the controller started ``--starts``
times (the simulator started again before each, so that it holds t = 0):
from the process's start to the first /effort_command.

Each run uses its own ROS_DOMAIN_ID (from the process id) and
localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: s of wall time between the simulator's /sim/status (its oldest command
#: is the largest since the previous one)
STATUS_PERIOD = 0.1
CONFIG = REPO / 'config' / 'paaaa.yaml'
VENV = REPO / '.venv'
sys.path.insert(0, str(REPO / 'test'))


def node(package, exe, name, *params):
    argv = [str(VENV / 'lib' / package / exe), '--ros-args', '--params-file',
            str(CONFIG)]
    for p in params:
        argv += ['-p', f'{name}:{p}']
    return argv


class Proc:
    def __init__(self, argv, log: Path, env):
        self.log = log
        self.f = open(log, 'w')
        self.p = subprocess.Popen(argv, stdout=self.f, stderr=subprocess.STDOUT,
                                  env=env, start_new_session=True)
        self.t0 = time.monotonic()

    def text(self):
        return self.log.read_text(errors='replace')

    def stop(self):
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGINT)
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.p.pid, signal.SIGKILL)
                self.p.wait()
        self.f.close()


def synthetic(points, seed):
    from test_controller_faults import synthetic_plan
    from rclpy.serialization import serialize_message
    return serialize_message(synthetic_plan(points, seed))


PUBLISH = """
import sys, rclpy
from pathlib import Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tspfl_msgs.msg import SwingUpPlan
rclpy.init()
n = Node('adoption_bench_plan')
pub = n.create_publisher(SwingUpPlan, '/plan', QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL))
pub.publish(Path(sys.argv[1]).read_bytes())
print('PUBLISHED', flush=True)
try:
    rclpy.spin(n)
except KeyboardInterrupt:
    pass
"""


def percentiles(gaps):
    g = np.asarray(gaps) * 1e3
    if not g.size:
        return 'no commands'
    return ' | '.join(f'{np.percentile(g, q):7.2f}' for q in (50, 90, 99)) + \
        f' | {g.max():7.2f} | {g.size}'


def bench_gaps(args, env, tmp):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import SimulatorStatus
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = Node('adoption_bench', context=ctx)
    arrivals = []
    statuses = []                   # (arrival, command_age_max, timeouts)
    n.create_subscription(
        SimulatorStatus, '/sim/status',
        lambda m: statuses.append((time.monotonic(), m.command_age_max,
                                   m.command_timeouts)),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    n.create_subscription(JointState, '/effort_command',
                          lambda m: arrivals.append(time.monotonic()),
                          QoSProfile(depth=1000,
                                     reliability=ReliabilityPolicy.RELIABLE),
                          raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(n)

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.005)

    procs = [Proc(node('tspfl_sim', 'sim_node', 'sim', 'mode:=realtime',
                       f'status_period:={STATUS_PERIOD}'),
                  tmp / 'sim.log', env),
             Proc(node('tspfl_controller', 'controller_node', 'controller',
                       'replan.enabled:=false'), tmp / 'controller.log', env)]
    plans = {}
    for i, k in enumerate(args.points):
        plans[k] = []
        for r in range(args.repeat):
            path = tmp / f'plan{k}_{r}.cdr'
            path.write_bytes(synthetic(k, 1000 + 100 * i + r))
            plans[k].append(path)
    first = tmp / 'first.cdr'
    first.write_bytes(synthetic(3000, 999))
    rows = []
    publishers = []

    def publish(path):
        """A process of its own publishes the plan (a publish of many
        megabytes blocks its caller: not this process's subscriber)."""
        publishers.append(Proc([sys.executable, '-c', PUBLISH, str(path)],
                               tmp / f'{path.stem}.log', env))
    try:
        publish(first)                               # something to track
        deadline = time.monotonic() + 180
        while len(arrivals) < 500:
            spin(0.1)
            if time.monotonic() > deadline:
                raise RuntimeError('no commands:\n' + procs[1].text()[-2000:])
        t0 = time.monotonic()
        spin(2.0)
        rows.append(('none (baseline)', [b - a for a, b in zip(
            arrivals, arrivals[1:]) if a >= t0], [(t0, time.monotonic())]))
        for i, k in enumerate(args.points):
            gaps, windows = [], []
            for r, raw in enumerate(plans[k]):
                seed = 1000 + 100 * i + r
                start = time.monotonic()
                publish(raw)
                deadline = start + 300
                while not re.search(rf'seed {seed}, goal level',
                                    procs[1].text()):
                    spin(0.05)
                    if time.monotonic() > deadline:
                        raise RuntimeError(f'plan {seed} not adopted')
                spin(1.0)
                gaps += [b - a for a, b in zip(arrivals, arrivals[1:])
                         if a >= start]
                windows.append((start, time.monotonic()))
                publishers.pop().stop()
            rows.append((f'{k} points x {args.repeat}', gaps, windows))
        spin(3 * STATUS_PERIOD)     # the statuses that cover the last one
    finally:
        for p in procs + publishers:
            p.stop()
        ex.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print('\ncommand gaps (ms) while plans arrive (realtime, 2 ms period)\n')
    print('| plans | p50 | p90 | p99 | max | gaps | sim: oldest command (ms) '
          '| sim: zero-torque periods |')
    print('|---|---|---|---|---|---|---|---|')
    for what, gaps, windows in rows:
        # the statuses published in each window (each covers the
        # STATUS_PERIOD before it)
        seen = [s for s in statuses for a, b in windows
                if a < s[0] <= b + 1.5 * STATUS_PERIOD]
        age = max((s[1] for s in seen), default=float('nan')) * 1e3
        zero = sum(max(0, s[2] - prev[2]) for prev, s
                   in zip(statuses, statuses[1:]) if s in seen)
        print(f'| {what} | {percentiles(gaps)} | {age:.1f} | {zero} |')


def bench_first_command(args, env, tmp):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = Node('first_command_bench', context=ctx)
    got = []
    n.create_subscription(JointState, '/effort_command',
                          lambda m: got.append(time.monotonic()),
                          QoSProfile(depth=100,
                                     reliability=ReliabilityPolicy.RELIABLE),
                          raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(n)
    sim = Proc(node('tspfl_sim', 'sim_node', 'sim', 'mode:=lockstep'),
               tmp / 'sim1.log', env)
    plan = Proc([sys.executable, str(REPO / 'test' / 'helpers' /
                                     'publish_plan.py'), '--depth', '10'],
                tmp / 'plan.log', env)
    rows = []
    try:
        while 'PUBLISHED' not in plan.text():
            ex.spin_once(timeout_sec=0.05)
        for k in range(args.starts):
            while 'simulating' not in sim.text():
                ex.spin_once(timeout_sec=0.05)
            end = time.monotonic() + 1.0     # what is still in flight
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
            got.clear()
            ctl = Proc(node('tspfl_controller', 'controller_node',
                            'controller', 'replan.enabled:=false'),
                       tmp / f'controller{k}.log', env)
            while not any(g > ctl.t0 for g in got):
                ex.spin_once(timeout_sec=0.002)
                if time.monotonic() - ctl.t0 > 120:
                    raise RuntimeError(ctl.text()[-2000:])
            first = min(g for g in got if g > ctl.t0) - ctl.t0
            ctl.stop()
            rows.append(first)
            # the next controller meets the simulator where this one left
            # it: a restart of the simulator puts it back to t = 0
            sim.stop()
            sim = Proc(node('tspfl_sim', 'sim_node', 'sim', 'mode:=lockstep'),
                       tmp / f'sim{k + 2}.log', env)
    finally:
        sim.stop()
        plan.stop()
        ex.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print('\nstarted controller: s from its process start to its first '
          '/effort_command\n')
    print('| start | s |')
    print('|---|---|')
    for k, first in enumerate(rows):
        print(f'| {k + 1} | {first:.2f} |')
    print(f'| median | {np.median(rows):.2f} |')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--points', type=int, nargs='+', default=[2000, 100000])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--starts', type=int, default=3)
    ap.add_argument('--skip', choices=('gaps', 'first'), default=None)
    args = ap.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(120 + os.getpid() % 100),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.skip != 'gaps':
            bench_gaps(args, env, tmp)
        if args.skip != 'first':
            bench_first_command(args, env, tmp)


if __name__ == '__main__':
    main()
