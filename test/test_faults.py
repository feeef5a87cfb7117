"""Peers that stop, die and come back, as real processes over DDS.

Each case freezes (SIGSTOP) or kills (SIGKILL) one node of a running
loop and checks what the others do, on their topics and exit codes only:
the simulator goes to zero torque when its controller stops commanding it
(realtime mode), a controller that comes back commands it again, and a
planner that stops or dies in the middle of a request leaves its client
with an answer or a clear exit code (5: the planner left), never a hang.
"""

import signal

import pytest

from conftest import HELPERS, REPO
from test_sim_node import node_argv

pytestmark = pytest.mark.ros


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def controller(launch, name='controller'):
    return launch.command(node_argv('tspfl_controller', 'controller_node',
                                    'controller', 'replan.enabled:=false'),
                          name=name)


def realtime_loop(launch, probe):
    """sim (realtime) and controller tracking a short plan, until the
    simulator applies the controller's torque; returns (sim, ctl, status)."""
    from tspfl_msgs.msg import SimulatorStatus
    status = probe.record('/sim/status', SimulatorStatus, keep=50)
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim', 'mode:=realtime',
                                   'status_period:=0.1'), name='sim')
    ctl = controller(launch)
    plan = launch.script(HELPERS / 'publish_plan.py', '--depth', '15', '--seed', '1')
    plan.wait_for_output(r'^PUBLISHED', timeout=180.0)

    def logs():
        return '\n'.join(p.describe() for p in (sim, ctl, plan))
    probe.wait_for(lambda: status and any(status[-1].effort), 120,
                   "the simulator applying the controller's torque", on_timeout=logs)
    return sim, ctl, status, logs


def accepted(status):
    return status[-1].commands_accepted if status else 0


def test_a_frozen_controller_leaves_zero_torque_and_resumes(launch, probe):
    sim, ctl, status, logs = realtime_loop(launch, probe)
    ctl.send_signal(signal.SIGSTOP)
    try:
        probe.wait_for(lambda: not any(status[-1].effort), 20,
                       'zero torque once the commands stop', on_timeout=logs)
        frozen = accepted(status)
        mark = status.received
        probe.wait_for(lambda: status.received >= mark + 3, 20, 'more status')
        assert accepted(status) == frozen        # nothing came meanwhile
    finally:
        ctl.send_signal(signal.SIGCONT)
    probe.wait_for(lambda: accepted(status) > frozen and any(status[-1].effort), 30,
                   'commands and torque again after SIGCONT', on_timeout=logs)
    assert sim.is_running() and ctl.is_running()


def test_a_killed_controller_leaves_zero_torque_and_a_new_one_commands(launch, probe):
    sim, ctl, status, logs = realtime_loop(launch, probe)
    ctl.send_signal(signal.SIGKILL)
    ctl.wait(timeout=10.0)
    probe.wait_for(lambda: not any(status[-1].effort), 20,
                   'zero torque once the controller is gone', on_timeout=logs)
    before = accepted(status)
    again = controller(launch, name='controller2')   # the plan is latched on /plan
    probe.wait_for(lambda: accepted(status) > before and any(status[-1].effort), 120,
                   'the new controller commanding the simulator',
                   on_timeout=lambda: logs() + again.describe())
    assert sim.is_running()


def planner(launch, name='planner'):
    """The Acrobot's planner: its plans come in seconds."""
    return launch.command(node_argv('tspfl_planner', 'planner_node', 'planner',
                                    config=REPO / 'config' / 'pa.yaml'), name=name)


def plan_client(launch, *args):
    return launch.command([REPO / '.venv' / 'bin' / 'plan_client', *args],
                          name='plan_client')


def test_a_frozen_planner_answers_once_it_runs_again(launch):
    node = planner(launch)
    node.wait_for_output(r'planning swing-ups for', timeout=120.0)
    client = plan_client(launch, '--seed', '1', '--timeout', '600')
    client.wait_for_output(r'progress: ', timeout=120.0)   # the planner is at it
    node.send_signal(signal.SIGSTOP)
    try:
        assert client.is_running()
    finally:
        node.send_signal(signal.SIGCONT)
    assert client.wait(timeout=600.0) == 0, client.describe() + node.describe()
    assert node.is_running()


def test_a_planner_killed_in_a_request_gives_its_client_an_exit_and_a_new_one_serves(launch):
    node = planner(launch)
    node.wait_for_output(r'planning swing-ups for', timeout=120.0)
    client = plan_client(launch, '--seed', '1', '--timeout', '600')
    client.wait_for_output(r'progress: ', timeout=120.0)
    node.send_signal(signal.SIGKILL)
    node.wait(timeout=10.0)
    # the client notices the planner leave the graph (long before --timeout)
    assert client.wait(timeout=120.0) == 5, client.describe()
    assert 'left the graph' in client.output()
    again = planner(launch, name='planner2')
    again.wait_for_output(r'planning swing-ups for', timeout=120.0)
    second = plan_client(launch, '--seed', '1', '--timeout', '600')
    assert second.wait(timeout=600.0) == 0, second.describe() + again.describe()
