"""The controller node with the simulator, as real processes over DDS: it
tracks a plan from /plan, goes to zero torque on stale joint states and
resumes, and a lockstep run is the same trajectory twice."""

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from conftest import HELPERS
from test_sim_node import node_argv, ns

pytestmark = pytest.mark.ros

IDLE, TRACKING, HOLDING, SAFE = 0, 1, 2, 3


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def start_loop(launch, mode, *controller_params, plan_depth=10, plan_seed=1,
               sim_params=(), before_controller=None):
    """sim, controller and a short plan (the planner's search cut at
    ``plan_depth`` steps of 0.15 s) on /plan. ``before_controller(sim)`` runs
    between the simulator's start and the controller's."""
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim', f'mode:={mode}',
                                   *sim_params),
                         name='sim')
    if before_controller:
        before_controller(sim)
    ctl = launch.command(node_argv('tspfl_controller', 'controller_node', 'controller',
                                   'replan.enabled:=false', *controller_params),
                         name='controller')
    plan = launch.script(HELPERS / 'publish_plan.py', '--depth', str(plan_depth),
                         '--seed', str(plan_seed))
    plan.wait_for_output(r'^PUBLISHED', timeout=180.0)
    return sim, ctl, plan


def test_zero_torque_on_stale_joint_states_then_resume(launch, probe):
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState
    states = probe.record('/controller_state', ControllerState, keep=200)
    commands = probe.record('/effort_command', JointState, keep=200)
    sim, ctl, plan = start_loop(launch, 'realtime', 'joint_state_timeout:=1.0',
                                'state_period:=0.0', plan_depth=15)

    def logs():
        return '\n'.join(p.describe() for p in (sim, ctl, plan))
    probe.wait_for(lambda: states and states[-1].mode == TRACKING, 120,
                   'the controller tracking the plan', on_timeout=logs)
    probe.wait_for(lambda: commands and any(commands[-1].effort), 20,
                   'a non-zero torque command', on_timeout=logs)
    assert list(commands[-1].name) == ['joint2', 'joint3', 'joint4', 'joint5']
    # freeze the simulator: no more joint states
    sim.send_signal(signal.SIGSTOP)
    try:
        probe.wait_for(lambda: states and states[-1].mode == SAFE, 30,
                       'zero-torque mode', on_timeout=logs)
        assert 'stale joint states' in states[-1].status
        # (counted by ``received``: the box's length stops at ``keep``; a
        # wait on its length timed out once the box was full)
        n = commands.received
        probe.wait_for(lambda: commands.received >= n + 3, 10,
                       'zero commands while the joint states are stale')
        assert all(not any(c.effort) for c in commands.since(n))
        assert all(not any(s.effort) for s in states if s.mode == SAFE)
    finally:
        sim.send_signal(signal.SIGCONT)
    probe.wait_for(lambda: states and states[-1].mode in (TRACKING, HOLDING), 30,
                   'tracking again after the joint states came back', on_timeout=logs)
    probe.wait_for(lambda: commands and any(commands[-1].effort), 20,
                   'a non-zero torque again', on_timeout=logs)
    out = ctl.output()
    # said once (not every cycle), and said that it recovered
    assert out.count('zero torque: stale joint states') == 1, out
    assert 'recovered from "stale joint states"' in out, out
    assert ctl.is_running() and sim.is_running()


