"""The simulator node's rules without DDS (tspfl_sim.sim_core.SimCore):
which command advances the plant in lockstep, stale and future stamps,
refusals and clips, the lockstep resend and wait report, the realtime
pacing, catch-up limit and command timeout, the /clock and /markers
schedule, the /sim/status arithmetic, faults, run-time parameters,
reset, the imperfect world's configuration and push requests. Wall time is an argument here: every transition is driven by the
test."""

import math

import numpy as np
import pytest

from tspfl_core.model import Robot
from tspfl_core.perturbation import (ActuatorSettings, Perturbations,
                                     RandomPushes, SensorSettings)
from tspfl_core.simulator import REFUSAL_KINDS, CommandError, Simulator
from tspfl_sim.sim_core import (MAX_CATCH_UP, STATUS_PUSH_PERIOD,
                                WAIT_REPORT_AFTER, PlantConfig, SimConfig,
                                SimCore)

ACT = ['joint2', 'joint4', 'joint5']
P = 2_000_000                   # publish period, ns


@pytest.fixture(scope='module')
def robot():
    return Robot.from_pattern('PAPAA', torque_limit=[1.0, 2.0, 3.0])


def core_of(robot, now=100.0, **config):
    return SimCore(robot, SimConfig(**config), now)


def refusals(core):
    return dict(zip(REFUSAL_KINDS, core.refused))


# -- lockstep ---------------------------------------------------------------

def test_lockstep_command_for_the_waiting_state_advances_one_period(robot):
    core = core_of(robot)
    d = core.on_command(ACT, [0.5, -1.0, 2.5], 0, 100.0)
    assert (d.outcome, d.stepped, d.diverged) == ('accepted', True, '')
    assert core.sim.time_ns == P and core.sim.steps == 2
    assert core.sim.tau.tolist() == [0.0, 0.5, 0.0, -1.0, 2.5]
    # the same as the plant stepped by hand
    ref = Simulator(robot, 0.001)
    ref.advance(np.array([0.0, 0.5, 0.0, -1.0, 2.5]), 2)
    assert core.sim.q.tobytes() == ref.q.tobytes()
    assert core.sim.dq.tobytes() == ref.dq.tobytes()
    assert core.accepted == 1


def test_lockstep_stale_and_future_stamps(robot):
    core = core_of(robot)
    core.on_command(ACT, [0.1] * 3, 0, 100.0)
    q = core.sim.q.copy()
    stale = core.on_command(ACT, [0.2] * 3, 0, 100.0)
    assert (stale.outcome, stale.stepped) == ('stale', False)
    assert core.stale == 1 and core.accepted == 1
    future = core.on_command(ACT, [0.2] * 3, 2 * P, 100.0)
    assert future.outcome == 'refused' and future.error.kind == 'stamp'
    assert refusals(core)['stamp'] == 1
    assert core.last_refusal.startswith('stamp: stamped 0.004000 s')
    assert core.sim.time_ns == P and core.sim.q.tobytes() == q.tobytes()
    # the waiting state's own stamp advances it
    assert core.on_command(ACT, [0.2] * 3, P, 100.0).stepped
    assert core.sim.time_ns == 2 * P


@pytest.mark.parametrize('names, efforts, kind', [
    (ACT, [1.0, 1.0], 'length'),
    (ACT + ['elbow'], [1.0, 1.0, 1.0, 0.0], 'unknown_name'),
    (['joint2', 'joint2', 'joint5'], [1.0] * 3, 'duplicate_name'),
    (ACT, [1.0, math.nan, 1.0], 'non_finite'),
    (['joint1'] + ACT, [0.5, 1.0, 1.0, 1.0], 'passive_joint'),
])
def test_refused_commands_change_nothing_but_the_count(robot, names, efforts,
                                                       kind):
    core = core_of(robot)
    core.on_command(ACT, [0.5, 0.5, 0.5], 0, 100.0)
    before = (core.sim.time_ns, core.sim.q.tobytes(), core.sim.tau.tobytes())
    d = core.on_command(names, efforts, P, 100.0)
    assert d.outcome == 'refused' and d.error.kind == kind and not d.stepped
    assert refusals(core) == {k: int(k == kind) for k in REFUSAL_KINDS}
    assert core.last_refusal.startswith(kind + ': ')
    assert (core.sim.time_ns, core.sim.q.tobytes(),
            core.sim.tau.tobytes()) == before
    assert core.last_command.tau.tolist() == [0.0, 0.5, 0.0, 0.5, 0.5]
    assert core.accepted == 1


