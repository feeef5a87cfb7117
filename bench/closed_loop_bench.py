#!/usr/bin/env python3
"""Closed-loop benchmark: simulator + controller in lockstep over DDS, against
a bare rclpy ping-pong measured in the same run.

    source .venv/bin/activate
    python bench/closed_loop_bench.py [--robot paaaa] [--duration 9] [--rounds 3]

1. closed loop, in --rounds windows of --duration / --rounds s of wall
   time: sim_node (lockstep, the config's physics step and publish period)
   and controller_node (tracking a short plan from the planner's own
   search, then holding its last target; re-planning off, no planner
   process), started afresh for each window and measured once the
   simulator has taken 1,000 physics steps: control cycles per wall
   second, sim-time seconds per wall second, the simulator's per-cycle
   compute time (from /sim/status: command in -> state out, and its whole
   cycle) and the controller's (ControllerState.compute_time: state in ->
   command out).
2. ping-pong, before the first window, between windows and after the
   last, with no node of the loop running (only the plan's publisher,
   idle): two processes, in a ROS domain of their own, bounce a
   sensor_msgs/JointState of the robot's size (5 joints for PAAAA, like
   /joint_states) as fast as they can; the round trips per second are the
   rate DDS and rclpy allow a closed loop of two Python processes doing no
   work. Each window is compared with the mean
   of the two ping-pongs measured just before and just after it: this
   machine's speed drifts by tens of percent within a minute, so a ratio
   of measurements taken far apart is mostly that drift.
3. in-process replay (skip with --no-replay): the simulator's command
   callback and the controller's state callback called in turn in one
   process on each other's serialized output, no DDS between them, back to
   back and with 0.2 ms pauses between calls: what the nodes' own work
   costs without the transport, hot and on a core left idle in between.

Prints a table (with the load average at the start and the end: the
machine may be shared) and the two targets: faster than real
time, and the closed loop at >= 70% of the ping-pong rate (judged on the
median of the windows' ratios; each window's is printed). Every process
is stopped at the end (SIGINT to its process group, then SIGKILL).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


# -- roles run as child processes ----------------------------------------------

def role_pong(args):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from tspfl_ros.spinning import run_node

    def pong():
        node = Node('bench_pong')
        pub = node.create_publisher(JointState, '/bench/pong', 10)
        node.create_subscription(JointState, '/bench/ping', pub.publish, 10)
        print('READY', flush=True)
        return node
    run_node('pong', pong, rclpy.spin)


def role_ping(args):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = Node('bench_ping')
    pub = node.create_publisher(JointState, '/bench/ping', 10)
    msg = JointState()
    n = args.joints
    msg.name = [f'joint{i + 1}' for i in range(n)]
    msg.position = [0.1] * n
    msg.velocity = [0.2] * n
    msg.effort = [0.3] * n
    count = [0]

    def on_pong(m):
        count[0] += 1
        msg.header.stamp.nanosec = count[0] % 1_000_000_000
        pub.publish(msg)
    node.create_subscription(JointState, '/bench/pong', on_pong, 10)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 or \
            node.count_publishers('/bench/pong') < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline:
            print('PINGPONG FAILED no pong', flush=True)
            return
    time.sleep(0.5)                         # discovery settles
    pub.publish(msg)
    t_end = time.monotonic() + args.warmup
    while time.monotonic() < t_end:          # warm up
        rclpy.spin_once(node, timeout_sec=0.1)
    c0, t0 = count[0], time.monotonic()
    t_end = t0 + args.duration
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.1)
    c1, t1 = count[0], time.monotonic()
    print(f'PINGPONG {c1 - c0} {t1 - t0:.4f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def role_replay(args):
    """The loop's two callbacks in one process, no DDS between them: the
    simulator's command callback and the controller's state callback called
    in turn on each other's serialized output (the publishers of the loop
    topics replaced by a capture), for PAUSE_CASES: back to back, and with
    a pause between calls (a core left idle, as in the loop while the other
    process and DDS work). Prints 'REPLAY <pause s> <sim us> <ctl us>'
    (medians per cycle)."""
    import rclpy
    sys.path.insert(0, str(REPO / 'test' / 'helpers'))
    from publish_plan import make_plan_msg
    from tspfl_controller import controller_node
    from tspfl_ros.stamps import seconds_of as seconds
    from tspfl_sim import sim_node
    rclpy.init(args=['--ros-args', '--params-file', args.config,
                     '-p', 'controller:replan.enabled:=false',
                     '-p', 'sim:mode:=lockstep'])
    plan = make_plan_msg(args.pattern, args.torque_limit, args.depth, 1)
    plan_s = seconds(plan.joint_trajectory.points[-1].time_from_start)

    class Capture:
        def publish(self, raw):
            self.last = raw
    for pause in PAUSE_CASES * 2:
        sim, ctl = sim_node.SimNode(), controller_node.ControllerNode()
        sim.js_pub, ctl.cmd_pub = Capture(), Capture()
        # cycles within the plan (tracking, not holding its end)
        cycles = int(0.8 * plan_s / sim.params['publish_period'])
        ctl.on_plan(plan)
        sim.publish_state()
        t_sim, t_ctl = [], []
        for _ in range(cycles):
            t0 = time.perf_counter()
            ctl.on_joint_states_raw(sim.js_pub.last)
            t1 = time.perf_counter()
            if pause:
                time.sleep(pause)
            t2 = time.perf_counter()
            sim.on_command_raw(ctl.cmd_pub.last)
            t3 = time.perf_counter()
            if pause:
                time.sleep(pause)
            t_ctl.append(t1 - t0)
            t_sim.append(t3 - t2)
        skip = cycles // 5                          # warm-up
        print(f'REPLAY {pause} {1e6 * statistics.median(t_sim[skip:]):.1f} '
              f'{1e6 * statistics.median(t_ctl[skip:]):.1f}', flush=True)
        sim_node._close(sim)
        controller_node._close(ctl)
    rclpy.try_shutdown()


#: pauses (s) between the replay's calls: none, and about a DDS hop
PAUSE_CASES = (0.0, 2e-4)


# -- orchestration --------------------------------------------------------------

class Proc:
    def __init__(self, argv, log, env=None):
        self.log_path = log
        self._log = open(log, 'wb')
        self.popen = subprocess.Popen(argv, stdout=self._log,
                                      stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL,
                                      start_new_session=True, env=env)

    def output(self):
        self._log.flush()
        return Path(self.log_path).read_text(errors='replace')

    def wait_for(self, word, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.output().splitlines():
                if line.startswith(word):
                    return line
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise RuntimeError(f'no {word!r} from {self.popen.args[:3]}:\n'
                           + self.output()[-2000:])

    def stop(self):
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
                self.popen.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(timeout=5)
            except ProcessLookupError:
                pass
        self._log.close()


def pingpong(args, logdir, tag):
    me = [sys.executable, str(Path(__file__).resolve())]
    # a domain of its own: the paused loop's participants must not discover
    # these (and work through that discovery when they resume)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.pingpong_domain))
    procs = []
    try:
        pong = Proc(me + ['--role', 'pong'], logdir / f'pong_{tag}.log', env)
        procs.append(pong)
        pong.wait_for('READY', 30)
        ping = Proc(me + ['--role', 'ping', '--joints', str(args.joints),
                          '--duration', str(args.pingpong_duration),
                          '--warmup', '1.0'], logdir / f'ping_{tag}.log', env)
        procs.append(ping)
        line = ping.wait_for('PINGPONG', args.pingpong_duration + 60)
        _, count, secs = line.split()
        return int(count) / float(secs)
    finally:
        for p in reversed(procs):
            p.stop()


def start_plan(args, logdir):
    """The short plan: the tests' publisher (the planner's search cut at
    --depth, published on /plan transient-local), kept for every window."""
    plan = Proc([sys.executable,
                 str(REPO / 'test' / 'helpers' / 'publish_plan.py'),
                 '--pattern', args.pattern, '--depth', str(args.depth)],
                logdir / 'plan.log')
    try:
        plan.wait_for('PUBLISHED', 300)
        return plan
    except BaseException:
        plan.stop()
        raise


def closed_loop(args, logdir, config, tag, seconds):
    """One window: sim_node and controller_node started afresh, the loop
    measured for ``seconds`` of wall time once it runs (1,000 physics steps),
    both stopped again (so nothing of theirs runs during the ping-pongs)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from tspfl_msgs.msg import ControllerState, SimulatorStatus
    statuses, compute = [], []
    ros = ['--ros-args', '--params-file', str(config)]
    procs = []
    try:
        procs += [Proc(['sim_node'] + ros + ['-p', 'sim:mode:=lockstep',
                                            '-p', 'sim:status_period:=0.5'],
                       logdir / f'sim_{tag}.log'),
                  Proc(['controller_node'] + ros
                       + ['-p', 'controller:replan.enabled:=false'],
                       logdir / f'controller_{tag}.log')]
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = Node('bench_observer', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        counter = [0]

        def on_state(raw):
            counter[0] += 1
            if counter[0] % 10 == 0:
                m = deserialize_message(raw, ControllerState)
                if m.mode in (1, 2):
                    compute.append(m.compute_time)
        node.create_subscription(SimulatorStatus, '/sim/status',
                                 lambda m: statuses.append(
                                     (time.monotonic(), m)), 10)
        node.create_subscription(ControllerState, '/controller_state',
                                 on_state, 10, raw=True)
        deadline = time.monotonic() + 120
        # wait until the loop runs (sim time advancing)
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if len(statuses) >= 2 and statuses[-1][1].steps > 1000:
                break
        else:
            raise RuntimeError('the closed loop did not start:\n'
                               + procs[0].output()[-1500:]
                               + procs[1].output()[-1500:])
        statuses.clear()
        compute.clear()
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    finally:
        for p in reversed(procs):
            p.stop()
    ctl = sorted(compute)
    return dict(_window(statuses),
                ctl_mean=sum(ctl) / len(ctl) if ctl else float('nan'),
                ctl_p95=ctl[int(0.95 * (len(ctl) - 1))] if ctl
                else float('nan'), ctl_samples=len(ctl))


def _window(statuses):
    """Rates of one measuring window from its /sim/status messages."""
    if len(statuses) < 3:
        raise RuntimeError('too few /sim/status messages')
    (w0, s0), (w1, s1) = statuses[0], statuses[-1]
    sim_s = ((s1.header.stamp.sec - s0.header.stamp.sec)
             + 1e-9 * (s1.header.stamp.nanosec - s0.header.stamp.nanosec))
    wall = w1 - w0
    cycles = (s1.steps - s0.steps) / round(s1.publish_period / s1.physics_step)
    rest = [m for _, m in statuses[1:]]
    return dict(sim_per_wall=sim_s / wall, cycles_per_s=cycles / wall,
                sim_step=sum(m.step_compute_time for m in rest) / len(rest),
                sim_cycle=sum(m.cycle_compute_time for m in rest) / len(rest),
                control_period=s1.publish_period,
                physics_step=s1.physics_step)


def replay(args, logdir, config):
    """{pause: (sim us, controller us)} of role_replay (medians of two)."""
    me = [sys.executable, str(Path(__file__).resolve())]
    proc = Proc(me + ['--role', 'replay', '--config', str(config),
                      '--pattern', args.pattern, '--depth', str(args.depth)],
                logdir / 'replay.log')
    try:
        out = proc.wait_for('DONE', 600) and proc.output()
    finally:
        proc.stop()
    got = {}
    for line in out.splitlines():
        if line.startswith('REPLAY '):
            _, pause, sim_us, ctl_us = line.split()
            got.setdefault(float(pause), []).append((float(sim_us),
                                                     float(ctl_us)))
    return {k: tuple(statistics.median(x) for x in zip(*v))
            for k, v in got.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--role', choices=('pong', 'ping', 'replay'))
    ap.add_argument('--config', help='(replay role) the params file')
    ap.add_argument('--torque-limit', type=float, default=2.0)
    ap.add_argument('--no-replay', action='store_true',
                    help='skip the in-process replay of the two callbacks')
    ap.add_argument('--robot', default='paaaa', help='config/<robot>.yaml')
    ap.add_argument('--duration', type=float, default=9.0,
                    help='s of wall time the closed loop is measured, '
                         'in all its windows')
    ap.add_argument('--rounds', type=int, default=3,
                    help='windows of the closed loop, each between two '
                         'ping-pong measurements')
    ap.add_argument('--pingpong-duration', type=float, default=3.0)
    ap.add_argument('--warmup', type=float, default=1.0)
    ap.add_argument('--joints', type=int, default=5)
    ap.add_argument('--pattern', default='PAAAA')
    ap.add_argument('--depth', type=int, default=10,
                    help='depth of the short plan tracked (x 0.15 s)')
    args = ap.parse_args()
    if args.role == 'pong':
        return role_pong(args)
    if args.role == 'ping':
        return role_ping(args)
    if args.role == 'replay':
        role_replay(args)
        print('DONE', flush=True)
        return 0
    config = REPO / 'config' / f'{args.robot}.yaml'
    import yaml
    pattern = yaml.safe_load(config.read_text())['/**']['ros__parameters'][
        'robot.pattern']
    args.pattern, args.joints = pattern, len(pattern)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    args.pingpong_domain = int(os.environ['ROS_DOMAIN_ID']) % 101 + 1
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import tempfile
    logdir = Path(tempfile.mkdtemp(prefix='tspfl_bench_'))
    print(f'closed-loop bench: {pattern}, domain {os.environ["ROS_DOMAIN_ID"]}'
          f', logs in {logdir}', flush=True)
    load0 = os.getloadavg()

    def ping(tag):
        pp = pingpong(args, logdir, tag)
        print(f'  ping-pong: {pp:.0f} round trips/s', flush=True)
        return pp
    plan = start_plan(args, logdir)
    try:
        pps, windows = [ping('0')], []
        for i in range(args.rounds):
            windows.append(closed_loop(args, logdir, config, str(i),
                                       args.duration / args.rounds))
            print(f'  closed loop: {windows[-1]["cycles_per_s"]:.0f} '
                  f'cycles/s', flush=True)
            pps.append(ping(str(i + 1)))
    finally:
        plan.stop()
    rep = {} if args.no_replay else replay(args, logdir, config)
    load1 = os.getloadavg()
    # each window against the ping-pongs measured just before and after it
    ratios = [w['cycles_per_s'] / ((pps[i] + pps[i + 1]) / 2)
              for i, w in enumerate(windows)]
    ratio = statistics.median(ratios)
    med = {k: statistics.median(w[k] for w in windows)
           for k in ('cycles_per_s', 'sim_per_wall', 'sim_step',
                     'sim_cycle', 'ctl_mean', 'ctl_p95')}
    med['ctl_samples'] = sum(w['ctl_samples'] for w in windows)
    cl = dict(windows[0], **med)
    pp = statistics.median(pps)

    def each(values, fmt):
        return ' / '.join(fmt.format(v) for v in values)
    rows = [
        ('physics step / control period', f'{cl["physics_step"] * 1e3:g} ms / '
                                          f'{cl["control_period"] * 1e3:g} ms'),
        ('bare ping-pong, JointState', each(pps, '{:.0f}') +
         ' round trips/s (before, between and after the windows)'),
        ('closed loop (lockstep), per window', each(
            [w['cycles_per_s'] for w in windows], '{:.0f}') + ' cycles/s'),
        ('sim time per wall second', f'{cl["sim_per_wall"]:.2f} s/s (median)'),
        ('closed loop / ping-pong, per window', each(
            [100 * r for r in ratios], '{:.0f}%') +
         f' (median {100 * ratio:.0f}%)'),
        ('sim: command in -> state out', f'{cl["sim_step"] * 1e6:.0f} us (median)'),
        ('sim: whole cycle (+ markers)', f'{cl["sim_cycle"] * 1e6:.0f} us (median)'),
        ('controller: state in -> command', f'{cl["ctl_mean"] * 1e6:.0f} us mean, '
                                            f'{cl["ctl_p95"] * 1e6:.0f} us p95 '
                                            f'(medians of the windows; '
                                            f'{cl["ctl_samples"]} samples)'),
        ('cycle time, DDS round trip', f'{1e6 / cl["cycles_per_s"]:.0f} us, '
                                       f'{1e6 / pp:.0f} us (medians)'),
    ] + [
        (f'in-process replay, {"back to back" if not pause else f"{pause * 1e3:g} ms pauses"}',
         f'sim {sim_us:.0f} us, controller {ctl_us:.0f} us per cycle')
        for pause, (sim_us, ctl_us) in sorted(rep.items())
    ] + [
        ('load average (1, 5, 15 min)', 'start ' + ' '.join(
            f'{x:.2f}' for x in load0) + ', end ' + ' '.join(
            f'{x:.2f}' for x in load1) + f' ({os.cpu_count()} CPUs)'),
    ]
    width = max(len(k) for k, _ in rows)
    print()
    print(f'| {"quantity".ljust(width)} | value |')
    print(f'|{"-" * (width + 2)}|-------|')
    for k, v in rows:
        print(f'| {k.ljust(width)} | {v} |')
    print()
    faster = cl['sim_per_wall'] > 1.0
    print(f'target: faster than real time at '
          f'{1 / cl["control_period"]:.0f} Hz control: '
          f'{"MET" if faster else "NOT MET"} ({cl["sim_per_wall"]:.2f} x)')
    print(f'target: closed loop >= 70% of ping-pong: '
          f'{"MET" if ratio >= 0.7 else "NOT MET"} (median of the windows '
          f'{100 * ratio:.0f}%; {sum(r >= 0.7 for r in ratios)} of '
          f'{len(ratios)} windows at 70% or more)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
