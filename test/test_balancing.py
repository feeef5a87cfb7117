"""The controller's BALANCING mode over DDS, with the simulator, as real
processes: a plan along the upright with joint-torque feedback gains and
the upright's hold gain, published by the test; the recorded /joint_states
show the Acrobot still upright 10 s after the plan's end, with the passive
effort 0 and every effort within the limits. A plan with a malformed hold
gain is refused by name and the controller keeps running, idle."""

import math

import numpy as np
import pytest

from conftest import REPO
from test_sim_node import node_argv, ns

pytestmark = pytest.mark.ros

CONFIG = REPO / 'config' / 'pa.yaml'
IDLE, TRACKING, BALANCING = 0, 1, 4
START = ('initial_position:=[3.151592653589793, -0.01]',
         'initial_velocity:=[0.0, 0.0]')


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def start_pair(launch, probe, box):
    """The lockstep simulator (the Acrobot, 0.01 rad off the upright) and
    the controller, once the probe has heard the simulator's first state
    (lockstep: it holds t = 0 until the controller answers)."""
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'mode:=lockstep', *START, config=CONFIG),
                         name='sim')
    probe.wait_for(lambda: box, 60, "the simulator's first state",
                   on_timeout=sim.describe)
    ctl = launch.command(node_argv('tspfl_controller', 'controller_node',
                                   'controller', 'replan.enabled:=false',
                                   config=CONFIG),
                         name='controller')
    return sim, ctl


def test_balancing_after_a_plan_that_ends_upright(launch, probe):
    from balance_plans import upright_plan_msg
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState, SwingUpPlan
    from tspfl_core.model import Robot
    robot = Robot.from_pattern('PA')
    states = probe.record('/joint_states', JointState, depth=20000)
    modes = probe.record('/controller_state', ControllerState, depth=5000)
    sim, ctl = start_pair(launch, probe, states)

    def logs():
        return sim.describe() + ctl.describe()
    duration = 1.0
    msg = upright_plan_msg(robot, duration, region=1.0)
    # the probe hears the controller before the plan goes out: in lockstep
    # the whole 1 s plan can run before a late subscription matches
    probe.wait_for(lambda: modes, 60, "the controller's first state",
                   on_timeout=logs)
    probe.publisher('/plan', SwingUpPlan, latched=True).publish(msg)
    probe.wait_for(lambda: any(m.mode == TRACKING for m in modes), 60,
                   'the controller tracking the plan', on_timeout=logs)
    start = min(ns(m.header.stamp) for m in modes if m.mode == TRACKING)
    end = start + int(duration * 1e9)
    until = end + 10_000_000_000
    probe.wait_for(lambda: states and ns(states[-1].header.stamp) >= until,
                   300, '10 s of sim time after the plan', on_timeout=logs)
    ctl.stop()
    sim.stop()
    upright = np.array([math.pi, 0.0])
    stamps = np.array([ns(m.header.stamp) for m in states])
    q = np.array([m.position for m in states])
    effort = np.array([m.effort for m in states])
    # (resends of a waiting state repeat its stamp)
    assert stamps[0] == 0 and np.all(np.diff(stamps) >= 0)
    # the recorded run: passive effort exactly 0, every effort within 2 N m
    assert np.all(effort[:, 0] == 0.0)
    assert np.all(np.abs(effort[:, 1]) <= 2.0)
    assert np.any(effort[:, 1] != 0.0)          # it did push
    # still within 0.02 rad of upright 10 s after the plan's end, and over
    # the whole last second
    last = stamps >= until - 1_000_000_000
    assert last.sum() >= 400, last.sum()
    assert np.abs(q[last] - upright).max() < 0.02
    assert np.abs(q[stamps >= until][0] - upright).max() < 0.02
    # and it got there from the 0.01 rad start
    assert np.abs(q[0] - upright).max() == pytest.approx(0.01, abs=1e-9)
    # /controller_state: BALANCING after the plan's end, said in the status
    after = [m for m in modes if ns(m.header.stamp) > end + 10_000_000]
    assert after and all(m.mode == BALANCING for m in after), \
        sorted({m.mode for m in after})
    assert 'balancing' in after[-1].status
    assert list(after[-1].task_coordinate_names) == ['theta_com', 'r_com']
    assert abs(abs(after[-1].y[0]) - math.pi) < 0.02
    assert math.isinf(after[-1].rank_margin)
    # (idle before the plan came: the waiting state at t = 0, resent)
    first = next(i for i, m in enumerate(modes) if m.mode == TRACKING)
    assert all(m.mode == TRACKING for m in modes[first:]
               if ns(m.header.stamp) < end)


