"""Start-up and first-request times of the three nodes, as processes over
DDS (run inside the environment: ``source setup_env.sh``).

    python bench/startup_bench.py [--robot pa] [--cache warm|cold]
                                  [--requests 3] [--cancel 5]

For each node (sim_node, planner_node, controller_node, started one at a
time with ``--ros-args --params-file config/<robot>.yaml``):
- import: ``python -c 'import <its module>'`` in a fresh interpreter;
- ready: from starting the process to its ready line in the log (the node
  built, kernels compiled or loaded, services up);
- the planner: one goal on the action, how long each phase took as its
  feedback shows it (the last one until the result), and the feedback rate;
- requests 1..k: wall time of k identical requests from this process:
  the planner's /plan_swing_up service (the config's request, seed 0 =
  its seed parameter; "planned" is the planner's own planning_time and
  "overhead" the rest of the round trip), the simulator's ~/reset, the
  controller's ~/stop.
With ``--cancel N``: N goals on the planner's action (the config's
request, seeds 1..N), each cancelled once the feedback says the search is
at depth 5 (mid-search: the searches of the configs take tens of depths),
or with ``--cancel-in feedback_design`` (or ``checks``) once that phase
began (then with the config's own seed, whose search succeeds); prints the time from the cancel request to the CANCELED result, as
the client sees it (DDS round trips included).

``--cache cold`` points NUMBA_CACHE_DIR at an empty directory: what a first
run costs without ``make setup``'s precompile step. Every run uses its own
ROS_DOMAIN_ID and localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

NODES = [
    # name, executable, module, ready line, node name
    ('sim', 'sim_node', 'tspfl_sim.sim_node', r'simulating \w+', 'sim'),
    ('planner', 'planner_node', 'tspfl_planner.planner_node',
     r'planning swing-ups for', 'planner'),
    ('controller', 'controller_node', 'tspfl_controller.controller_node',
     r'controller for \w+: waiting', 'controller'),
]


def wait_for(log: Path, pattern: str, proc, timeout: float) -> float:
    """Seconds until ``pattern`` appears in ``log`` (polled every 10 ms)."""
    regex = re.compile(pattern)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if regex.search(log.read_text(errors='replace')):
            return time.monotonic()
        if proc.poll() is not None:
            raise RuntimeError(f'{log.name}: exited with {proc.returncode}:\n'
                               + log.read_text(errors='replace')[-3000:])
        time.sleep(0.01)
    raise RuntimeError(f'{log.name}: no /{pattern}/ within {timeout} s')


def import_time(module: str, env) -> float:
    t0 = time.monotonic()
    subprocess.run([sys.executable, '-c', f'import {module}'], env=env,
                   check=True, capture_output=True)
    return time.monotonic() - t0


def requests(name, node_name, k, ctx, node_timeout=600.0):
    """[(wall s, extra)] of k identical requests to the node."""
    import rclpy
    from rclpy.node import Node
    node = Node('startup_bench', context=ctx)
    out = []
    try:
        if name == 'planner':
            from tspfl_msgs.srv import PlanSwingUp as T
            client = node.create_client(T, '/plan_swing_up')
            req = T.Request()
        elif name == 'sim':
            from tspfl_msgs.srv import ResetSimulation as T
            client = node.create_client(T, f'/{node_name}/reset')
            req = T.Request()
        else:
            from std_srvs.srv import Trigger as T
            client = node.create_client(T, f'/{node_name}/stop')
            req = T.Request()
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 60.0
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise RuntimeError(f'{name}: service not discovered')
            executor.spin_once(timeout_sec=0.01)
        for _ in range(k):
            t0 = time.monotonic()
            future = client.call_async(req)
            while not future.done():
                if time.monotonic() - t0 > node_timeout:
                    raise RuntimeError(f'{name}: no answer')
                executor.spin_once(timeout_sec=0.01)
            wall = time.monotonic() - t0
            resp = future.result()
            planned = (resp.plan.statistics.planning_time
                       if name == 'planner' else None)
            out.append((wall, planned, getattr(resp, 'message', '')))
        executor.shutdown()
    finally:
        node.destroy_node()
    return out


def phase_times(ctx, timeout=600.0):
    """One goal on the action (the config's request): [(phase, start s)] as
    the feedback shows them (a phase change is sent at once), the end."""
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.node import Node
    from tspfl_msgs.action import PlanSwingUp as A
    names = {A.Feedback.PHASE_SEARCH: 'search',
             A.Feedback.PHASE_REFINEMENT: 'refinement',
             A.Feedback.PHASE_CHECKS: 'checks',
             A.Feedback.PHASE_FEEDBACK_DESIGN: 'feedback design'}
    node = Node('startup_bench_phases', context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    client = ActionClient(node, A, '/plan_swing_up')
    runs, count = [], [0]

    def on_feedback(msg):
        fb = msg.feedback
        count[0] += 1
        key = (fb.attempt, names.get(fb.phase, fb.phase))
        if not runs or runs[-1][0] != key:
            runs.append((key, fb.elapsed))
    t0 = time.monotonic()
    while not client.server_is_ready():
        executor.spin_once(timeout_sec=0.01)
    send = client.send_goal_async(A.Goal(), feedback_callback=on_feedback)
    while not send.done():
        executor.spin_once(timeout_sec=0.01)
    t_goal = time.monotonic()
    result = send.result().get_result_async()
    while not result.done():
        if time.monotonic() - t0 > timeout:
            raise RuntimeError('no result')
        executor.spin_once(timeout_sec=0.01)
    end = time.monotonic() - t_goal
    client.destroy()
    executor.shutdown()
    node.destroy_node()
    return runs, end, count[0]


def cancel_latencies(n, ctx, phase='search', timeout=300.0):
    """Seconds from each cancel request to its CANCELED result."""
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from rclpy.node import Node
    from tspfl_msgs.action import PlanSwingUp as A
    node = Node('startup_bench_cancel', context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    client = ActionClient(node, A, '/plan_swing_up')

    def until(cond, what):
        t0 = time.monotonic()
        while not cond():
            if time.monotonic() - t0 > timeout:
                raise RuntimeError(f'timed out waiting for {what}')
            executor.spin_once(timeout_sec=0.005)
    until(client.server_is_ready, 'the action server')
    out = []
    for k in range(n):
        # (after the search: the config's own seed, whose search succeeds)
        goal = A.Goal(seed=k + 1 if phase == 'search' else 0)
        seen = []
        send = client.send_goal_async(
            goal, feedback_callback=lambda m: seen.append(m.feedback))
        until(send.done, 'the goal response')
        handle = send.result()
        result = handle.get_result_async()
        code = {'search': A.Feedback.PHASE_SEARCH,
                'checks': A.Feedback.PHASE_CHECKS,
                'feedback_design': A.Feedback.PHASE_FEEDBACK_DESIGN}[phase]
        until(lambda: seen and seen[-1].phase == code and (
            phase != 'search' or seen[-1].depth >= 5), f'{phase} feedback')
        t0 = time.monotonic()
        handle.cancel_goal_async()
        until(result.done, 'the result')
        out.append(time.monotonic() - t0)
        assert result.result().status == GoalStatus.STATUS_CANCELED
    client.destroy()
    executor.shutdown()
    node.destroy_node()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robot', default='pa', help='a config/<robot>.yaml')
    ap.add_argument('--cache', choices=('warm', 'cold'), default='warm')
    ap.add_argument('--requests', type=int, default=3)
    ap.add_argument('--cancel', type=int, default=0)
    ap.add_argument('--cancel-in', default='search',
                    choices=('search', 'checks', 'feedback_design'))
    ap.add_argument('--domain', type=int, default=90 + os.getpid() % 10)
    args = ap.parse_args(argv)
    config = REPO / 'config' / f'{args.robot}.yaml'
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0')
    os.environ.update(ROS_DOMAIN_ID=str(args.domain),
                      ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    tmp = Path(tempfile.mkdtemp(prefix='tspfl_startup_'))
    # an empty plan library: the first request is planned, not looked up
    env['TSPFL_PLAN_LIBRARY'] = str(tmp / 'plan_library')
    if args.cache == 'cold':
        env['NUMBA_CACHE_DIR'] = str(tmp / 'numba_cache')
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    print(f'# startup_bench: robot {args.robot}, numba cache {args.cache} '
          f'({env.get("NUMBA_CACHE_DIR", "numba default")}), '
          f'ROS_DOMAIN_ID {args.domain}, {os.cpu_count()} cores, '
          f'load average {os.getloadavg()[0]:.1f}')
    print(f'# command: python bench/startup_bench.py '
          + ' '.join(argv if argv is not None else sys.argv[1:]))
    rows = []
    for name, exe, module, ready, node_name in NODES:
        imp = import_time(module, env)
        log = tmp / f'{name}.log'
        with open(log, 'wb') as f:
            t0 = time.monotonic()
            proc = subprocess.Popen(
                [exe, '--ros-args', '--params-file', str(config)], env=env,
                stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            up = wait_for(log, ready, proc, 600.0) - t0
            reqs = requests(name, node_name, args.requests, ctx)
            phases = phase_times(ctx) if name == 'planner' else None
            cancels = (cancel_latencies(args.cancel, ctx, args.cancel_in)
                       if name == 'planner' and args.cancel else [])
        finally:
            proc.send_signal(2)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        rows.append((name, imp, up, reqs, cancels))
        if phases:
            planner_phases = phases
    print()
    print(f'{"node":<11} {"import s":>8} {"ready s":>8}  requests: wall s '
          f'(planner: planned s + overhead s)')
    for name, imp, up, reqs, _ in rows:
        cells = []
        for wall, planned, _ in reqs:
            cells.append(f'{wall:.3f}' if planned is None else
                         f'{wall:.2f} ({planned:.2f} + {wall - planned:.2f})')
        print(f'{name:<11} {imp:>8.2f} {up:>8.2f}  ' + '   '.join(cells))
    for name, _, _, reqs, cancels in rows:
        if name == 'planner':
            print(f'# planner answers: {reqs[0][2][:150]}')
        if name == 'planner':
            runs, end, count = planner_phases
            cells = []
            for i, ((attempt, phase), start) in enumerate(runs):
                stop = runs[i + 1][1] if i + 1 < len(runs) else end
                cells.append(f'{phase} {stop - start:.2f}' + (
                    f' (attempt {attempt})' if attempt > 1 else ''))
            print(f'# one goal on the action, phases as its feedback shows '
                  f'them, s: ' + ', '.join(cells) + f'; result after '
                  f'{end:.2f} s, {count} feedback messages '
                  f'({count / end:.1f} per s)')
        if cancels:
            print(f'# cancel in {args.cancel_in} -> CANCELED result, s '
                  f'({len(cancels)} goals): '
                  + ' '.join(f'{c:.3f}' for c in cancels)
                  + f'; median {statistics.median(cancels):.3f}, max '
                  f'{max(cancels):.3f}')
    rclpy.try_shutdown(context=ctx)
    return 0


if __name__ == '__main__':
    sys.exit(main())
