"""The imperfect world (tspfl_core.perturbation and the plant in
tspfl_core.simulator.Simulator), judged on the simulator's true state
(``sim.q``, ``sim.dq``, ``sim.tau``, ``sim.push_torque``) against what it
reports (``sim.measured``): sensor noise statistics, the encoder's
quantization, the sensor's and the actuators' delays in samples, the torque
response and lag curves, torque noise, the impulse of pushes and the
momentum they give, friction slowing a free chain, seeds, and every bad
value refused by name. No rclpy."""

import math

import numpy as np
import pinocchio as pin
import pytest

from tspfl_core.model import Robot
from tspfl_core.perturbation import (ActuatorSettings, Perturbations, Push,
                                     Pushes, RandomPushes, SensorSettings)
from tspfl_core.plant import Plant
from tspfl_core.simulator import Simulator

DT = 0.001                      # s, physics step
STEPS = 2                       # physics steps per publish period
PERIOD = DT * STEPS


@pytest.fixture(scope='module')
def robot():
    return Robot.from_pattern('PAAA', torque_limit=2.0)


def sim_of(robot, q0=None, dq0=None, plant=None, **kw):
    return Simulator(robot, DT, q0, dq0, plant=plant,
                     perturbations=Perturbations(**kw), period_steps=STEPS)


def run(sim, periods, tau=None):
    """(true q, true dq, measured q, measured dq, applied tau) per period,
    the first row the initial state."""
    n = sim.robot.n
    tau = np.zeros(n) if tau is None else tau
    rows = [(sim.q, sim.dq, *sim.measured, sim.tau)]
    for k in range(periods):
        sim.advance(tau(k) if callable(tau) else tau, STEPS)
        rows.append((sim.q, sim.dq, *sim.measured, sim.tau))
    return tuple(np.array(x) for x in zip(*rows))


SWINGING = dict(q0=[0.8, -0.4, 0.3, 0.2], dq0=[0.5, 0.0, -1.0, 0.7])


# -- the sensor ---------------------------------------------------------------

def test_position_and_velocity_noise_statistics(robot):
    sim = sim_of(robot, **SWINGING, seed=5,
                 sensor=SensorSettings(position_noise=0.003,
                                       velocity_noise=0.05))
    q, dq, qm, dqm, _ = run(sim, 5000)
    for err, sigma in ((qm - q, 0.003), (dqm - dq, 0.05)):
        samples = err.size                      # 20004
        assert abs(err.mean()) < 4 * sigma / math.sqrt(samples)
        assert err.std() == pytest.approx(sigma, rel=0.03)
        for j in range(robot.n):                # each joint on its own
            assert err[:, j].std() == pytest.approx(sigma, rel=0.05)
    # noise on positions and velocities is independent
    assert abs(np.corrcoef((qm - q).ravel(), (dqm - dq).ravel())[0, 1]) < 0.05
    assert np.abs(q).max() > 0.5                 # the chain did swing


def test_the_encoder_reports_whole_counts(robot):
    counts = 4096
    step = 2 * math.pi / counts
    sim = sim_of(robot, **SWINGING, sensor=SensorSettings(
        encoder_counts=counts))
    q, dq, qm, dqm, _ = run(sim, 2000)
    k = qm / step
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9)
    assert np.abs(qm - q).max() <= step / 2 + 1e-12
    # the positions move by whole counts, many of them over the run
    assert all(len(np.unique(np.round(k[:, j]))) > 50 for j in range(4))
    assert np.array_equal(dqm, dq)               # velocities untouched


def test_differentiated_velocity_is_the_measured_positions_difference(robot):
    sim = sim_of(robot, **SWINGING, sensor=SensorSettings(
        encoder_counts=8192, velocity_source='differentiated'))
    q, dq, qm, dqm, _ = run(sim, 1000)
    assert np.array_equal(dqm[0], np.zeros(4))   # nothing to difference yet
    np.testing.assert_allclose(dqm[1:], (qm[1:] - qm[:-1]) / PERIOD,
                               rtol=0, atol=1e-9)
    # close to the true velocity: within a count per period and the lag
    assert np.abs(dqm[1:] - dq[1:]).mean() < 0.5


