"""The planner node as its own process, called over DDS from other processes."""

import json
import math
import re

import pytest

from conftest import HELPERS

pytestmark = pytest.mark.ros

# A configuration that plans and verifies in seconds on 2 cores: the paper's
# Acrobot experiment robot class (PA, 2 N m) with the 1-DOF theta_com task.
# The paper's 5-link robot takes longer per request and does not verify on
# every seed (bench/plan_bench.py, docs/benchmarks.md).
FAST_ROBOT = ['-p', 'robot.pattern:=PA', '-p', 'search.task:=theta_com',
              '-p', 'search.action_half_width:=[1.5]',
              '-p', 'search.depth_limit:=200', '-p', 'search.max_time:=120.0',
              '-p', 'attempts:=4']
SMALL_SEARCH = ['-p', 'search.actions_per_dim:=5', '-p',
                'search.nodes_per_depth:=40', '-p', 'search.depth_limit:=6']


def start_planner(launch, *params):
    node = launch.command(['planner_node', '--ros-args', *params],
                          name='planner')
    # (numba compiles the kernels first: slow with a cold cache and busy cores)
    node.wait_for_output(r'planning swing-ups for', timeout=240.0)
    return node


def client(launch, *args, name='client'):
    return launch.command(['plan_client', '--timeout', '240', *args],
                          name=name)


def test_plan_over_dds_is_verified(launch, tmp_path):
    planner = start_planner(launch, *FAST_ROBOT)
    out = tmp_path / 'plan.json'
    c = client(launch, '--seed', '1', '--save', str(out))
    rc = c.wait(timeout=300.0)
    text = c.output()
    assert rc == 0, c.describe() + planner.describe()
    assert 'success: True (ERROR_NONE)' in text
    assert re.search(r'verified: segments True .* closed loop True '
                     r'\(level [123]\)', text)
    plan = json.loads(out.read_text())
    assert plan['joint_pattern'] == 'PA'
    n = len(plan['joint_names'])
    # passive torques exactly zero, actuated within the limit
    for effort in plan['effort']:
        assert len(effort) == n and effort[0] == 0.0
        assert abs(effort[1]) <= 2.0
    assert plan['statistics']['goal_level_reached'] >= 1
    assert plan['statistics']['final_goal_error'] < 0.1
    assert plan['time'] == sorted(plan['time'])
    # the plan's own feedback came with it: one 1 x 4 gain per period
    # (the Acrobot's theta_com task) over the plan's duration
    assert re.search(r"^feedback: \d+ gain values, one gain per 2 ms", text,
                     re.M), text
    period = plan['feedback_period']
    assert period == 0.002
    assert len(plan['feedback_gains']) == 4 * math.ceil(
        plan['time'][-1] / period - 1e-9)
    # the verified plan was published on /plan, transient-local: a late
    # subscriber still receives it
    listener = launch.script(HELPERS / 'plan_listener.py', '--timeout', '30')
    assert listener.wait(timeout=60.0) == 0, listener.describe()
    line = re.search(r'^PLAN (\w+) (\d+) (\d+) (\d)', listener.output(),
                     re.M)
    assert line and line.group(1) == 'PA'
    assert int(line.group(2)) == len(plan['time'])
    assert int(line.group(3)) == plan['seed']
    # the same request again is answered from the plan library: the first
    # answer (its planning time and stamp aside)
    again = tmp_path / 'again.json'
    c = client(launch, '--seed', '1', '--save', str(again), name='again')
    assert c.wait(timeout=120.0) == 0, c.describe() + planner.describe()
    assert 'from the plan library (planned in ' in c.output(), c.output()
    second = json.loads(again.read_text())

    def comparable(p):
        p = {k: v for k, v in p.items() if k not in ('header', 'stamp')}
        p['statistics'] = {k: v for k, v in p['statistics'].items()
                           if 'time' not in k}
        return p
    assert comparable(second) == comparable(plan)
    # a later request with another outcome (a re-plan that fails, say) gets
    # its own answer: once, the node's log call raised on the change of
    # severity and every answer after a success became ERROR_INTERNAL
    c = client(launch, '--seed', '1', '--depth-limit', '2', name='after')
    assert c.wait(timeout=120.0) == 1, c.describe()
    assert 'ERROR_NO_PLAN' in c.output(), c.output() + planner.describe()
    assert planner.is_running()


