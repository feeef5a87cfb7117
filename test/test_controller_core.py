"""The controller's state machine (controller_core.ControllerCore) without
DDS: every mode change, every refusal and every timeout, with the wall
time passed in."""

import math

import numpy as np
import pytest

from msg_samples import make_plan
from tspfl_controller.controller_core import (BALANCING, HOLDING, IDLE, SAFE,
                                              TRACKING, ControllerCore,
                                              CoreSettings, PlanRefused)
from tspfl_controller.supervision import ReplanSettings
from tspfl_core.model import Robot
from tspfl_core.tracked_plan import shifted_by_turns, whole_turns
from tspfl_core.tracking import TrackingGains
from tspfl_ros.messages import reference_from_msg

MS = 1_000_000
OFF = ReplanSettings(enabled=False)


@pytest.fixture(scope='module')
def robot():
    return Robot.from_pattern('PAAAA')


@pytest.fixture(scope='module')
def tracked(robot):
    return reference_from_msg(robot, make_plan(1))


@pytest.fixture(scope='module')
def balanced(robot):
    return reference_from_msg(robot, make_plan(2, balanced=True))


def core_for(robot, replan=OFF, gains=TrackingGains(), ready=True, **kw):
    return ControllerCore(robot, CoreSettings(**kw), gains, replan,
                          planner_ready=lambda: ready)


def start_q(tracked):
    return tracked.trajectory.q[0].copy(), tracked.trajectory.dq[0].copy()


def tracking_core(robot, tracked, **kw):
    """A core tracking ``tracked``, started at stamp 0 (answered)."""
    core = core_for(robot, **kw)
    q, dq = start_q(tracked)
    o = core.joint_state(0, q, dq, now=0.0)
    assert not o.commands                   # idle: no answer
    o = core.plan_received(core.prepare(tracked), 'test')
    assert core.mode == TRACKING and o.command[0] == 0
    core.adopted = o                        # what adopting it asked for
    return core


def test_modes_are_the_message_constants():
    from tspfl_msgs.msg import ControllerState as S
    assert (IDLE, TRACKING, HOLDING, SAFE, BALANCING) == (
        S.MODE_IDLE, S.MODE_TRACKING, S.MODE_HOLDING, S.MODE_SAFE_ZERO,
        S.MODE_BALANCING)


def test_idle_answers_nothing_and_reports(robot):
    core = core_for(robot)
    o = core.joint_state(0, np.zeros(5), np.zeros(5), now=0.0)
    assert not o.commands and o.states[0].mode == IDLE
    assert 'waiting for a plan' in o.states[0].status
    o = core.joint_state(0, np.zeros(5), np.zeros(5), now=0.1)
    assert not o.commands                   # a resend while idle: still none


def test_adoption_answers_the_waiting_state_then_holds_between_periods(
        robot, tracked):
    core = tracking_core(robot, tracked)
    q, dq = start_q(tracked)
    first = core.command.copy()
    assert np.any(first != 0) and np.all(first[robot.passive] == 0)
    # a resend of the answered state: the same answer, again
    o = core.joint_state(0, q, dq, now=0.01)
    assert o.command[0] == 0 and np.array_equal(o.command[1], first)
    # 1 ms later (half a control period): the held command, no law step
    o = core.joint_state(1 * MS, q + 0.1, dq, now=0.02)
    assert np.array_equal(o.command[1], first) and core.law_ns == 0
    # a full period later: the law again
    o = core.joint_state(2 * MS, q + 0.1, dq, now=0.03)
    assert core.law_ns == 2 * MS and not np.array_equal(o.command[1], first)


