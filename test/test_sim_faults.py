"""The simulator node under malformed input, as a real process over DDS:
raw /effort_command payloads that are no sensor_msgs/JointState (a fixed
list of nasty ones, then seeded random and corrupted bytes) are refused and
counted on /sim/status, the node stays alive, /joint_states keeps coming
and a good command still steps; with plain messages (serialized_io off)
rclpy's own deserializer meets the same bytes and the node runs on."""

import random

import pytest

from conftest import REPO, VENV
from sim_payloads import good, nasty

pytestmark = pytest.mark.ros

CONFIG = REPO / 'config' / 'paaaa.yaml'


def sim_argv(*params):
    argv = [VENV / 'lib' / 'tspfl_sim' / 'sim_node', '--ros-args',
            '--params-file', CONFIG]
    for p in params:
        argv += ['-p', f'sim:{p}']
    return argv


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def start(launch, probe, *params):
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import SimulatorStatus
    js = probe.record('/joint_states', JointState, keep=100)
    status = probe.record('/sim/status', SimulatorStatus, keep=20)
    sim = launch.command(sim_argv('status_period:=0.1', *params), name='sim')
    probe.wait_for(lambda: js.received, 60, 'the first /joint_states',
                   on_timeout=sim.describe)
    pub = probe.publisher('/effort_command', JointState)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 30,
                   'the sim subscribing')
    return sim, js, status, pub


def refused_length(status):
    from tspfl_msgs.msg import SimulatorStatus as S
    return status[-1].commands_refused[S.REFUSED_LENGTH] if status else 0


def send_counted(probe, pub, status, sim, payloads, already=0):
    """Publish ``payloads`` ten at a time, each batch only once the node
    counted the previous one (a reader's keep-last queue never overflows)."""
    sent = already
    for k in range(0, len(payloads), 10):
        batch = payloads[k:k + 10]
        for raw in batch:
            pub.publish(raw)
        sent += len(batch)
        probe.wait_for(lambda: refused_length(status) == sent, 30,
                       f'{sent} refusals on /sim/status',
                       on_timeout=lambda: f'{status[-1] if status else None}'
                                          f'\n{sim.describe()}')
    return sent


def random_payloads(count, seed=20261217):
    """Seeded random bytes and corrupted commands, none a JointState the
    node could read (each is checked against the parser first)."""
    from tspfl_ros.joint_state_cdr import MalformedMessage, parse_joint_state
    rng = random.Random(seed)
    base = bytearray(good())
    out = []
    while len(out) < count:
        if rng.random() < 0.5:
            raw = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 120)))
        else:
            b = bytearray(base)
            for _ in range(rng.randrange(1, 6)):
                b[rng.randrange(len(b))] = rng.getrandbits(8)
            raw = bytes(b[:rng.randrange(1, len(b) + 1)])
        try:
            parse_joint_state(raw)
        except MalformedMessage:
            out.append(raw)
    return out


def test_nasty_and_random_payloads_are_refused_and_the_sim_runs_on(launch, probe):
    sim, js, status, pub = start(launch, probe)
    payloads = [raw for _, raw in nasty()]
    sent = send_counted(probe, pub, status, sim, payloads)
    assert status[-1].last_refusal.startswith(
        'length: not a sensor_msgs/JointState: ')
    sent = send_counted(probe, pub, status, sim, random_payloads(200), sent)
    # alive, still waiting at t = 0, still publishing (the resend)
    assert sim.is_running(), sim.describe()
    before = js.received
    probe.wait_for(lambda: js.received > before, 10, 'more /joint_states')
    assert ns(js[-1].header.stamp) == 0
    assert status[-1].commands_accepted == 0
    assert list(status[-1].commands_refused)[1:] == [0] * 5
    # and a good command still steps
    pub.publish(good(0))
    probe.wait_for(lambda: any(ns(m.header.stamp) == 2_000_000 for m in js),
                   20, 'the state at 2 ms', on_timeout=sim.describe)
    step = [m for m in js if ns(m.header.stamp) == 2_000_000][0]
    assert list(step.effort) == [0.0, 0.1, 0.1, 0.1, 0.1]
    probe.wait_for(lambda: status[-1].commands_accepted == 1, 20, 'the count')
    assert refused_length(status) == sent
    assert sim.stop() == 0, sim.describe()


def test_realtime_keeps_stepping_through_malformed_payloads(launch, probe):
    sim, js, status, pub = start(launch, probe, 'mode:=realtime')
    sent = send_counted(probe, pub, status, sim,
                        [raw for _, raw in nasty()] + random_payloads(100))
    assert sent == len(nasty()) + 100
    t = ns(js[-1].header.stamp)
    probe.wait_for(lambda: ns(js[-1].header.stamp) > t + 100_000_000, 20,
                   'sim time going on', on_timeout=sim.describe)
    assert sim.is_running() and sim.stop() == 0, sim.describe()


def test_plain_messages_survive_what_rclpy_cannot_deserialize(launch, probe):
    """serialized_io off: rclpy deserializes inside its take; what it
    reads is checked as every command is, what it cannot read never
    reaches the node, and the node runs on."""
    sim, js, status, pub = start(launch, probe, 'serialized_io:=false')
    for _, raw in nasty():
        pub.publish(raw)
    # a good command after them is taken and steps
    pub.publish(good(0))
    probe.wait_for(lambda: any(ns(m.header.stamp) == 2_000_000 for m in js),
                   30, 'the state at 2 ms', on_timeout=sim.describe)
    assert sim.is_running(), sim.describe()
    before = js.received
    probe.wait_for(lambda: js.received > before, 10, 'more /joint_states')
    assert sim.stop() == 0, sim.describe()


def test_lockstep_steps_through_interleaved_malformed_payloads(launch, probe):
    """Nine malformed payloads before each good command (ten in all: the
    simulator's queue holds ten, so none is shed): every good one steps,
    every bad one is counted."""
    sim, js, status, pub = start(launch, probe)
    bad = [raw for _, raw in nasty()][:9]
    for k in range(20):
        for raw in bad:
            pub.publish(raw)
        pub.publish(good(k * 2_000_000))
        probe.wait_for(lambda: ns(js[-1].header.stamp) == (k + 1) * 2_000_000,
                       20, f'the state at {2 * (k + 1)} ms',
                       on_timeout=sim.describe)
    probe.wait_for(lambda: refused_length(status) == 180, 20, '180 refusals',
                   on_timeout=lambda: f'{status[-1]}\n{sim.describe()}')
    assert status[-1].commands_accepted == 20
    assert sim.is_running() and sim.stop() == 0, sim.describe()
