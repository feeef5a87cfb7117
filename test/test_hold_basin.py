"""The hold's basin test (balance.HoldBasin) agrees with simulating the
clipped hold law (balance.HoldLaw) on the chain's physics, and PlanLaws
judges leaving the upright by it. No rclpy."""

import math

import numpy as np
import pytest

from tspfl_core.balance import HoldBasin, HoldLaw, PlanLaws, upright_hold_gain
from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.model import Robot

PERIOD, STEP = 0.002, 0.001


def upright(robot):
    q = np.zeros(robot.n)
    q[0] = math.pi
    return q


def brought_back(robot, K, q, dq, seconds=3.0):
    """The clipped hold law, simulated: within 1e-3 of upright at rest?"""
    law = HoldLaw(robot, upright(robot), K, region=100.0)
    p = chain_params(robot)
    for _ in range(int(seconds / PERIOD)):
        out, _, _ = law(q, dq)
        q, dq = rk4_steps(p, q, dq, out.tau, STEP, 2)
        if not np.all(np.isfinite(q)):
            return False
    return bool(np.max(np.abs(q - upright(robot))) < 1e-3
                and np.max(np.abs(dq)) < 1e-3)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA'])
def test_the_basin_test_agrees_with_simulating_the_hold_law(pattern):
    robot = Robot.from_pattern(pattern)
    K, _ = upright_hold_gain(robot, upright(robot), PERIOD, STEP)
    basin = HoldBasin(robot, upright(robot), K, PERIOD, STEP, horizon=1.5)
    assert basin.contains(upright(robot), np.zeros(robot.n))
    rng = np.random.default_rng(5)
    verdicts = []
    for scale in np.geomspace(1e-4, 0.3, 24):
        dq = np.zeros(robot.n)
        q = upright(robot) + scale * rng.normal(size=robot.n)
        inside = basin.contains(q, dq)
        verdicts.append(inside)
        assert inside == brought_back(robot, K, q, dq), (scale, inside)
    # both kinds of state were seen
    assert any(verdicts) and not all(verdicts)


def test_plan_laws_keep_balancing_outside_the_box_inside_the_basin():
    """A state beyond the plan's box region that the hold law brings back
    is still balancing with a basin; with the box alone it has left."""
    from balance_plans import upright_plan_msg
    from tspfl_core import balance
    from tspfl_ros.messages import reference_from_msg
    robot = Robot.from_pattern('PA')
    tracked = reference_from_msg(robot, upright_plan_msg(robot, 0.5,
                                                         region=0.05))
    hold = tracked.hold
    basin = HoldBasin(robot, hold.position, hold.gain, hold.period, STEP)
    q = hold.position + np.array([0.0, 0.08])       # elbow bent 0.08 rad
    dq = np.zeros(2)
    assert basin.contains(q, dq)
    boxed = PlanLaws(robot, tracked)
    assert boxed.step(0.6, q, dq).phase == balance.LEFT_REGION
    judged = PlanLaws(robot, tracked, basin=basin)
    for t in (0.6, 0.602, 0.604):
        assert judged.step(t, q, dq).phase == balance.BALANCING
    far = hold.position + np.array([1.0, 0.0])
    assert not basin.contains(far, dq)
    assert judged.step(0.62, far, dq).phase == balance.LEFT_REGION


def test_a_gain_that_does_not_stabilize_is_refused():
    robot = Robot.from_pattern('PA')
    with pytest.raises(ValueError, match='does not stabilize'):
        HoldBasin(robot, upright(robot), np.zeros((1, 4)), PERIOD, STEP)