def test_non_finite_then_recovery(robot, tracked):
    core = tracking_core(robot, tracked, state_period=0.0)
    q, dq = start_q(tracked)
    bad = q.copy()
    bad[0] = math.nan
    o = core.joint_state(2 * MS, bad, dq, now=0.0)
    assert core.mode == SAFE and not o.command[1].any()
    assert 'non-finite joint state' in o.states[-1].status
    assert [lvl for lvl, _ in o.logs] == ['warning']
    o = core.joint_state(4 * MS, bad, dq, now=0.0)    # said once
    assert not o.logs and not o.command[1].any()
    o = core.joint_state(6 * MS, q, dq, now=0.0)
    assert core.mode == TRACKING and o.command[1].any()
    assert any('recovered from "non-finite joint state"' in t
               for _, t in o.logs)


def test_malformed_state_goes_safe(robot, tracked):
    core = tracking_core(robot, tracked)
    o = core.malformed_state(2 * MS, 'joint_states lacks joint(s)', now=0.0)
    assert core.mode == SAFE and not o.command[1].any()
    assert 'malformed joint state' in o.states[-1].status


def test_stale_joint_states_time_out(robot, tracked):
    core = tracking_core(robot, tracked, joint_state_timeout=0.5)
    assert not core.watchdog(now=0.4).commands          # not yet
    o = core.watchdog(now=0.6)
    assert core.mode == SAFE and core.stale and not o.command[1].any()
    assert 'stale joint states' in o.states[-1].status
    q, dq = start_q(tracked)
    o = core.joint_state(2 * MS, q, dq, now=0.7)
    assert core.mode == TRACKING and not core.stale and o.command[1].any()


def test_rank_loss_has_a_grace_period(robot, tracked):
    # every state counts as rank loss with this threshold
    core = tracking_core(robot, tracked, rank_grace=0.01,
                         gains=TrackingGains(rank_threshold=1e12))
    q, dq = start_q(tracked)
    stamp = 0
    while stamp < 10 * MS:
        stamp += 2 * MS
        core.joint_state(stamp, q, dq, now=0.0)
        assert core.mode == TRACKING, stamp
    for _ in range(3):
        stamp += 2 * MS
        o = core.joint_state(stamp, q, dq, now=0.0)
    assert core.mode == SAFE and not o.command[1].any()
    assert 'rank-degenerate Jbar' in core.status


def test_the_end_of_a_plan_holds_it(robot, tracked):
    core = tracking_core(robot, tracked)
    q = tracked.trajectory.q[-1]
    o = core.joint_state(1100 * MS, q, np.zeros(5), now=0.0)
    assert core.mode == HOLDING and o.states[-1].mode == HOLDING
    assert 'holding the last target' in core.status


def test_a_plan_with_a_hold_balances_then_leaving_the_region_is_safe(
        robot, balanced):
    """Outside the region for the dwell (10 control periods of 2 ms) the
    chain has left it: zero torque, latched."""
    core = tracking_core(robot, balanced)
    hold = balanced.hold.position
    core.joint_state(1100 * MS, hold.copy(), np.zeros(5), now=0.0)
    assert core.mode == BALANCING
    for k in range(10):
        o = core.joint_state((1102 + 2 * k) * MS, hold + 1.0, np.zeros(5),
                             now=0.0)
        assert core.mode == BALANCING and o.command[1].any()
    o = core.joint_state(1122 * MS, hold + 1.0, np.zeros(5), now=0.0)
    assert core.mode == SAFE and 'left the hold region' in core.status
    assert not o.command[1].any()
    # latched: back inside the region is still zero torque
    core.joint_state(1124 * MS, hold.copy(), np.zeros(5), now=0.0)
    assert core.mode == SAFE


def test_one_noisy_sample_outside_the_hold_region_does_not_latch(
        robot, balanced):
    """A single state (or a few, shorter than hold_dwell) outside the
    region, then inside again: still balancing, torque on throughout."""
    core = tracking_core(robot, balanced, hold_dwell=0.01)
    hold = balanced.hold.position
    stamp = 1100
    for outside in (False, True, False, True, True, True, True, False,
                    False):
        dq = np.full(5, 0.5 if outside else 0.0)
        o = core.joint_state(stamp * MS, hold.copy(), dq, now=0.0)
        stamp += 2
        assert core.mode == BALANCING
        assert o.command[1].any() == outside    # (at rest upright: zero)
    # with no dwell the first sample outside leaves
    core = tracking_core(robot, balanced, hold_dwell=0.0)
    core.joint_state(1100 * MS, hold.copy(), np.zeros(5), now=0.0)
    core.joint_state(1102 * MS, hold.copy(), np.full(5, 0.5), now=0.0)
    assert core.mode == SAFE