def test_refuse_counts_what_is_no_command_at_all(robot):
    core = core_of(robot)
    d = core.refuse(CommandError('length', 'not a sensor_msgs/JointState: '
                                 '3 bytes'), 100.0)
    assert d.outcome == 'refused' and refusals(core)['length'] == 1
    assert core.last_refusal == 'length: not a sensor_msgs/JointState: 3 bytes'


def test_clips_are_counted_and_status_pushes_are_rate_limited(robot):
    core = core_of(robot, now=0.0)
    d = core.on_command(ACT, [5.0, -5.0, 1.0], 0, 0.0)
    assert d.outcome == 'accepted' and d.stepped and d.push_status
    assert core.clipped_count == 1
    assert core.sim.tau.tolist() == [0.0, 1.0, 0.0, -2.0, 1.0]
    core.status(0.0)                         # the push went out at 0
    t = STATUS_PUSH_PERIOD / 2
    assert not core.on_command(ACT, [5.0, 0, 0], P, t).push_status
    assert not core.on_command(ACT, [1.0, 1.0], 2 * P, t).push_status
    t = STATUS_PUSH_PERIOD
    assert core.on_command(ACT, [1.0, 1.0], 2 * P, t).push_status
    assert core.clipped_count == 2 and refusals(core)['length'] == 2


def test_lockstep_watchdog_resends_and_reports_the_wait_once(robot):
    core = core_of(robot, resend_period=0.2)
    core.publication(100.0)                  # the t = 0 state went out
    core.stepped(100.0)
    assert core.on_watchdog(100.1).resend is False
    w = core.on_watchdog(100.2)
    assert w.resend and not w.report_wait
    core.publication(100.2)                  # resent: the clock restarts
    assert not core.on_watchdog(100.3).resend
    t = 100.0 + WAIT_REPORT_AFTER + 0.01
    w = core.on_watchdog(t)
    assert w.resend and w.report_wait
    core.publication(t)
    later = core.on_watchdog(t + 0.5)
    assert later.resend and not later.report_wait      # said once
    d = core.on_command(ACT, [0.1] * 3, 0, t + 0.6)
    assert d.stepped and d.resumed
    core.publication(t + 0.6)
    core.stepped(t + 0.6)
    assert not core.on_command(ACT, [0.1] * 3, P, t + 0.7).resumed
    assert core.config.resend_period == 0.2
    assert core.watchdog_period == 0.05


# -- realtime ---------------------------------------------------------------

def test_realtime_follows_the_wall_clock(robot):
    core = core_of(robot, mode='realtime', now=10.0)
    assert core.on_tick(10.0).periods == 0
    assert core.on_tick(10.0019).periods == 0
    assert core.on_tick(10.002).periods == 1 and core.sim.time_ns == P
    assert core.on_tick(10.0075).periods == 2 and core.sim.time_ns == 3 * P
    # no command yet: zero torque, and no timeout to report
    assert core.sim.tau.tolist() == [0.0] * 5
    assert core.tick_period == pytest.approx(0.002)


def test_realtime_behind_by_more_than_the_catch_up_slows_sim_time(robot):
    core = core_of(robot, mode='realtime', now=0.0)
    t = core.on_tick(MAX_CATCH_UP * 0.002)
    assert (t.periods, t.behind) == (MAX_CATCH_UP, 0.0)
    t = core.on_tick(1.0)                    # 1 s late (a suspended node)
    assert t.periods == 1 and t.behind == pytest.approx(1.0 - MAX_CATCH_UP
                                                       * 0.002, abs=1e-9)
    assert core.sim.time_ns == (MAX_CATCH_UP + 1) * P
    # paced from the present on (the period just integrated counts as the
    # first one after it)
    assert core.on_tick(1.0 + 0.0021).periods == 0
    assert core.on_tick(1.0 + 0.0041).periods == 1


