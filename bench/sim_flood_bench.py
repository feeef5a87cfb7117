"""The simulator's /joint_states rate with and without a flood of malformed
/effort_command payloads, in one run (run inside the environment:
``source .venv/bin/activate``).

    python bench/sim_flood_bench.py [--robot paaaa] [--window 5] [--rounds 2]
                                    [--flood-rate 2000]

Starts sim_node (``--params-file config/<robot>.yaml``) as a process on a
ROS_DOMAIN_ID of its own, twice: in realtime mode (real_time_factor 1:
500 states/s when it keeps up) and in lockstep with an answering process
(every state answered at once with a well-formed command: the loop's
throughput). For each, ``--rounds`` pairs of windows of ``--window`` s of
wall time: one quiet, one while a flood process publishes malformed
payloads (the nasty list of test/sim_payloads.py and seeded random bytes)
at ``--flood-rate`` per second (a window starts once the simulator counts
them). Prints per window the /joint_states messages per second, the sim
seconds per wall second, the refusals the simulator counted (/sim/status)
in the window and per second ("flood"), the payloads the flooder sent
in all, and sim_node's CPU time (all threads, /proc) per wall second and
per sim second; then, per mode, the median sim time per wall second flooded as a
share of the median quiet one (every publish period is one /joint_states
in lockstep; in realtime a late tick sends one for the periods it
integrated, so the messages counted here undercount the periods when the
machine is loaded, and this process's own count is limited by its
executor); and sim_node's CPU per refused payload beyond what its sim
time costs in the quiet windows (what a flood costs the simulator itself,
whatever the load of the machine). First, the CPU
time per payload of the refusal path in this process (no DDS).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))


def payloads(count=500, seed=1):
    from sim_payloads import nasty
    rng = random.Random(seed)
    out = [raw for _, raw in nasty() if len(raw) < 1000]
    while len(out) < count:
        out.append(bytes(rng.getrandbits(8)
                         for _ in range(rng.randrange(1, 120))))
    return out


def role_flood(rate: float) -> None:
    """Publish malformed payloads at ``rate`` per second until SIGINT;
    prints the number sent on exit."""
    import rclpy
    from sensor_msgs.msg import JointState
    from tspfl_ros.qos import RELIABLE
    rclpy.init()
    node = rclpy.create_node('tspfl_bench_flood')
    pub = node.create_publisher(JointState, '/effort_command', RELIABLE)
    data = payloads()
    sent = 0
    t0 = time.monotonic()
    try:
        while True:
            due = t0 + sent / rate
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            pub.publish(data[sent % len(data)])
            sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        print(f'SENT {sent}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


def role_answer() -> None:
    """Answer every /joint_states at once with a well-formed command."""
    import rclpy
    from sensor_msgs.msg import JointState
    from tspfl_ros.joint_state_cdr import JointStateWriter
    from tspfl_ros.qos import JOINT_STATES, RELIABLE
    rclpy.init()
    node = rclpy.create_node('tspfl_bench_answer')
    w = JointStateWriter(['joint2', 'joint3', 'joint4', 'joint5'], effort=4)
    pub = node.create_publisher(JointState, '/effort_command', RELIABLE)

    def on_state(raw):
        sec, nanosec = int.from_bytes(raw[4:8], 'little', signed=True), \
            int.from_bytes(raw[8:12], 'little')
        pub.publish(w.pack(sec * 1_000_000_000 + nanosec))
    node.create_subscription(JointState, '/joint_states', on_state,
                             JOINT_STATES, raw=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class Meter:
    """Counts /joint_states (raw) and keeps the last /sim/status."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from tspfl_msgs.msg import SimulatorStatus
        from tspfl_ros.qos import JOINT_STATES, RELIABLE
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('tspfl_bench_meter', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.count, self.last_ns, self.status = 0, 0, None

        def on_state(raw):
            self.count += 1
            self.last_ns = (int.from_bytes(raw[4:8], 'little', signed=True)
                            * 1_000_000_000 + int.from_bytes(raw[8:12],
                                                             'little'))
        self.node.create_subscription(JointState, '/joint_states', on_state,
                                      JOINT_STATES, raw=True)
        self.node.create_subscription(SimulatorStatus, '/sim/status',
                                      self.on_status, RELIABLE)

    def on_status(self, s):
        self.status = s

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def refused(self) -> int:
        return sum(self.status.commands_refused) if self.status else 0

    def window(self, seconds: float, pid: int):
        c0, s0, r0, t0 = self.count, self.last_ns, self.refused(), \
            time.monotonic()
        cpu0 = cpu_seconds(pid)
        self.spin(seconds)
        wall = time.monotonic() - t0
        cpu = cpu_seconds(pid) - cpu0
        sim_s = (self.last_ns - s0) * 1e-9
        self.spin(0.3)                      # the status of the window's end
        return ((self.count - c0) / wall, sim_s / wall,
                self.refused() - r0, wall, cpu, sim_s)

    def close(self):
        self.node.destroy_node()
        rclpy_shutdown(self.ctx)


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of process ``pid``, all threads (s)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def rclpy_shutdown(ctx):
    import rclpy
    rclpy.try_shutdown(context=ctx)


def start(argv, env, log):
    return subprocess.Popen([str(a) for a in argv], env=env, stdout=log,
                            stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stop(proc):
    import signal
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        return proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait(10)


def refusal_cost(robot_name: str, repeat: int = 20_000):
    """CPU time (thread) per malformed payload of the node's refusal path
    in this process, without DDS: the fast-path reader, the parser, the
    count and the throttled log line (swallowed)."""
    from tspfl_core.model import Robot
    from tspfl_core.simulator import CommandError
    from tspfl_ros.joint_state_cdr import (JointStateReader, MalformedMessage,
                                           parse_joint_state)
    from tspfl_ros.throttle import ThrottledLog
    from tspfl_sim.sim_core import SimConfig, SimCore
    robot = Robot.from_pattern(robot_name.upper())
    core = SimCore(robot, SimConfig(), 0.0)
    act = core.checker.actuated_names
    reader = JointStateReader(act, effort=len(act))
    warn = ThrottledLog(lambda text: None, 1e9)
    data = payloads(200)
    t0 = time.thread_time()
    for k in range(repeat):
        raw = data[k % len(data)]
        if len(raw) <= 65536 and reader.read(raw) is not None:
            raise AssertionError('a payload was read as a command')
        try:
            parse_joint_state(raw, 65536)
        except MalformedMessage as exc:
            d = core.refuse(CommandError('length', f'not a sensor_msgs/'
                                         f'JointState: {exc}'), 0.0)
            warn('length', f'refused effort command (length): {d.error}; '
                 f'the torque stays as it was')
    return (time.thread_time() - t0) / repeat


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robot', default='paaaa')
    ap.add_argument('--window', type=float, default=5.0)
    ap.add_argument('--rounds', type=int, default=2)
    ap.add_argument('--flood-rate', type=float, default=2000.0)
    ap.add_argument('--role', choices=('flood', 'answer'), default=None,
                    help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role == 'flood':
        return role_flood(args.flood_rate)
    if args.role == 'answer':
        return role_answer()

    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 80),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    config = REPO / 'config' / f'{args.robot}.yaml'
    sim_exe = Path(sys.prefix) / 'lib' / 'tspfl_sim' / 'sim_node'
    logs = Path(os.environ.get('TMPDIR', '/tmp')) / f'sim_flood_bench_{os.getpid()}'
    logs.mkdir(parents=True, exist_ok=True)
    me = [sys.executable, __file__]
    meter = Meter()
    rows = []
    try:
        for mode in ('realtime', 'lockstep'):
            log = open(logs / f'sim_{mode}.log', 'w')
            sim = start([sim_exe, '--ros-args', '--params-file', config,
                         '-p', f'sim:mode:={mode}', '-p', 'sim:status_period:=0.1'],
                        env, log)
            helper = start(me + ['--role', 'answer'], env, log) \
                if mode == 'lockstep' else None
            deadline = time.monotonic() + 120
            while meter.count < 50 and time.monotonic() < deadline:
                meter.spin(0.1)
            if meter.count < 50:
                raise SystemExit(f'no /joint_states from sim_node ({mode}); '
                                 f'see {logs}')
            # lockstep: the answerer drives it (sim time moves)
            t0_ns, deadline = meter.last_ns, time.monotonic() + 60
            while meter.last_ns <= t0_ns + 100_000_000 and \
                    time.monotonic() < deadline:
                meter.spin(0.1)
            for _ in range(args.rounds):
                rate, rtf, refused, _, cpu, sim_s = meter.window(
                    args.window, sim.pid)
                rows.append((mode, 'none', 0, rate, rtf, refused, cpu, sim_s))
                flood_log = open(logs / f'flood_{mode}.log', 'a')
                flood = start(me + ['--role', 'flood', '--flood-rate',
                                    str(args.flood_rate)], env, flood_log)
                # the flooder matched and its payloads refused
                r0, deadline = meter.refused(), time.monotonic() + 60
                while meter.refused() == r0 and time.monotonic() < deadline:
                    meter.spin(0.1)
                rate, rtf, refused, wall, cpu, sim_s = meter.window(
                    args.window, sim.pid)
                stop(flood)
                flood_log.close()
                sent = int((logs / f'flood_{mode}.log').read_text()
                           .split('SENT ')[-1].split()[0])
                rows.append((mode, f'{refused / wall:.0f}/s', sent, rate, rtf,
                             refused, cpu, sim_s))
                meter.spin(1.0)
            alive = sim.poll() is None
            if helper:
                stop(helper)
            code = stop(sim)
            log.close()
            rows.append((mode, 'exit', code if alive else f'died {code}',
                         None, None, None, None, None))
            meter.count, meter.last_ns, meter.status = 0, 0, None
    finally:
        meter.close()

    cost = refusal_cost(args.robot)
    print(f'refusal path, in process: {cost * 1e6:.1f} us of CPU per '
          f'malformed payload (mean of 20000, {len(payloads(200))} kinds)')
    print(f'sim_node /joint_states under a flood of malformed /effort_command '
          f'({args.robot}, windows of {args.window:g} s)')
    print(f'{"mode":9} {"flood":>8} {"sent":>7} {"states/s":>9} '
          f'{"sim s/s":>8} {"refused":>8} {"CPU s/s":>8} {"CPU/sim s":>9}')
    for mode, flood, sent, rate, rtf, refused, cpu, sim_s in rows:
        if rate is None:
            print(f'{mode:9} sim_node exit status {sent}')
            continue
        wall = sim_s / rtf if rtf else args.window
        print(f'{mode:9} {flood:>8} {sent:>7} {rate:9.1f} {rtf:8.3f} '
              f'{refused:>8} {cpu / wall:8.3f} '
              f'{cpu / sim_s if sim_s else 0:9.3f}')
    for mode in ('realtime', 'lockstep'):
        quiet = [r[4] for r in rows if r[0] == mode and r[1] == 'none']
        loud = [r[4] for r in rows if r[0] == mode and r[1] not in
                ('none', 'exit')]
        if quiet and loud:
            q, f = statistics.median(quiet), statistics.median(loud)
            print(f'{mode}: sim s per wall s, median flooded {f:.3f} = '
                  f'{100 * f / q:.1f} % of the median quiet {q:.3f} '
                  f'({f / 0.002:.0f} and {q / 0.002:.0f} publish periods/s)')
            # the simulator's CPU beyond what its sim time costs quiet, per
            # refused payload
            per_sim_s = statistics.median(
                r[6] / r[7] for r in rows if r[0] == mode and r[1] == 'none'
                and r[7])
            extra = [(r[6] - per_sim_s * r[7]) / r[5] for r in rows
                     if r[0] == mode and r[1] not in ('none', 'exit')
                     and r[5]]
            print(f'{mode}: sim_node CPU (all threads) per refused payload, '
                  f'beyond the quiet CPU per sim s: median '
                  f'{statistics.median(extra) * 1e6:.0f} us')


if __name__ == '__main__':
    main()