def test_the_hold_law_stays_on_while_re_planning_after_leaving(
        robot, balanced):
    """Leaving the region with re-planning on: a re-plan is asked for and
    the hold law keeps its torque until the answer (not zero torque)."""
    core = tracking_core(robot, balanced, hold_dwell=0.0,
                         replan=ReplanSettings())
    hold = balanced.hold.position
    core.joint_state(1100 * MS, hold.copy(), np.zeros(5), now=0.0)
    o = core.joint_state(1102 * MS, hold + 0.5, np.zeros(5), now=0.0)
    assert o.replan is not None and core.pending is not None
    assert core.mode == BALANCING and o.command[1].any()
    assert 'holding while re-planning' in core.status
    o = core.joint_state(1104 * MS, hold + 0.5, np.zeros(5), now=0.0)
    assert o.replan is None and o.command[1].any()
    # the re-plan failed: zero torque (latched) until another plan
    core.replan_done(core.pending['token'], now=1.0, failure='no plan')
    o = core.joint_state(1106 * MS, hold + 0.5, np.zeros(5), now=1.0)
    assert core.mode == SAFE and not o.command[1].any()
    # without it, zero torque at once
    core = tracking_core(robot, balanced, hold_dwell=0.0,
                         replan=ReplanSettings(), hold_while_replanning=False)
    core.joint_state(1100 * MS, hold.copy(), np.zeros(5), now=0.0)
    o = core.joint_state(1102 * MS, hold + 0.5, np.zeros(5), now=0.0)
    assert o.replan is not None and core.mode == SAFE
    assert not o.command[1].any()


def test_the_estimator_filters_and_looks_ahead(robot, balanced):
    """With an EKF the law acts on the estimate (reported beside the
    measurement); bad estimator settings are refused by name."""
    from tspfl_core.estimation import EstimatorSettings
    est = EstimatorSettings(kind='ekf', velocity_noise=0.1,
                            position_noise=0.001, actuation_delay=0.004)
    core = tracking_core(robot, balanced, estimator=est)
    assert core.lead == pytest.approx(0.004)
    hold = balanced.hold.position
    rng = np.random.default_rng(0)
    estimates, reports = [], []
    for k in range(100):
        dq = rng.normal(0.0, 0.1, 5)
        o = core.joint_state((1100 + 2 * k) * MS, hold.copy(), dq, now=0.0)
        estimates.append(core.dq_est)
        reports += [(r, dq, core.dq_est) for r in o.states]
    assert core.mode == BALANCING
    report, dq, dq_est = reports[-1]
    assert np.array_equal(report.dq, dq)                # the measurement
    assert np.array_equal(report.dq_est, dq_est)        # and the estimate
    # the noise (0.1 rad/s) filtered out
    assert np.sqrt(np.mean(np.square(estimates[50:]))) < 0.05
    with pytest.raises(ValueError, match='estimator.kind'):
        core_for(robot, estimator=EstimatorSettings(kind='kalman'))
    with pytest.raises(ValueError, match='estimator.actuation_delay'):
        core_for(robot, estimator=EstimatorSettings(actuation_delay=0.003))
    with pytest.raises(ValueError, match='hold_region'):
        core_for(robot, hold_region='ball')
    with pytest.raises(ValueError, match='hold_dwell'):
        core_for(robot, hold_dwell=-1.0)