def record_lockstep_run(launch, seed, until_s, serialized=True):
    """One lockstep run recorded by a fresh probe (nothing of an earlier
    run can arrive in it); ``serialized``: the nodes' serialized_io. The
    controller starts only once the probe has heard the simulator's first
    state: in lockstep the simulator holds t = 0 until a controller answers,
    so the probe is matched before the loop moves and misses nothing (CI
    runs where it matched later lost the first 0.5 s of the run)."""
    from ros_probe import Probe
    from sensor_msgs.msg import JointState
    probe = Probe()
    io = [] if serialized else ['serialized_io:=false']
    try:
        # (a queue for the whole run: the probe may fall behind the loop)
        box = probe.record('/joint_states', JointState, depth=20000)

        def hear_first_state(sim):
            probe.wait_for(lambda: box, 60, "the simulator's first state",
                           on_timeout=sim.describe)
        sim, ctl, plan = start_loop(launch, 'lockstep', *io, plan_depth=8,
                                    plan_seed=seed, sim_params=io,
                                    before_controller=hear_first_state)
        probe.wait_for(lambda: box and ns(box[-1].header.stamp) >= until_s * 1e9, 240,
                       f'{until_s} s of sim time',
                       on_timeout=lambda: sim.describe() + ctl.describe())
        for p in (ctl, sim, plan):
            p.stop()
        return {ns(m.header.stamp): (tuple(m.position), tuple(m.velocity),
                                     tuple(m.effort)) for m in box}
    finally:
        probe.close()


def test_lockstep_gives_the_same_trajectory_twice(launch):
    """Same seed, same plan, same controller: the simulator publishes the same
    states at the same stamps, bit for bit (compared wherever both runs'
    recordings hold a stamp)."""
    a = record_lockstep_run(launch, seed=3, until_s=2.0)
    b = record_lockstep_run(launch, seed=3, until_s=2.0)
    common = sorted(set(a) & set(b))
    # 2 s at 500 Hz is 1001 states; a reader under load may still drop a few
    assert common[0] == 0 and len(common) >= 0.95 * 1001, (
        len(a), len(b), len(common))
    moved = 0
    for t in common:
        assert a[t] == b[t], f'runs differ at t = {t * 1e-9:.3f} s'
        moved += any(a[t][2])
    assert moved > 0.5 * len(common)           # torque was applied: it moved
    assert np.abs(np.array(a[common[-1]][0])).max() > 0.05


def test_serialized_io_gives_the_trajectory_of_plain_messages(launch):
    """The loop's topics taken and published serialized (the default) or as
    plain messages (serialized_io:=false in both nodes): the same states,
    bit for bit."""
    a = record_lockstep_run(launch, seed=4, until_s=1.5)
    b = record_lockstep_run(launch, seed=4, until_s=1.5, serialized=False)
    common = sorted(set(a) & set(b))
    assert common[0] == 0 and len(common) >= 0.95 * 751, (
        len(a), len(b), len(common))
    for t in common:
        assert a[t] == b[t], f'runs differ at t = {t * 1e-9:.3f} s'
    assert sum(any(a[t][2]) for t in common) > 0.5 * len(common)