@pytest.mark.parametrize('periods', [1, 3])
def test_sensor_delay_is_whole_samples(robot, periods):
    sim = sim_of(robot, **SWINGING, sensor=SensorSettings(
        delay=periods * PERIOD))
    q, dq, qm, dqm, _ = run(sim, 500)
    assert np.array_equal(qm[periods:], q[:-periods])
    assert np.array_equal(dqm[periods:], dq[:-periods])
    # before the delay has passed: the state it started from
    assert np.array_equal(qm[:periods], np.repeat(q[:1], periods, 0))


# -- the actuators ------------------------------------------------------------

def commands(robot, k):
    tau = np.zeros(robot.n)
    tau[robot.actuated] = [0.5 * math.sin(0.1 * k), -0.3, 0.01 * (k % 7)]
    return tau


def test_actuator_delay_is_whole_samples(robot):
    delay = 3
    sim = sim_of(robot, actuator=ActuatorSettings(delay=delay * PERIOD))
    *_, tau = run(sim, 100, lambda k: commands(robot, k))
    sent = np.array([commands(robot, k) for k in range(100)])
    assert np.array_equal(tau[1:delay + 1], np.zeros((delay, 4)))
    assert np.array_equal(tau[delay + 1:], sent[:-delay])


def test_torque_response_approaches_geometrically(robot):
    k = 0.3
    sim = sim_of(robot, actuator=ActuatorSettings(response=k))
    u = robot.full_torque([1.0, -2.0, 0.5])
    *_, tau = run(sim, 30, u)
    m = np.arange(31)[:, None]
    np.testing.assert_allclose(tau, u * (1 - (1 - k) ** m), rtol=0,
                               atol=1e-14)


def test_time_constant_is_a_first_order_lag_per_physics_step(robot):
    T = 0.02
    sim = Simulator(robot, DT, plant=None, period_steps=1,
                    perturbations=Perturbations(
                        actuator=ActuatorSettings(time_constant=T)))
    u = robot.full_torque([1.5, -1.0, 0.25])
    tau = []
    for _ in range(100):
        sim.advance(u, 1)
        tau.append(sim.tau)
    t = DT * np.arange(1, 101)[:, None]
    np.testing.assert_allclose(np.array(tau), u * (1 - np.exp(-t / T)),
                               rtol=0, atol=1e-12)


def test_torque_noise_std_and_passive_joints_exactly_zero(robot):
    sigma = 0.1
    sim = sim_of(robot, seed=2, actuator=ActuatorSettings(torque_noise=sigma))
    u = robot.full_torque([0.5, 0.0, -0.5])
    *_, tau = run(sim, 4000, u)
    err = tau[1:] - u
    assert np.all(tau[:, robot.passive] == 0.0)
    a = err[:, robot.actuated]
    assert abs(a.mean()) < 4 * sigma / math.sqrt(a.size)
    assert a.std() == pytest.approx(sigma, rel=0.03)


# -- pushes ---------------------------------------------------------------------

@pytest.mark.parametrize('shape, start, duration, impulse', [
    ('rectangle', 0.1, 0.05, 0.05),
    ('rectangle', 0.123, 0.021, 0.021),
    ('rectangle', 0.0, 0.3, 0.3),
    ('gaussian', 0.2, 0.01, 0.01 * math.sqrt(2 * math.pi)),
    ('gaussian', 0.3, 0.003, 0.003 * math.sqrt(2 * math.pi)),
])
def test_a_pulse_gives_its_impulse(robot, shape, start, duration, impulse):
    amplitude = -1.5
    sim = sim_of(robot)
    sim.push(Push(2, amplitude, start, duration, shape))
    *_, tau = run(sim, 400)
    expected = np.zeros(4)
    expected[2] = amplitude * impulse
    np.testing.assert_allclose(sim.pushes.impulse, expected, rtol=2e-6,
                               atol=1e-15)
    assert sim.pushes.applied == 1
    assert np.all(tau[:, 0] == 0.0)          # the motors applied nothing