def test_gains_that_do_not_fit_the_plan_are_refused(robot, tracked):
    core = core_for(robot, gains=TrackingGains(kp=(1.0, 2.0, 3.0)))
    with pytest.raises(PlanRefused, match='gains.kp: 3 values, need 1 or 2'):
        core.prepare(tracked)
    core.joint_state(0, np.zeros(5), np.zeros(5), now=0.0)
    o = core.refuse('received on /plan', 'gains.kp: 3 values')
    assert core.mode == IDLE and o.states[-1].status.startswith(
        'refused a plan (received on /plan): gains.kp')
    assert o.logs[0][0] == 'error'


def test_start_and_stop(robot, tracked):
    core = core_for(robot, auto_start=False)
    ok, why, o = core.start()
    assert not ok and why == 'no plan received yet'
    q, dq = start_q(tracked)
    core.joint_state(0, q, dq, now=0.0)
    o = core.plan_received(core.prepare(tracked), 'test')
    assert core.mode == IDLE and not o.commands         # waits for ~/start
    ok, why, o = core.start()
    assert ok and core.mode == TRACKING and o.command[0] == 0
    o = core.stop()
    assert core.mode == IDLE and not o.command[1].any()
    assert not core.joint_state(2 * MS, q, dq, now=0.0).commands


#: re-plan at once: any tracking error is over the threshold
EAGER = ReplanSettings(error_threshold=(1e-9,), error_duration=0.0,
                       min_interval=0.0)


def test_replan_request_answer_failure_and_timeout(robot, tracked):
    core = tracking_core(robot, tracked, replan=EAGER, replan_timeout=5.0,
                         joint_state_timeout=100.0)
    q, dq = start_q(tracked)
    # the plan's own first step already misses the threshold
    r = core.adopted.replan
    assert r is not None and 'tracking error' in r.reason
    assert np.array_equal(r.q, q) and r.seed == tracked.seed + 1000
    core.replan_sent(r.token, now=1.0)
    # a second one is not requested while the first is pending
    assert core.joint_state(4 * MS, q + 0.2, dq, now=1.0).replan is None
    # the answer: adopted from the latest state
    again = core.prepare(tracked)
    o = core.replan_done(r.token, now=3.0, active=again)
    assert core.replans == 1 and core.plan is again
    assert again.start_ns == 4 * MS and core.pending is None
    # an answer to nothing pending is ignored
    assert not core.replan_done(r.token, now=3.0, failure='x').logs
    # a failed one keeps the plan
    o = core.joint_state(6 * MS, q + 0.2, dq, now=3.0)
    core.replan_sent(o.replan.token, now=3.0)
    o = core.replan_done(o.replan.token, now=4.0, failure='no plan found')
    assert core.plan is again and 're-plan failed' in o.logs[0][1]
    # one that never answers times out
    o = core.joint_state(8 * MS, q + 0.2, dq, now=4.0)
    core.replan_sent(o.replan.token, now=4.0)
    assert not core.watchdog(now=8.0).logs
    o = core.watchdog(now=9.5)
    assert core.pending is None and 'no answer in time' in o.logs[0][1]