def test_zero_torque_on_non_finite_or_malformed_state_then_resume(launch, probe):
    """The test plays the simulator: it publishes /joint_states itself."""
    import math
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState
    states = probe.record('/controller_state', ControllerState, keep=100)
    commands = probe.record('/effort_command', JointState, keep=100)
    # (a long joint_state_timeout: the test's own pauses between the states
    # it sends are not what this test checks)
    ctl = launch.command(node_argv('tspfl_controller', 'controller_node', 'controller',
                                   'replan.enabled:=false', 'state_period:=0.0',
                                   'joint_state_timeout:=60.0'),
                         name='controller')
    plan = launch.script(HELPERS / 'publish_plan.py', '--depth', '6')
    plan.wait_for_output(r'^PUBLISHED', timeout=180.0)
    pub = probe.publisher('/joint_states', JointState)
    names = ['joint1', 'joint2', 'joint3', 'joint4', 'joint5']
    k = [0]

    def send(position, velocity=None, joint_names=names):
        k[0] += 1
        m = JointState()
        m.header.stamp = Time(sec=0, nanosec=2_000_000 * k[0])
        m.name = list(joint_names)
        m.position = [float(x) for x in position]
        m.velocity = [0.0] * len(position) if velocity is None else velocity
        m.effort = [0.0] * len(position)
        pub.publish(m)
        return 2_000_000 * k[0]

    def answer(stamp):
        got = [c for c in commands if ns(c.header.stamp) == stamp]
        return got[-1] if got else None

    def step(position, **kw):
        """Send a state; return the command answering it, once the
        controller state of that stamp is in too."""
        stamp = send(position, **kw)
        probe.wait_for(lambda: answer(stamp) and states
                       and ns(states[-1].header.stamp) == stamp, 30,
                       f'the answer to {stamp}',
                       on_timeout=lambda: ctl.describe() + plan.describe())
        return answer(stamp)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 30, 'the controller')

    def tracking():
        # IDLE until the plan arrives (no answers then): keep offering states
        send([0.01, 0.0, 0.0, 0.0, 0.0])
        probe.spin(0.1)
        return states and states[-1].mode == TRACKING
    probe.wait_for(tracking, 60, 'tracking', on_timeout=ctl.describe)
    assert any(step([0.02, 0.01, 0.0, 0.0, 0.0]).effort)
    for bad, kind in (([math.nan, 0.0, 0.0, 0.0, 0.0], 'non-finite joint state'),
                      ([0.0, math.inf, 0.0, 0.0, 0.0], 'non-finite joint state')):
        c = step(bad)
        assert not any(c.effort)
        assert states[-1].mode == SAFE and kind in states[-1].status
        # recovers with the next good state
        c = step([0.02, 0.01, 0.0, 0.0, 0.0])
        assert any(c.effort) and states[-1].mode in (TRACKING, HOLDING)
    # a state missing a joint: zero torque (answered with the last stamp
    # the controller could read), then recovery
    send([0.0] * 4, joint_names=names[:4])
    probe.wait_for(lambda: states[-1].mode == SAFE
                   and 'malformed joint state' in states[-1].status, 10,
                   'malformed-state mode')
    c = step([0.02, 0.01, 0.0, 0.0, 0.0])
    assert any(c.effort)
    out = ctl.output()
    assert out.count('zero torque: non-finite joint state') == 2, out  # once per episode
    assert 'recovered from "malformed joint state"' in out, out
    assert ctl.is_running()


def _sockets_and_shm(pid):
    """(local addresses of the process's UDP and TCP sockets, as
    /proc/net lists them; whether it maps a Fast DDS shared-memory file)."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    local = []
    for table in ('udp', 'udp6', 'tcp', 'tcp6'):
        for line in Path(f'/proc/net/{table}').read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                local.append(fields[1])
    maps = Path(f'/proc/{pid}/maps').read_text()
    return local, '/dev/shm/fastrtps_' in maps


def test_the_controller_sends_over_udp_on_the_loopback_alone(launch, probe):
    """Localhost discovery (this run's) kept, shared memory off
    (tspfl_ros.transport): every socket of the controller is bound to
    127.0.0.1 and it maps no Fast DDS segment, yet it is on the graph. Its
    plan relay, which moves large plans, keeps the user's transports
    (shared memory)."""
    from std_srvs.srv import Trigger
    ctl = launch.command(node_argv('tspfl_controller', 'controller_node',
                                   'controller'), name='controller')
    ctl.wait_for_output(r'DDS transport: UDPv4 alone on 127\.0\.0\.1', 60)
    # on the graph both ways: a service answers
    assert probe.call(Trigger, '/controller/stop', Trigger.Request()).success
    local, shm = _sockets_and_shm(ctl.pid)
    assert local and all(a.startswith('0100007F:') for a in local), local
    assert not shm
    def relay():
        kids = [int(k) for task in Path(f'/proc/{ctl.pid}/task').iterdir()
                for k in (task / 'children').read_text().split()]
        return kids[0] if kids else None
    probe.wait_for(lambda: relay() is not None, 30, 'the plan relay')
    pid = relay()
    probe.wait_for(lambda: _sockets_and_shm(pid)[1], 30,
                   "the relay's shared memory", on_timeout=ctl.describe)