def test_realtime_holds_the_command_then_zero_torque_after_the_timeout(robot):
    core = core_of(robot, mode='realtime', now=0.0, command_timeout=0.01)
    d = core.on_command(ACT, [0.5, 0.5, 0.5], 123, 0.0)    # any stamp
    assert d.outcome == 'accepted' and not d.stepped and not d.resumed
    assert core.sim.time_ns == 0
    held = [0.0, 0.5, 0.0, 0.5, 0.5]
    # the periods that start at most 10 ms of sim time after it: held
    for k in range(1, 7):
        t = core.on_tick(k * 0.002 + 1e-6)
        assert t.periods == 1 and not t.timed_out
        assert core.sim.tau.tolist() == held
    t = core.on_tick(7 * 0.002 + 1e-6)
    assert t.timed_out and core.sim.tau.tolist() == [0.0] * 5
    assert not core.on_tick(8 * 0.002 + 1e-6).timed_out   # said once
    # /sim/status: the command was 14 ms old when the 8th period began, and
    # two periods went with zero torque
    s = core.status(0.017)
    assert s.command_age_max == pytest.approx(0.014) and s.command_timeouts == 2
    assert core.on_command(ACT, [0.1] * 3, 0, 0.017).resumed
    core.on_tick(9 * 0.002 + 1e-6)
    assert core.sim.tau.tolist() == [0.0, 0.1, 0.0, 0.1, 0.1]
    # the age is the largest since the previous status; timeouts add up
    s = core.status(0.019)
    assert s.command_age_max == 0.0 and s.command_timeouts == 2


def test_a_real_time_factor_change_paces_from_then_on(robot):
    core = core_of(robot, mode='realtime', now=0.0)
    core.on_tick(0.01)
    assert core.sim.time_ns == 5 * P
    assert core.set_parameter('realtime.real_time_factor', 2.0, 0.01) is None
    assert core.tick_period == pytest.approx(0.001)
    assert core.on_tick(0.01 + 0.004).periods == 4
    assert core.sim.time_ns == 9 * P


def test_a_fault_drops_the_held_command(robot):
    core = core_of(robot, mode='realtime', now=0.0)
    core.on_command(ACT, [0.5, 0.5, 0.5], 0, 0.0)
    core.on_tick(0.002)
    assert core.sim.tau.tolist() == [0.0, 0.5, 0.0, 0.5, 0.5]
    core.fault()
    assert core.faults == 1 and core.last_command is None
    core.on_tick(0.004)
    assert core.sim.tau.tolist() == [0.0] * 5


# -- publication schedule and status -----------------------------------------