def test_a_replan_with_a_latency_starts_where_the_model_says_and_then(
        robot, tracked):
    """With replan.latency the request carries the state the model
    predicts that long after it (the current law commanding: the same as
    predict()), and the answer is tracked from that time: an early answer
    waits with the current plan, then starts at its own t = 0."""
    core = tracking_core(robot, tracked, replan=EAGER, replan_latency=0.01,
                         joint_state_timeout=100.0)
    q, dq = start_q(tracked)
    r = core.adopted.replan
    assert r is not None
    qp, dqp = core.predict(0, q, dq, 0.01)
    np.testing.assert_allclose(r.q + r.turns, qp, atol=1e-12)
    np.testing.assert_allclose(r.dq, dqp, atol=1e-12)
    assert not np.allclose(qp, q)           # the model moved on
    assert core.pending['start_ns'] == 10 * MS
    core.replan_sent(r.token, now=1.0)
    core.joint_state(2 * MS, q, dq, now=1.0)
    old = core.plan
    again = core.prepare(tracked)
    core.replan_done(r.token, now=1.1, active=again)
    # early (at 2 ms of 10): the old plan still runs, the new one waits
    assert core.plan is old and core.queued is not None
    core.joint_state(8 * MS, q, dq, now=1.1)
    assert core.plan is old
    o = core.joint_state(10 * MS, q, dq, now=1.2)
    assert core.plan is again and again.start_ns == 10 * MS
    assert o.commands and o.commands[-1][0] == 10 * MS
    # late: started at its own time, already under way
    core2 = tracking_core(robot, tracked, replan=EAGER, replan_latency=0.01,
                          joint_state_timeout=100.0)
    r2 = core2.adopted.replan
    core2.replan_sent(r2.token, now=1.0)
    core2.joint_state(14 * MS, q, dq, now=1.0)
    late = core2.prepare(tracked)
    core2.replan_done(r2.token, now=1.5, active=late)
    assert core2.plan is late and late.start_ns == 10 * MS
    with pytest.raises(ValueError, match='replan.latency'):
        CoreSettings(replan_latency=-1.0).validate()


def test_a_wound_state_replans_unwound_and_tracks_the_plan_moved_back(
        robot, tracked, balanced):
    """A re-plan from joints wound by whole turns asks from the state less
    its turns (the planner refuses starts beyond 100 rad); the plan that
    answers, made from that start, is tracked moved back by the turns: the
    same commands as the plan from the unwound state, for both kinds of
    feedback."""
    replan = ReplanSettings(error_threshold=(1e-9,), error_duration=0.0,
                            min_interval=0.0)
    k = np.array([0, 3, -2, 17, 1])             # whole turns per joint
    for plan in (tracked, balanced):
        q, dq = start_q(plan)
        wound = q + 2 * np.pi * k
        core = core_for(robot, replan=replan)
        core.joint_state(0, wound, dq, now=0.0)
        # adopting a plan from the wound start: the first step re-plans
        o = core.plan_received(core.prepare(shifted_by_turns(
            plan, 2 * np.pi * k)), 'test')
        r = o.replan
        assert r is not None and np.all(np.abs(r.q) <= np.pi + 1e-9)
        np.testing.assert_allclose(r.q + r.turns, wound, atol=1e-12)
        np.testing.assert_allclose(r.turns, 2 * np.pi * (
            k + np.round(q / (2 * np.pi))), atol=1e-12)
        # the answer starts where the request did
        answer = shifted_by_turns(plan, r.turns - 2 * np.pi * k)
        np.testing.assert_allclose(answer.trajectory.q[0], r.q, atol=1e-9)
        active = core.prepare_replan(r.token, answer)
        np.testing.assert_allclose(active.traj.q[0], wound, atol=1e-9)
        core.replan_done(r.token, now=1.0, active=active)
        got = core.joint_state(2 * MS, wound, dq, now=1.0).command[1]
        plain = core_for(robot)
        plain.joint_state(0, q, dq, now=0.0)
        plain.plan_received(plain.prepare(plan), 'test')
        want = plain.joint_state(2 * MS, q, dq, now=1.0).command[1]
        np.testing.assert_allclose(got, want, atol=1e-9)
        assert np.any(want != 0)


def test_shifting_by_no_turns_is_the_plan_itself(tracked, balanced):
    for plan in (tracked, balanced):
        assert shifted_by_turns(plan, np.zeros(5)) is plan
    moved = shifted_by_turns(balanced, np.full(5, 2 * np.pi))
    np.testing.assert_allclose(moved.hold.position - balanced.hold.position,
                               2 * np.pi)
    assert moved.trajectory.y is balanced.trajectory.y
    assert whole_turns([3.0, 3.3, -9.5]).tolist() == pytest.approx(
        [0.0, 2 * np.pi, -4 * np.pi])


