"""The controller node against bad input and failing peers, as real
processes over DDS: parameters set at run time (read-only ones refused),
payloads on /joint_states that are no JointState, malformed plans, plans
arriving while the loop runs in realtime, and a simulator killed and
started again."""

import re
import signal

import numpy as np
import pytest

from conftest import HELPERS
from test_controller_node import HOLDING, TRACKING, start_loop
from test_sim_node import node_argv, ns

pytestmark = pytest.mark.ros

NAMES = ['joint1', 'joint2', 'joint3', 'joint4', 'joint5']


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def synthetic_plan(points, stamp_sec, **fields):
    """A PAAAA plan of ``points`` knots, 1 ms apart, from the hanging rest
    (constant pose, zero passive torque): valid, cheap to build."""
    from builtin_interfaces.msg import Duration
    from msg_samples import make_plan
    from trajectory_msgs.msg import JointTrajectoryPoint
    from tspfl_msgs.msg import TaskSpacePoint
    m = make_plan(stamp_sec)
    m.header.stamp.sec = stamp_sec
    jp, tp = [], []
    for k in range(points):
        d = Duration(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
        jp.append(JointTrajectoryPoint(
            positions=[0.0] * 5, velocities=[0.0] * 5,
            accelerations=[0.0] * 5, effort=[0.0, 0.1, 0.1, 0.1, 0.1],
            time_from_start=d))
        tp.append(TaskSpacePoint(y=[0.0, 0.4], y_dot=[0.0, 0.0],
                                 y_ddot=[0.0, 0.0], time_from_start=d))
    m.joint_trajectory.points = jp
    m.task_space_trajectory.points = tp
    m.feedback_gains, m.feedback_period = [], 0.0
    for name, value in fields.items():
        setattr(m, name, value)
    return m


def controller(launch, *params):
    return launch.command(node_argv('tspfl_controller', 'controller_node',
                                    'controller', 'replan.enabled:=false',
                                    *params), name='controller')


def test_parameters_set_at_run_time(launch, probe):
    """A read-only parameter's set is refused by name; an applied one
    (state_period) takes effect: /controller_state at every control period."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from tspfl_msgs.msg import ControllerState
    states = probe.record('/controller_state', ControllerState, depth=5000)
    sim, ctl, plan = start_loop(launch, 'lockstep', plan_depth=15)
    # tracking, or holding its end: in lockstep the short plan can be over
    # before this probe's subscription has matched the controller's
    probe.wait_for(lambda: states.received > 20 and states[-1].mode
                   in (TRACKING, HOLDING), 120, 'tracking or holding',
                   on_timeout=ctl.describe)

    def set_double(name, value):
        p = Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))
        return probe.call(SetParameters, '/controller/set_parameters',
                          SetParameters.Request(parameters=[p])).results[0]
    r = set_double('control_period', 0.004)
    assert not r.successful and 'control_period' in r.reason, r.reason
    r = set_double('state_period', 0.0)
    assert r.successful, r.reason
    n = states.received
    probe.wait_for(lambda: states.received >= n + 30, 60,
                   'controller states after the change')
    stamps = [ns(s.header.stamp) for s in states[n + 10:]]
    steps = set(np.diff(stamps))
    assert steps == {2_000_000}, steps     # every control period now
    assert ctl.is_running()


def test_payloads_that_are_no_joint_state_are_refused(launch, probe):
    """Truncated, header-only and 4 G-count payloads: refused, counted,
    logged by name; the controller keeps answering good states."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState
    commands = probe.record('/effort_command', JointState)
    states = probe.record('/controller_state', ControllerState)
    ctl = controller(launch, 'joint_state_timeout:=60.0', 'state_period:=0.0')
    plan = launch.script(HELPERS / 'publish_plan.py', '--depth', '6')
    plan.wait_for_output(r'^PUBLISHED', timeout=180.0)
    pub = probe.publisher('/joint_states', JointState)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 30,
                   'the controller')
    k = [0]

    def good():
        k[0] += 1
        m = JointState(name=NAMES, position=[0.01] + [0.0] * 4,
                       velocity=[0.0] * 5, effort=[0.0] * 5)
        m.header.stamp.nanosec = 2_000_000 * k[0]
        return m

    def tracking():
        pub.publish(good())
        probe.spin(0.1)
        return states and states[-1].mode == TRACKING
    probe.wait_for(tracking, 60, 'tracking', on_timeout=ctl.describe)
    raw = serialize_message(good())
    huge = bytearray(raw)
    huge[12:16] = b'\xff\xff\xff\xff'          # frame_id: 4 G characters
    names_count = bytearray(raw)
    names_count[20:24] = b'\xff\xff\xff\x7f'   # name: 2 G strings
    for bad in (raw[:len(raw) // 2], raw[:16], raw[:3], bytes(huge),
                bytes(names_count), b'\x00\x01\x00\x00' + b'\xff' * 40):
        pub.publish(bad)
    m = good()
    pub.publish(m)
    probe.wait_for(lambda: any(ns(c.header.stamp) == ns(m.header.stamp)
                               for c in commands), 30,
                   'the answer to the good state after the bad ones',
                   on_timeout=ctl.describe)
    out = ctl.wait_for_output(r'refused a /joint_states message', 10).string
    assert 'that is not a sensor_msgs/JointState' in out
    assert ctl.is_running()


@pytest.mark.parametrize('change, field', [
    (dict(feedback_period=5e-324, feedback_gains=[0.5] * 20),
     'feedback_period'),
    ('collocated-0', 'task_space_trajectory'),
    ('noncollocated-0', 'task_space_trajectory'),
    ('too-many', 'joint_trajectory.points'),
])
def test_malformed_plans_are_refused_by_name(launch, probe, change, field):
    from rclpy.serialization import serialize_message
    from tspfl_msgs.msg import SwingUpPlan
    ctl = controller(launch)
    ctl.wait_for_output(r'waiting for a plan', 120)
    if isinstance(change, dict):
        m = synthetic_plan(50, 7, **change)
        raw = serialize_message(m)
    elif change == 'too-many':
        m = synthetic_plan(3, 7)
        raw = bytearray(serialize_message(m))
        # the joint points' count, right after the trajectory's joint
        # names (the second 'joint5' of the message), aligned to 4
        from tspfl_ros.messages import MAX_PLAN_POINTS
        at = raw.index(b'joint5\x00', raw.index(b'joint5\x00') + 1) + 7
        at += -(at - 4) % 4
        assert raw[at:at + 4] == (3).to_bytes(4, 'little')
        raw[at:at + 4] = (MAX_PLAN_POINTS + 1).to_bytes(4, 'little')
        raw = bytes(raw)
    else:
        m = synthetic_plan(50, 7)
        m.task_space_trajectory.task_space = change.split('-')[0]
        m.task_space_trajectory.coordinate_names = []
        m.task_space_trajectory.coordinate_units = []
        for p in m.task_space_trajectory.points:
            p.y = p.y_dot = p.y_ddot = []
        raw = serialize_message(m)
    pub = probe.publisher('/plan', SwingUpPlan, latched=True)
    pub.publish(raw)
    out = ctl.wait_for_output(r'refused a plan \(received on /plan\): (.*)',
                              60).group(1)
    assert out.startswith(field) or field in out, out
    assert ctl.is_running()
    # still serving: ~/stop answers
    from std_srvs.srv import Trigger
    assert probe.call(Trigger, '/controller/stop', Trigger.Request()).success


def test_plans_arriving_do_not_stall_the_loop(launch, probe, tmp_path):
    """Realtime: while plans of 2,000 and 50,000 points arrive, the
    simulator keeps getting fresh commands. Measured where it matters, by
    the simulator (/sim/status): the oldest its held command got, in sim
    time, stays below the 0.1 s command timeout, and no period goes with
    zero torque for want of a command. (Reading and preparing a
    50,000-point plan in the loop's thread would hold it up for seconds.)
    Sim time, not wall time: a simulator that falls behind the wall clock
    slows sim time down instead of skipping it."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState, SimulatorStatus
    commands = probe.record('/effort_command', JointState, keep=100)
    states = probe.record('/controller_state', ControllerState, keep=100)
    status = probe.record('/sim/status', SimulatorStatus, depth=1000)
    files = []
    for i, n in enumerate((2000, 2000, 50000, 2000)):
        files.append(tmp_path / f'plan{i}.cdr')
        files[-1].write_bytes(serialize_message(synthetic_plan(n, 100 + i)))
    sim, ctl, plan = start_loop(launch, 'realtime', plan_depth=10,
                                sim_params=('status_period:=0.1',))
    probe.wait_for(lambda: states and states[-1].mode == TRACKING, 120,
                   'tracking', on_timeout=ctl.describe)
    probe.wait_for(lambda: commands.received > 200, 30, 'commands')
    # a plan-free stretch of the same run, for comparison
    mark = status.received
    probe.wait_for(lambda: status.received > mark + 10, 30, 'statuses')
    baseline = max(s.command_age_max for s in status.since(mark))
    mark, log_mark = status.received, len(ctl.output())
    for i, path in enumerate(files):
        pub = launch.script(HELPERS / 'publish_raw_plan.py', path,
                            name=f'plan{i}')
        probe.wait_for(lambda: re.search(rf'seed {100 + i}, goal level',
                                         ctl.output()), 120,
                       f'plan {i} adopted', on_timeout=ctl.describe)
        n = commands.received
        probe.wait_for(lambda: commands.received > n + 50, 30,
                       'commands after the plan')
        pub.stop()
    end = status.received
    probe.wait_for(lambda: status.received > end + 1, 30, 'statuses')
    during = status.since(mark)
    assert status.received == len(status)           # none dropped here
    age = max(s.command_age_max for s in during)
    # counted from the last status before the first plan
    timeouts = during[-1].command_timeouts - status[mark - 1].command_timeouts
    assert age < 0.1 and timeouts == 0, (
        f'while plans arrived the held command got {age:.3f} s old '
        f'({baseline:.3f} s without plans) and {timeouts} periods went with '
        f'zero torque')
    assert 'zero torque' not in ctl.output()[log_mark:]
    assert ctl.is_running()


def test_a_restarted_simulator_is_commanded_again(launch, probe):
    from sensor_msgs.msg import JointState
    commands = probe.record('/effort_command', JointState, keep=200)
    sim, ctl, plan = start_loop(launch, 'lockstep', plan_depth=15)
    probe.wait_for(lambda: commands.received > 200, 120, 'commands',
                   on_timeout=ctl.describe)
    last = max(ns(c.header.stamp) for c in commands)
    sim.send_signal(signal.SIGKILL)
    sim.wait(10)
    sim2 = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                    'mode:=lockstep'), name='sim2')
    n = commands.received
    # the new run's commands: stamps from its own t = 0 on, moving
    probe.wait_for(lambda: commands.received > n + 100 and
                   ns(commands[-1].header.stamp) < last, 120,
                   'commands to the restarted simulator',
                   on_timeout=lambda: ctl.describe() + sim2.describe())
    out = ctl.output()
    assert 'the simulator started again' in out, out
    assert any(any(c.effort) for c in commands.since(n))
    assert ctl.is_running() and sim2.is_running()


def test_a_destroyed_controller_leaves_no_helper_process():
    """A controller built in another program (here this test's) and then
    destroyed ends its plan relay's process: the relay, left running,
    would stay on /plan as a reader every later plan is sent to."""
    import time
    import rclpy
    from conftest import REPO
    rclpy.init(args=['--ros-args', '--params-file',
                     str(REPO / 'config' / 'paaaa.yaml')])
    try:
        from tspfl_controller.controller_node import ControllerNode
        node = ControllerNode()
        deadline = time.monotonic() + 60.0
        while node.relay.proc is None and time.monotonic() < deadline:
            time.sleep(0.05)
        proc = node.relay.proc
        assert proc is not None and proc.poll() is None
        node.destroy_node()
        assert proc.wait(timeout=10.0) is not None
        # the thread that would start the relay again has ended, without
        # starting another
        node.relay._thread.join(timeout=10.0)
        assert not node.relay._thread.is_alive()
        assert node.relay.proc is proc and node.relay.starts == 1
    finally:
        rclpy.try_shutdown()