def test_a_plan_with_a_malformed_hold_gain_is_refused(launch, probe):
    from balance_plans import upright_plan_msg
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from tspfl_msgs.msg import ControllerState, SwingUpPlan
    from tspfl_core.model import Robot
    robot = Robot.from_pattern('PA')
    states = probe.record('/joint_states', JointState, keep=100)
    modes = probe.record('/controller_state', ControllerState, keep=100)
    sim, ctl = start_pair(launch, probe, states)

    def logs():
        return sim.describe() + ctl.describe()
    msg = upright_plan_msg(robot, 0.5)
    msg.hold_gain = list(msg.hold_gain)[:3]          # 3 values, not 1 x 4
    probe.publisher('/plan', SwingUpPlan, latched=True).publish(msg)
    # idle (the simulator resends its waiting state), saying why
    probe.wait_for(lambda: modes and 'hold_gain' in modes[-1].status, 60,
                   'the refusal in /controller_state', on_timeout=logs)
    assert modes[-1].mode == IDLE
    assert 'refused a plan' in modes[-1].status
    answer = probe.call(Trigger, '/controller/start', Trigger.Request())
    assert not answer.success and 'hold_gain' in answer.message, \
        answer.message
    probe.spin(1.0)
    assert ctl.is_running() and sim.is_running()
    assert modes[-1].mode == IDLE
    # the sim stood still: nothing answered its first state
    assert all(ns(m.header.stamp) == 0 for m in states)


@pytest.mark.parametrize('replan', [False, True])
def test_leaving_the_hold_region_goes_to_zero_torque(launch, probe, replan):
    """Started 0.3 rad off the upright the short plan cannot bring the
    Acrobot into a 0.2 rad region: at the plan's end the controller says
    it left the hold's region and commands zero torque. With re-planning
    on it also asks for a plan (no planner runs here: it says so)."""
    from balance_plans import upright_plan_msg
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import ControllerState, SwingUpPlan
    from tspfl_core.model import Robot
    robot = Robot.from_pattern('PA')
    states = probe.record('/joint_states', JointState, keep=200)
    modes = probe.record('/controller_state', ControllerState, depth=5000)
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'mode:=lockstep',
                                   'initial_position:=[3.441592653589793, 0.0]',
                                   config=CONFIG), name='sim')
    probe.wait_for(lambda: states, 60, "the simulator's first state",
                   on_timeout=sim.describe)
    ctl = launch.command(node_argv('tspfl_controller', 'controller_node',
                                   'controller',
                                   f'replan.enabled:={str(replan).lower()}',
                                   config=CONFIG), name='controller')

    def logs():
        return sim.describe() + ctl.describe()
    msg = upright_plan_msg(robot, 0.2, region=0.2)
    probe.publisher('/plan', SwingUpPlan, latched=True).publish(msg)
    SAFE = 3
    probe.wait_for(lambda: any(m.mode == SAFE for m in modes), 120,
                   'zero torque after leaving the hold region',
                   on_timeout=logs)
    safe = next(m for m in modes if m.mode == SAFE)
    assert 'left the hold region' in safe.status, safe.status
    assert ns(safe.header.stamp) >= 200_000_000
    assert not any(safe.effort)
    n = states.received
    # 0.1 s of sim time on (in lockstep a state is resent until answered,
    # so arrivals alone do not say the simulator moved)
    end = ns(safe.header.stamp) + 100_000_000
    probe.wait_for(lambda: any(ns(m.header.stamp) > end
                               for m in states.since(n)), 60,
                   'the simulator running on')
    # judged on the stamps, not on arrival: on a loaded machine states
    # published before the switch can still be queued when it is seen
    # (the effort a state carries is what the period ending there applied)
    after = [m for m in states.since(n)
             if ns(m.header.stamp) > ns(safe.header.stamp) + 4_000_000]
    assert after and all(not any(m.effort) for m in after)
    assert all(m.mode == SAFE for m in modes
               if ns(m.header.stamp) > ns(safe.header.stamp))
    out = ctl.output()
    assert out.count('zero torque: left the hold region') == 1, out
    asked = 'would re-plan (left the hold region' in out
    assert asked == replan, out