def test_replan_without_a_planner_is_said_once(robot, tracked):
    replan = ReplanSettings(error_threshold=(1e-9,), error_duration=0.0,
                            min_interval=0.0)
    core = tracking_core(robot, tracked, replan=replan, ready=False)
    q, dq = start_q(tracked)
    o = core.adopted
    assert o.replan is None and any('not available' in t for _, t in o.logs)
    o = core.joint_state(2 * MS, q + 0.2, dq, now=0.0)
    assert o.replan is None and not o.logs


def test_hold_simulation_withholds_the_answer_until_the_plan(robot, tracked):
    replan = ReplanSettings(error_threshold=(1e-9,), error_duration=0.0,
                            min_interval=0.0)
    core = tracking_core(robot, tracked, replan=replan,
                         hold_simulation=True)
    q, dq = start_q(tracked)
    token = core.adopted.replan.token
    # the state the re-plan starts from was answered; the next one waits
    assert core.joint_state(2 * MS, q, dq, now=0.0).commands == []
    assert core.watchdog(now=100.0).commands == []      # not stale: held
    o = core.replan_done(token, now=1.0, active=core.prepare(tracked))
    assert o.command[0] == 2 * MS and core.plan.start_ns == 2 * MS


def test_a_restarted_simulator_at_the_plan_start_tracks_it_again(
        robot, tracked):
    core = tracking_core(robot, tracked)
    q, dq = start_q(tracked)
    for k in range(1, 50):
        core.joint_state(2 * k * MS, q, dq, now=0.0)
    o = core.joint_state(0, q, dq, now=1.0)       # time starts again
    assert core.mode == TRACKING and o.command[0] == 0
    assert core.plan.start_ns == 0 and core.restarts == 1
    assert 'started again' in o.logs[0][1]
    o = core.joint_state(2 * MS, q, dq, now=1.0)
    assert o.command[0] == 2 * MS


def test_a_restarted_simulator_elsewhere_idles_until_start(robot, tracked):
    core = tracking_core(robot, tracked)
    q, dq = start_q(tracked)
    core.joint_state(100 * MS, q, dq, now=0.0)
    o = core.joint_state(0, q + 1.0, dq, now=1.0)
    assert core.mode == IDLE and not o.commands
    assert 'call ~/start' in o.states[-1].status
    ok, why, o = core.start()
    assert ok and core.mode == TRACKING and o.command[0] == 0
    assert core.plan.start_ns == 0


def test_a_fault_is_zero_torque_until_the_next_good_step(robot, tracked):
    core = tracking_core(robot, tracked)
    o = core.fault('on_state_raw', RuntimeError('boom'))
    assert core.mode == SAFE and not o.command[1].any()
    assert 'internal error' in o.states[-1].status
    assert o.logs[0] == ('error', "on_state_raw failed: RuntimeError('boom')")
    q, dq = start_q(tracked)
    o = core.joint_state(2 * MS, q, dq, now=0.0)
    assert core.mode == TRACKING and o.command[1].any()


def test_a_fault_while_idle_stays_silent(robot):
    core = core_for(robot)
    o = core.fault('on_plan', ValueError('x'))
    assert core.mode == IDLE and not o.commands


def test_reconfigure_rebuilds_the_law_of_the_plan(robot, tracked):
    core = tracking_core(robot, tracked)
    q, dq = start_q(tracked)
    core.joint_state(2 * MS, q + 0.05, dq, now=0.0)
    before = core.command.copy()
    core.reconfigure(CoreSettings(), TrackingGains(kp=0.0, kd=0.0,
                                                   feedforward=False), OFF)
    core.joint_state(4 * MS, q + 0.05, dq, now=0.0)
    assert not np.allclose(core.command, before)
    with pytest.raises(PlanRefused):
        core.reconfigure(CoreSettings(), TrackingGains(kp=(1.0, 2.0, 3.0)),
                         OFF)


def test_start_after_only_refused_plans_says_why(robot):
    core = core_for(robot)
    core.refuse('received on /plan', 'hold_gain: 3 values')
    ok, why, o = core.start()
    assert not ok and 'hold_gain: 3 values' in why