def test_bad_requests_are_answered_and_node_keeps_serving(launch):
    planner = start_planner(launch, *SMALL_SEARCH)
    cases = [
        (['--start-position', '1 2'], 'start_position'),
        (['--start-position', '0 0 nan 0 0'], 'start_position'),
        (['--start-velocity', '0 0 0 0 inf'], 'start_velocity'),
        (['--max-planning-time', '-1'], 'max_planning_time'),
        (['--max-planning-time', 'nan'], 'max_planning_time'),
        (['--depth-limit', '1000000000'], 'depth_limit'),
        (['--actions-per-dim', '-3'], 'actions_per_dim'),
        (['--goal-level', '7'], 'goal_level'),
        (['--pruning-alpha', '1.5'], 'pruning_alpha'),
        (['--torque-margin', '1.0'], 'torque_margin'),
    ]
    for i, (args, field) in enumerate(cases):
        c = client(launch, *args, name=f'bad{i}')
        assert c.wait(timeout=60.0) == 1, c.describe()
        text = c.output()
        assert 'ERROR_INVALID_REQUEST' in text, text
        assert field in text, text
    # still serving: a valid (small) request is answered with the search's
    # own outcome, and a non-rest start state works (how a controller
    # re-plans)
    c = client(launch, '--start-position', '0.3 -0.2 0.1 0 0',
               '--start-velocity', '1 0 0 0 0', name='valid')
    assert c.wait(timeout=60.0) == 1, c.describe()
    assert 'ERROR_NO_PLAN' in c.output() and 'depth limit 6' in c.output()
    assert planner.is_running(), planner.describe()


def test_second_request_while_planning_is_refused(launch):
    # 0.2 N m cannot swing the chain up: the search runs until its time
    # limit (children never run out at this torque, and a depth takes a few
    # ms: 2000 depths took less than 40 s)
    planner = start_planner(launch, '-p', 'robot.torque_limit:=[0.2]',
                            '-p', 'search.depth_limit:=20000',
                            '-p', 'search.max_time:=40.0', '-p', 'attempts:=1')
    first = client(launch, '--seed', '2', name='first')
    planner.wait_for_output(r'planning from', timeout=60.0)
    # while it plans, the node answers its parameter service ...
    param = launch.script(HELPERS / 'param_get.py', '--node', 'planner',
                          '--name', 'robot.pattern', '--timeout', '30')
    assert param.wait(timeout=60.0) == 0, param.describe()
    assert 'VALUE PAAAA' in param.output()
    # ... and refuses a second request at once, with the reason
    second = client(launch, '--seed', '3', name='second')
    assert second.wait(timeout=60.0) == 1, second.describe()
    assert 'ERROR_BUSY' in second.output()
    assert first.is_running(), 'the first request should still be planning'
    # the first request ends on its time limit with a clear reason
    assert first.wait(timeout=240.0) == 1, first.describe()
    assert 'ERROR_TIMEOUT' in first.output() and 'timed out' in first.output()
    assert planner.is_running()


def test_balanced_plan_over_dds(launch, tmp_path):
    """Goal level 4 for the Acrobot over the service: a verified plan that
    ends upright at rest, with its hold; a request for level 4 whose budget
    is too short gets a clear answer and the node serves the next one."""
    planner = start_planner(launch, *FAST_ROBOT,
                            '-p', 'planner:refine.guesses:=[linear]')
    short = client(launch, '--seed', '1', '--goal-level', '4',
                   '--max-planning-time', '0.1', name='short')
    assert short.wait(timeout=300.0) == 1, short.describe()
    assert re.search(r'ERROR_(TIMEOUT|NO_PLAN)', short.output())
    assert 'refinement failed' in short.output(), short.output()
    out = tmp_path / 'plan.json'
    c = client(launch, '--seed', '1', '--goal-level', '4', '--save',
               str(out))
    rc = c.wait(timeout=600.0)
    text = c.output()
    assert rc == 0, c.describe() + planner.describe()
    assert 'success: True (ERROR_NONE)' in text
    assert 'goal level reached: 4' in text
    plan = json.loads(out.read_text())
    assert plan['statistics']['goal_level_reached'] == 4
    last = plan['positions'][-1]
    assert abs(math.remainder(last[0] - math.pi, 2 * math.pi)) < 1e-6
    assert abs(math.remainder(last[1], 2 * math.pi)) < 1e-6
    assert max(abs(v) for v in plan['velocities'][-1]) < 1e-6
    assert all(e[0] == 0.0 and abs(e[1]) <= 2.0 for e in plan['effort'])


