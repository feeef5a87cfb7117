"""Recovery times when a node dies or comes back, and what a recorder
killed with SIGKILL loses (run inside the environment: ``source
setup_env.sh``).

    python bench/recovery_bench.py [--repeat 3] [--seed 1]

PAAAA (config/paaaa.yaml), the simulator in realtime (states every 2 ms,
0.1 s command timeout, /sim/status every 20 ms), the controller tracking
a synthetic plan that holds the chain hanging with 0.1 N m on every
actuated joint (so that a command shows as torque). Each round, in this
order:

- controller SIGKILL (its process group: its plan relay too): from the
  kill to the first /sim/status whose applied torque is zero;
- controller started again: from its process start to its first
  /effort_command;
- simulator SIGKILL: from the kill to the controller's /controller_state
  in MODE_SAFE_ZERO;
- simulator started again (its time from 0): from its process start to
  the first /effort_command that answers its new time line;
- recorder SIGKILL (``tspfl_record`` on the simulator's topics, killed a
  seeded 2 to 6 s after it said it matched /joint_states): the wall time
  between the kill and the last /joint_states in its bag, read back with
  ``tspfl_recording.bag_reader``.

Wall times, from this process's subscriber (its own scheduling
included). Each run uses its own ROS_DOMAIN_ID (from the process id) and
localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from adoption_bench import PUBLISH, Proc, node, synthetic

#: s of wall time between the simulator's /sim/status in this benchmark
STATUS_PERIOD = 0.02


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--seed', type=int, default=1,
                    help='seed of the recorder kill moments')
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(os.getpid() % 100 + 100),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState, SimulatorStatus
    from tspfl_recording.bag_reader import read_bag

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = Node('recovery_bench', context=ctx)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    seen = {'command': [], 'status': [], 'mode': [], 'state': []}
    n.create_subscription(
        JointState, '/effort_command',
        lambda m: seen['command'].append(
            (time.monotonic(), m.header.stamp.sec * 10**9
             + m.header.stamp.nanosec)), qos)
    n.create_subscription(
        SimulatorStatus, '/sim/status',
        lambda m: seen['status'].append((time.monotonic(),
                                         max(map(abs, m.effort)))), qos)
    n.create_subscription(
        ControllerState, '/controller_state',
        lambda m: seen['mode'].append((time.monotonic(), m.mode)), qos)
    n.create_subscription(
        JointState, '/joint_states',
        lambda m: seen['state'].append(time.monotonic()), qos, raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(n)

    def wait(condition, what, timeout=120.0):
        end = time.monotonic() + timeout
        while not condition():
            ex.spin_once(timeout_sec=0.002)
            if time.monotonic() > end:
                raise RuntimeError(f'timed out waiting for {what}')
        return time.monotonic()

    def after(kind, t0, what, test=lambda x: True):
        """Seconds from ``t0`` to the first ``kind`` arrival since then
        that passes ``test`` (waited for)."""
        def found():
            return [x for x in seen[kind] if x[0] > t0 and test(x)]
        wait(found, what)
        return found()[0][0] - t0

    rng = np.random.default_rng(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix='tspfl_recovery_'))
    sim_argv = node('tspfl_sim', 'sim_node', 'sim', 'mode:=realtime',
                    f'status_period:={STATUS_PERIOD}')
    ctl_argv = node('tspfl_controller', 'controller_node', 'controller',
                    'replan.enabled:=false')
    plan_file = tmp / 'plan.cdr'
    plan_file.write_bytes(synthetic(60000, 77))
    rows = {k: [] for k in ('controller killed: zero torque',
                            'controller started: first command',
                            'simulator killed: controller safe',
                            'simulator started: first command',
                            'recorder killed: lost')}
    keys = list(rows)
    procs = []

    def start(argv, name):
        drain()
        p = Proc(argv, tmp / f'{name}.log', env)
        procs.append(p)
        return p

    def drain():
        """Take what queued while this process was busy (its arrival
        times would be late), so that only what comes after an event is
        seen after it."""
        end = time.monotonic() + 0.3
        wait(lambda: time.monotonic() >= end, 'the queue taken')

    def kill(p):
        """SIGKILL to the process group; the moment of the signal."""
        drain()
        t, kill.wall_ns = time.monotonic(), time.time_ns()
        os.killpg(p.p.pid, signal.SIGKILL)
        p.p.wait()
        return t

    try:
        sim = start(sim_argv, 'sim0')
        ctl = start(ctl_argv, 'controller0')
        start([sys.executable, '-c', PUBLISH, str(plan_file)], 'plan')
        after('status', 0, 'torque', lambda x: x[1] > 0)
        safe = ControllerState.MODE_SAFE_ZERO
        for r in range(args.repeat):
            t = kill(ctl)
            rows[keys[0]].append(after('status', t, 'zero torque',
                                       lambda x: x[1] == 0))
            ctl = start(ctl_argv, f'controller{r + 1}')
            rows[keys[1]].append(after('command', ctl.t0, 'a command'))
            t = kill(sim)
            rows[keys[2]].append(after('mode', t, 'the controller safe',
                                       lambda x: x[1] == safe))
            sim = start(sim_argv, f'sim{r + 1}')
            # the new time line: stamps smaller than the last one answered
            last = seen['command'][-1][1]
            rows[keys[3]].append(after('command', sim.t0,
                                       'a command for the new simulator',
                                       lambda x: x[1] < last))
            bag = tmp / f'bag{r}'
            rec = start([str(Path(sys.executable).parent / 'tspfl_record'),
                         '-o', str(bag)], f'recorder{r}')
            wait(lambda: 'matched /joint_states' in rec.text(), 'matched')
            # the drawn moment (kill() takes 0.3 s more before the signal)
            end = time.monotonic() + float(rng.uniform(1.7, 5.7))
            wait(lambda: time.monotonic() >= end, 'the drawn moment')
            kill(rec)
            topic = read_bag(bag, decode=[]).topics['/joint_states']
            rows[keys[4]].append((kill.wall_ns - topic.last_log_ns) * 1e-9)
    finally:
        for p in procs:
            p.stop()
        ex.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print(f'\nrecovery (s of wall time; {args.repeat} rounds; PAAAA, '
          f'realtime)\n')
    print('| case | ' + ' | '.join(f'round {k + 1}' for k in
                                    range(args.repeat)) + ' | median |')
    print('|---|' + '---|' * (args.repeat + 1))
    for what, values in rows.items():
        print(f'| {what} | ' + ' | '.join(f'{v:.3f}' for v in values)
              + f' | {statistics.median(values):.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