def test_rectangles_on_step_edges_cover_exactly_their_steps():
    """Start and duration whole milliseconds at any time: the impulse is
    exactly a whole number of steps (no step gained or lost to rounding)."""
    rng = np.random.default_rng(0)
    for _ in range(500):
        ms, d = int(rng.integers(0, 5000)), int(rng.integers(1, 300))
        p = Pushes(1)
        p.add(Push(0, 1.0, ms * 1e-3, d * 1e-3))
        for period in range((ms + d) // 2 + 3):
            t0 = period * 2_000_000 * 1e-9
            for k in range(2):
                p.torque(t0 + k * DT, DT)
        assert p.impulse[0] == pytest.approx(d * 1e-3, abs=1e-12)


def test_a_push_changes_the_angular_momentum_by_its_impulse():
    """Without gravity the base joint's generalized momentum (M q')_0 is the
    chain's angular momentum about the pivot; a push on the base joint
    changes it by exactly the push's impulse, whatever the links do."""
    robot = Robot.from_pattern('PAA', gravity=0.0)
    sim = Simulator(robot, DT, [0.3, 0.5, -0.2], [0.2, -0.4, 1.0],
                    period_steps=STEPS)

    def momentum():
        M = pin.crba(robot.model, robot.data, sim.q)
        M = np.triu(M) + np.triu(M, 1).T
        return (M @ sim.dq)[0]

    before = momentum()
    sim.push(Push(0, 2.0, 0.15, 0.02, 'gaussian'))
    for _ in range(150):
        sim.advance(np.zeros(3), STEPS)
    assert momentum() - before == pytest.approx(sim.pushes.impulse[0],
                                                rel=1e-6)
    assert sim.pushes.impulse[0] == pytest.approx(
        2.0 * 0.02 * math.sqrt(2 * math.pi), rel=1e-6)


def test_push_torque_is_what_was_added_and_is_on_no_motor(robot):
    sim = sim_of(robot)
    sim.push(Push(1, 0.7, 0.0, 0.01))
    sim.advance(np.zeros(4), STEPS)
    assert sim.push_torque.tolist() == [0.0, 0.7, 0.0, 0.0]
    assert sim.tau.tolist() == [0.0] * 4
    for _ in range(5):
        sim.advance(np.zeros(4), STEPS)
    assert sim.push_torque.tolist() == [0.0] * 4


def test_a_push_already_past_is_dropped(robot):
    sim = sim_of(robot)
    for _ in range(10):
        sim.advance(np.zeros(4), STEPS)
    sim.push(Push(0, 1.0, 0.001, 0.005))     # ended before t = 0.02 s
    sim.advance(np.zeros(4), STEPS)
    assert sim.pushes.applied == 0 and not sim.pushes.impulse.any()


def test_random_pushes_are_drawn_in_their_window(robot):
    r = RandomPushes(count=20, start=0.1, end=0.5, amplitude_min=0.5,
                     amplitude_max=1.0, width_min=0.002, width_max=0.004,
                     joints=(0, 2))
    sim = sim_of(robot, seed=9, random_pushes=r)
    pushes = list(sim.pushes.pending)
    assert len(pushes) == 20
    for p in pushes:
        assert 0.1 <= p.start < 0.5 and 0.5 <= abs(p.amplitude) <= 1.0
        assert 0.002 <= p.duration <= 0.004 and p.joint in (0, 2)
        assert p.shape == 'gaussian'
    run(sim, 400)
    assert sim.pushes.applied == 20
    total = np.zeros(4)
    for p in pushes:
        total[p.joint] += p.impulse
    np.testing.assert_allclose(sim.pushes.impulse, total, rtol=1e-5,
                               atol=1e-12)


# -- friction -------------------------------------------------------------------

def test_viscous_friction_decays_a_free_spin_exponentially():
    """One link, no gravity: J w' = -b w, so w = w0 exp(-b t / J), with J
    the link's inertia about the pivot plus the motor's."""
    robot = Robot.from_pattern('A', gravity=0.0, mass=1.0, length=0.4,
                               inertia=0.02)
    b, motor = 0.05, 0.01
    plant = Plant.make(robot, viscous=b, motor_inertia=motor)
    sim = Simulator(robot, DT, [0.0], [5.0], plant=plant,
                    period_steps=STEPS)
    J = 0.02 + 1.0 * 0.2 ** 2 + motor
    for _ in range(500):
        sim.advance(np.zeros(1), STEPS)
    t = 500 * PERIOD
    assert sim.dq[0] == pytest.approx(5.0 * math.exp(-b * t / J), rel=1e-9)
    assert sim.q[0] == pytest.approx(5.0 * J / b * (1 - math.exp(-b * t / J)),
                                     rel=1e-9)


def test_coulomb_friction_decelerates_at_c_over_j():
    robot = Robot.from_pattern('A', gravity=0.0, mass=1.0, length=0.4,
                               inertia=0.02)
    c = 0.03
    plant = Plant.make(robot, coulomb=c, coulomb_velocity=0.001)
    sim = Simulator(robot, DT, [0.0], [3.0], plant=plant, period_steps=STEPS)
    J = 0.02 + 0.04
    for _ in range(250):
        sim.advance(np.zeros(1), STEPS)
    # |w| >> v_c all along: the friction is c to 1e-3 relative
    assert sim.dq[0] == pytest.approx(3.0 - c / J * 0.5, rel=1e-3)


def test_friction_only_takes_energy_from_a_swinging_chain(robot):
    from tspfl_core.dynamics import total_energy
    plant = Plant.make(robot, viscous=[0.0, 0.02, 0.05, 0.01],
                       coulomb=[0.01, 0.0, 0.02, 0.0])
    sim = sim_of(robot, **SWINGING, plant=plant)
    ref = sim_of(robot, **SWINGING)
    energy, energy_ref = [total_energy(robot, sim.q, sim.dq)], []
    for _ in range(1000):
        sim.advance(np.zeros(4), STEPS)
        ref.advance(np.zeros(4), STEPS)
        energy.append(total_energy(robot, sim.q, sim.dq))
        energy_ref.append(total_energy(robot, ref.q, ref.dq))
    assert np.all(np.diff(energy) <= 1e-9)
    assert energy[0] - energy[-1] > 0.05
    # without it, the energy is kept (RK4 to its own accuracy)
    assert np.ptp(energy_ref) < 1e-6


def test_the_plant_may_differ_from_the_model(robot):
    from tspfl_core.plant import plant_links
    heavy = Plant.make(plant_links(robot, mass=[2.4]))
    sim = sim_of(robot, **SWINGING, plant=heavy)
    ref = sim_of(robot, **SWINGING)
    assert sim.imperfect and not ref.imperfect
    u = robot.full_torque([0.5, 0.5, 0.5])
    for _ in range(100):
        sim.advance(u, STEPS)
        ref.advance(u, STEPS)
    assert np.abs(sim.q - ref.q).max() > 1e-3
    # the measured state is the true one when the sensors are exact
    assert sim.measured[0] is sim.q and sim.measured[1] is sim.dq
    assert sim.chain_points()[-1] == pytest.approx(
        _tip(heavy.links, sim.q))


def _tip(links, q):
    pin.forwardKinematics(links.model, links.data, q)
    return pin.updateFramePlacement(links.model, links.data,
                                    links.tip_frame).translation


# -- seeds and the fast path ---------------------------------------------------

NOISY = dict(sensor=SensorSettings(position_noise=0.01, velocity_noise=0.1),
             actuator=ActuatorSettings(torque_noise=0.05, response=0.5),
             random_pushes=RandomPushes(count=5, start=0.0, end=0.3,
                                        amplitude_min=0.5, amplitude_max=1.0))


def test_the_same_seed_repeats_a_run_and_another_differs(robot):
    u = robot.full_torque([0.3, -0.2, 0.1])
    a = run(sim_of(robot, seed=7, **NOISY), 200, u)
    b = run(sim_of(robot, seed=7, **NOISY), 200, u)
    c = run(sim_of(robot, seed=8, **NOISY), 200, u)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert all(not np.array_equal(x, y) for x, y in zip(a[2:], c[2:]))


def test_switching_one_on_leaves_the_others_draws(robot):
    """The sensor's noise is the same whether the actuators are noisy or
    not: each has a stream of its own."""
    s = SensorSettings(position_noise=0.01)
    a = run(sim_of(robot, seed=3, sensor=s), 50)
    b = run(sim_of(robot, seed=3, sensor=s,
                   actuator=ActuatorSettings(torque_noise=0.0001)), 50)
    assert np.array_equal(a[2][:1] - a[0][:1], b[2][:1] - b[0][:1])
    np.testing.assert_allclose(a[2] - a[0], b[2] - b[0], rtol=0, atol=1e-12)


def test_everything_off_is_the_plain_simulator_bit_for_bit(robot):
    from tspfl_core.chain import chain_params, rk4_steps
    sim = sim_of(robot, **SWINGING)
    assert not sim.imperfect and sim.sensor is None and sim.actuator is None
    p = chain_params(robot)
    q, dq = sim.q, sim.dq
    for k in range(100):
        u = commands(robot, k)
        sim.advance(u, STEPS)
        q, dq = rk4_steps(p, q, dq, u, DT, STEPS)
        assert np.array_equal(sim.q, q) and np.array_equal(sim.dq, dq)
        assert np.array_equal(sim.tau, u)
        assert sim.measured[0] is sim.q and not sim.push_torque.any()


def test_reset_restarts_the_delay_lines(robot):
    sim = sim_of(robot, **SWINGING, sensor=SensorSettings(delay=2 * PERIOD),
                 actuator=ActuatorSettings(delay=PERIOD))
    run(sim, 20, robot.full_torque([0.5, 0.5, 0.5]))
    sim.reset([0.1, 0.0, 0.0, 0.0], [0.0] * 4, skip_steps=STEPS)
    assert sim.measured[0].tolist() == [0.1, 0.0, 0.0, 0.0]
    sim.advance(robot.full_torque([1.0, 1.0, 1.0]), STEPS)
    assert sim.tau.tolist() == [0.0] * 4             # the command is late
    assert sim.measured[0].tolist() == [0.1, 0.0, 0.0, 0.0]


# -- refusals by name ---------------------------------------------------------------

@pytest.mark.parametrize('settings, words', [
    (dict(seed=-1), 'perturbation.seed'),
    (dict(seed=1.5), 'perturbation.seed'),
    (dict(sensor=SensorSettings(position_noise=-0.1)), 'sensor.position_noise'),
    (dict(sensor=SensorSettings(position_noise=math.nan)),
     'sensor.position_noise'),
    (dict(sensor=SensorSettings(velocity_noise=math.inf)),
     'sensor.velocity_noise'),
    (dict(sensor=SensorSettings(encoder_counts=-5)), 'sensor.encoder_counts'),
    (dict(sensor=SensorSettings(encoder_counts=3)), 'sensor.encoder_counts'),
    (dict(sensor=SensorSettings(encoder_counts=100.0)),
     'sensor.encoder_counts'),
    (dict(sensor=SensorSettings(velocity_source='guess')),
     'sensor.velocity_source'),
    (dict(sensor=SensorSettings(delay=-0.002)), 'sensor.delay'),
    (dict(sensor=SensorSettings(delay=0.003)), 'sensor.delay'),
    (dict(sensor=SensorSettings(delay=11.0)), 'sensor.delay'),
    (dict(actuator=ActuatorSettings(torque_noise=-1.0)),
     'actuator.torque_noise'),
    (dict(actuator=ActuatorSettings(response=0.0)), 'actuator.response'),
    (dict(actuator=ActuatorSettings(response=2.5)), 'actuator.response'),
    (dict(actuator=ActuatorSettings(time_constant=-0.1)),
     'actuator.time_constant'),
    (dict(actuator=ActuatorSettings(delay=0.005)), 'actuator.delay'),
    (dict(random_pushes=RandomPushes(count=-1)), 'pushes.random_count'),
    (dict(random_pushes=RandomPushes(count=1, start=2.0, end=1.0)),
     'pushes.random_end'),
    (dict(random_pushes=RandomPushes(start=-1.0)), 'pushes.random_start'),
    (dict(random_pushes=RandomPushes(amplitude_min=2.0, amplitude_max=1.0)),
     'pushes.random_amplitude_max'),
    (dict(random_pushes=RandomPushes(amplitude_min=-1.0)),
     'pushes.random_amplitude_min'),
    (dict(random_pushes=RandomPushes(width_min=0.0)), 'pushes.random_width_min'),
    (dict(random_pushes=RandomPushes(width_min=0.1, width_max=0.05)),
     'pushes.random_width_max'),
    (dict(random_pushes=RandomPushes(joints=(0, 4))), 'pushes.random_joints'),
])
def test_every_bad_value_is_refused_by_name(robot, settings, words):
    with pytest.raises(ValueError, match=words.replace('.', r'\.')):
        sim_of(robot, **settings)


@pytest.mark.parametrize('push, words', [
    (Push(4, 1.0, 0.0, 0.1), 'joint'),
    (Push(0, math.nan, 0.0, 0.1), 'amplitude'),
    (Push(0, 1.0, math.inf, 0.1), 'start'),
    (Push(0, 1.0, 0.0, 0.0), 'duration'),
    (Push(0, 1.0, 0.0, 0.1, 'triangle'), 'shape'),
])
def test_bad_pushes_are_refused_by_field(robot, push, words):
    sim = sim_of(robot)
    with pytest.raises(ValueError, match=words):
        sim.push(push)
    assert not sim.pushes.pending