def test_hostile_requests_get_their_code_and_node_keeps_serving(launch):
    """Requests a client can send but the planner cannot do as asked: each
    answered with its own code (never ERROR_INTERNAL), the huge search
    within its budget's code; parameters set at run time are checked and
    applied to the next request; the node serves a normal request after."""
    planner = start_planner(launch, *SMALL_SEARCH)
    # 4 x 10^5 leaves per depth with a 1 s budget: depth 4 alone holds
    # 390,625 children; the answer is the budget's code
    c = client(launch, '--nodes-per-depth', '400000', '--depth-limit',
               '1000', '--max-planning-time', '1', name='huge')
    assert c.wait(timeout=120.0) == 1, c.describe()
    assert 'ERROR_TIMEOUT' in c.output() and 'timed out' in c.output(), \
        c.output() + planner.describe()
    cases = [
        (['--seed=-1'], 'seed'),
        (['--seed=9223372036854775807'], 'seed'),
        (['--start-position', '1e308 0 0 0 0'], 'start_position'),
        (['--service', '/plan_swing_up', '--start-velocity',
          '0 0 0 0 -1e308'], 'start_velocity'),
        (['--nodes-per-depth', '1000000'], 'nodes_per_depth'),
        (['--step-duration', '0.01'], 'step_duration'),
    ]
    for i, (args, field) in enumerate(cases):
        c = client(launch, *args, name=f'hostile{i}')
        assert c.wait(timeout=60.0) == 1, c.describe()
        text = c.output()
        assert 'ERROR_INVALID_REQUEST' in text, text
        assert f'message: invalid request: {field}:' in text, text
    # a run-time change the options refuse is refused naming it; one they
    # take applies to the next request
    p = launch.script(HELPERS / 'param_set.py', '--node', 'planner',
                      '--name', 'search.substep', '--double', '0.5',
                      '--timeout', '30')
    assert p.wait(timeout=60.0) == 0, p.describe()
    assert re.search(r'^REFUSED search\.substep: .*step_duration',
                     p.output(), re.M), p.output()
    p = launch.script(HELPERS / 'param_set.py', '--node', 'planner',
                      '--name', 'search.depth_limit', '--integer', '3',
                      '--timeout', '30')
    assert p.wait(timeout=60.0) == 0, p.describe()
    assert 'SET OK' in p.output(), p.output()
    c = client(launch, '--seed', '1', name='normal')
    assert c.wait(timeout=120.0) == 1, c.describe()
    assert 'ERROR_NO_PLAN' in c.output() and 'depth limit 3' in \
        c.output(), c.output()
    assert planner.is_running(), planner.describe()


def test_a_client_killed_mid_request_holds_the_node_at_most_its_budget(
        launch):
    """A client that dies while its goal is planned (SIGKILL: no cancel)
    leaves the planner planning it to its budget; then the node serves the
    next request as usual."""
    import signal
    planner = start_planner(launch, *SMALL_SEARCH)
    # 10 % of the torque limits swing nothing up: the search runs to its
    # 20 s budget
    c = client(launch, '--torque-margin', '0.9', '--depth-limit', '20000',
               '--max-planning-time', '20', name='doomed')
    c.wait_for_output(r'^progress: search', timeout=120.0)
    c.send_signal(signal.SIGKILL)
    c.wait(timeout=30.0)
    # the dead client's goal ends on its budget, with the budget's reason
    planner.wait_for_output(r'no plan in [\d.]+ s: timed out after 20\.',
                            timeout=120.0)
    c = client(launch, '--seed', '1', name='next')
    assert c.wait(timeout=120.0) == 1, c.describe()
    assert 'ERROR_NO_PLAN' in c.output() and 'depth limit 6' in c.output()
    assert planner.is_running(), planner.describe()