def test_clock_and_markers_go_out_on_their_own_periods(robot):
    core = core_of(robot, clock_period=0.006, marker_period=0.004)
    sent = []
    for k in range(7):
        p = core.publication(100.0)
        sent.append((p.time_ns // P, p.clock, p.markers))
        core.on_command(ACT, [0.0] * 3, core.sim.time_ns, 100.0)
    assert [k for k, c, _ in sent if c] == [0, 3, 6]
    assert [k for k, _, m in sent if m] == [0, 2, 4, 6]
    # 0: no markers, /clock with every state
    core.set_parameter('marker_period', 0.0, 100.0)
    core.set_parameter('clock_period', 0.0, 100.0)
    out = [core.publication(100.0) for _ in range(3)]
    assert [(p.clock, p.markers) for p in out] == [(True, False)] * 3


def test_status_figures(robot):
    core = core_of(robot, now=100.0)
    s = core.status(100.0)
    assert s.waiting_for_command and s.waiting_time == 0.0
    assert s.real_time_factor == 0.0 and s.step_compute_time == 0.0
    for k in range(10):
        core.on_command(ACT, [0.5, 0.0, 0.0], k * P, 100.0)
        core.timed(1e-5, 3e-5)
    core.stepped(100.1)
    s = core.status(100.5)
    assert s.time_ns == 10 * P and s.steps == 20
    assert s.real_time_factor == pytest.approx(0.02 / 0.5)
    assert s.step_compute_time == pytest.approx(1e-5)
    assert s.cycle_compute_time == pytest.approx(3e-5)
    assert s.waiting_time == pytest.approx(0.4)
    assert s.commands_accepted == 10 and s.commands_refused == [0] * 6
    assert s.effort_requested == [0.0, 0.5, 0.0, 0.0, 0.0]
    assert s.effort == s.effort_requested and s.clipped == [False] * 5
    assert s.publish_period == pytest.approx(0.002)
    assert s.command_age_max == 0.0 and s.command_timeouts == 0  # lockstep
    # since the previous status only
    assert core.status(101.5).real_time_factor == 0.0
    assert core.status(101.5).step_compute_time == 0.0


def test_realtime_status_never_waits(robot):
    s = core_of(robot, mode='realtime').status(200.0)
    assert not s.waiting_for_command and not s.lockstep


# -- divergence and reset ------------------------------------------------------

def test_divergence_holds_the_last_finite_state_until_a_reset(robot):
    core = core_of(robot)
    core.sim.dq = np.full(5, 1e200)
    d = core.on_command(ACT, [0.1] * 3, 0, 100.0)
    assert d.diverged and 'diverged' in d.diverged and not d.stepped
    assert core.sim.time_ns == 0 and core.diverged
    assert not core.status(100.0).waiting_for_command
    again = core.on_command(ACT, [0.1] * 3, 0, 100.0)
    assert not again.stepped and not again.diverged   # reported once
    core.reset([], [], 100.0)
    assert not core.diverged and core.sim.time_ns == P and core.resets == 1
    assert core.sim.q.tolist() == [0.0] * 5 and core.sim.dq.tolist() == [0.0] * 5
    assert core.on_command(ACT, [0.1] * 3, P, 100.0).stepped


def test_reset_refuses_a_wrong_state_and_changes_nothing(robot):
    core = core_of(robot, initial_position=[0.1, 0, 0, 0, 0])
    assert core.sim.q.tolist() == [0.1, 0, 0, 0, 0]
    core.on_command(ACT, [0.1] * 3, 0, 100.0)
    before = (core.sim.time_ns, core.sim.q.tobytes(), core.resets)
    with pytest.raises(ValueError, match='PAPAA has 5 joints'):
        core.reset([0.1, 0.2], [], 100.0)
    assert (core.sim.time_ns, core.sim.q.tobytes(), core.resets) == before
    core.reset([0.3, 0, 0, 0, 0], [1.0, 0, 0, 0, 0], 100.0)
    assert core.sim.q.tolist() == [0.3, 0, 0, 0, 0]
    assert core.sim.dq.tolist() == [1.0, 0, 0, 0, 0]
    assert core.sim.time_ns == 2 * P and core.last_command is None


def test_initial_state_parameters_apply_at_the_next_empty_reset(robot):
    core = core_of(robot)
    assert core.set_parameter('initial_position', [0.2, 0, 0, 0, 0],
                              100.0) is None
    assert core.sim.q.tolist() == [0.0] * 5          # not before the reset
    why = core.set_parameter('initial_velocity', [1.0, 2.0], 100.0)
    assert why and 'give 5 values' in why
    core.reset([], [], 100.0)
    assert core.sim.q.tolist() == [0.2, 0, 0, 0, 0]
    assert core.sim.dq.tolist() == [0.0] * 5


def test_parameters_it_does_not_apply_and_bad_modes(robot):
    core = core_of(robot)
    assert core.set_parameter('mode', 'realtime', 100.0)
    assert core.lockstep
    with pytest.raises(ValueError, match='mode'):
        core_of(robot, mode='fast')
    with pytest.raises(ValueError, match='publish_period.*multiple'):
        core_of(robot, publish_period=0.0015)
    with pytest.raises(ValueError, match='initial state'):
        core_of(robot, initial_position=[0.1, 0.2])


# -- imperfect worlds ------------------------------------------------------------

def test_everything_off_is_the_plain_simulator(robot):
    core = core_of(robot)
    sim = core.sim
    assert core.plant is None and sim.sensor is None and sim.actuator is None
    assert not core.publish_true and core.perturbations == ''
    s = core.status(100.0)
    assert (s.perturbation_seed, s.perturbations, s.pushes_applied) == (0, '', 0)
    assert s.push_impulse == [0.0] * 5 and s.push_torque == [0.0] * 5
    # a plant given the model's own values is the model
    same = PlantConfig(mass=list(robot.spec.masses), length=[],
                       inertia=list(robot.spec.inertias),
                       viscous_friction=[0.0], motor_inertia=[0.0] * 5)
    assert core_of(robot, plant=same).plant is None


def test_an_imperfect_world_from_the_config(robot):
    pert = Perturbations(seed=12, sensor=SensorSettings(position_noise=0.01,
                                                        delay=0.004),
                         actuator=ActuatorSettings(response=0.5))
    core = core_of(robot, plant=PlantConfig(mass=[2.5],
                                            viscous_friction=[0.1]),
                   perturbations=pert)
    assert core.plant is not None and core.plant.links.spec.masses == (2.5,) * 5
    assert core.sim.sensor.lag == 2 and core.publish_true
    s = core.status(100.0)
    assert s.perturbation_seed == 12
    assert s.perturbations == ('plant: mass 2.5 kg, viscous friction 0.1 N m '
                               's/rad; sensor: position noise 0.01 rad, delay '
                               '0.004 s; actuator: response 0.5')
    # the measured state is not the true one
    for k in range(5):
        assert core.on_command(ACT, [0.5, 0.0, 0.0], k * P, 100.0).stepped
    assert not np.array_equal(core.sim.measured[0], core.sim.q)
    # random pushes alone also publish the true state
    r = RandomPushes(count=2, amplitude_min=0.1, amplitude_max=0.2)
    assert core_of(robot, perturbations=Perturbations(random_pushes=r)
                   ).publish_true


@pytest.mark.parametrize('config, words', [
    (dict(plant=PlantConfig(mass=[1.0, 2.0])), 'plant.mass'),
    (dict(plant=PlantConfig(coulomb_friction=[-0.1])), 'plant.coulomb_friction'),
    (dict(plant=PlantConfig(coulomb_velocity=0.0)), 'plant.coulomb_velocity'),
    (dict(perturbations=Perturbations(sensor=SensorSettings(delay=0.003))),
     'sensor.delay: 0.003 s is not a whole multiple of the publish period'),
    (dict(perturbations=Perturbations(actuator=ActuatorSettings(
        response=0.0))), 'actuator.response'),
    (dict(perturbations=Perturbations(random_pushes=RandomPushes(
        joints=(7,)))), 'pushes.random_joints'),
])
def test_bad_perturbations_are_refused_at_start_by_name(robot, config, words):
    with pytest.raises(ValueError, match=words):
        core_of(robot, **config)


def test_push_requests(robot):
    core = core_of(robot)
    for k in range(5):
        core.on_command(ACT, [0.0] * 3, k * P, 100.0)
    now = core.sim.time                          # 0.01 s
    for args, field in [(('wrist', 1.0, 0.1, 0.0, ''), 'joint'),
                        (('joint1', math.nan, 0.1, 0.0, ''), 'torque'),
                        (('joint1', 2000.0, 0.1, 0.0, ''), 'torque'),
                        (('joint1', 1.0, 0.0, 0.0, ''), 'duration'),
                        (('joint1', 1.0, -1.0, 0.0, ''), 'duration'),
                        (('joint1', 1.0, math.inf, 0.0, ''), 'duration'),
                        (('joint1', 1.0, 0.1, math.nan, ''), 'start_time'),
                        (('joint1', 1.0, 0.1, 0.0, 'square'), 'shape')]:
        with pytest.raises(ValueError, match=f'^{field}: '):
            core.push(*args)
    assert not core.sim.pushes.pending and not core.publish_true
    # now (start <= 0 or past), later, and a Gaussian moved to begin now
    assert core.push('joint1', 0.5, 0.004, 0.0, '').start == now
    assert core.push('joint3', -1.0, 0.002, 0.002, 'rectangle').start == now
    assert core.push('joint1', 0.5, 0.004, 0.02, '').start == 0.02
    g = core.push('joint2', 2.0, 0.001, now + 0.001, 'gaussian')
    assert g.start == pytest.approx(now + 0.005) and g.shape == 'gaussian'
    assert core.publish_true and core.perturbations_text() == \
        '4 pushes requested'
    core.on_command(ACT, [0.0] * 3, core.sim.time_ns, 100.0)
    s = core.status(100.0)
    assert s.pushes_applied == 3 and s.push_torque[0] == 0.5
    assert s.push_torque[2] == -1.0
    for _ in range(20):
        core.on_command(ACT, [0.0] * 3, core.sim.time_ns, 100.0)
    s = core.status(100.0)
    assert s.pushes_applied == 4 and s.push_torque == [0.0] * 5
    np.testing.assert_allclose(
        s.push_impulse, [0.5 * 0.008, 2.0 * 0.001 * math.sqrt(2 * math.pi),
                         -0.002, 0.0, 0.0], rtol=1e-5)
    assert s.effort == [0.0] * 5                 # the motors did nothing
