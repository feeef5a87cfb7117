"""The controller's state estimate (tspfl_core.estimation) against the true
state of an imperfect simulator run: well below the raw measurement's
error, the delays predicted away, bad settings refused by name. No rclpy."""

import numpy as np
import pytest

from tspfl_core.estimation import EstimatorSettings, StateEstimator
from tspfl_core.model import Robot
from tspfl_core.perturbation import (ActuatorSettings, Perturbations,
                                     SensorSettings)
from tspfl_core.simulator import Simulator

STEP, PERIOD = 0.001, 0.002


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def noisy_run(pattern, sensor, actuator=ActuatorSettings(), periods=1500,
              **estimator):
    """A swinging chain driven by a slow sine on the actuated joints: the
    estimate each period (for the time its command acts), the true state
    then and the measurement, from period 200 on."""
    robot = Robot.from_pattern(pattern)
    sim = Simulator(robot, STEP, [0.8] + [0.2] * (robot.n - 1), None,
                    perturbations=Perturbations(seed=3, sensor=sensor,
                                                actuator=actuator),
                    period_steps=2)
    est = StateEstimator(robot, EstimatorSettings(
        measurement_delay=sensor.delay, actuation_delay=actuator.delay,
        **estimator), PERIOD, STEP)
    lead = round(actuator.delay / PERIOD)
    estimates, true, measured = {}, {}, {}
    for k in range(periods):
        true[k] = (sim.q.copy(), sim.dq.copy())
        measured[k] = sim.measured
        estimates[k + lead] = est.update(*sim.measured)
        tau = robot.full_torque(0.5 * np.sin(0.01 * k)
                                * np.ones(robot.actuated.size))
        est.commanded(tau)
        sim.advance(tau, 2)
    ks = range(200, periods - lead)
    err = [np.array([estimates[k][i] - true[k][i] for k in ks])
           for i in (0, 1)]
    raw = [np.array([measured[k][i] - true[k][i] for k in ks])
           for i in (0, 1)]
    return err, raw


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA'])
def test_the_kalman_filter_is_well_below_the_measurement_error(pattern):
    sensor = SensorSettings(position_noise=0.002, velocity_noise=0.3)
    (eq, edq), (rq, rdq) = noisy_run(pattern, sensor, kind='ekf',
                                     position_noise=0.002,
                                     velocity_noise=0.3, process_noise=1.0)
    assert rms(edq) < 0.2 * rms(rdq)
    assert rms(eq) < 0.5 * rms(rq)
    # the velocities from the positions alone: as good
    (eq, edq), _ = noisy_run(pattern, sensor, kind='ekf', use_velocity=False,
                             position_noise=0.002, process_noise=1.0)
    assert rms(edq) < 0.2 * rms(rdq)


def test_an_encoder_differentiated_and_both_delays():
    """12-bit encoder counts differentiated at 500 Hz, 10 ms of sensing
    and 10 ms of actuation delay: the filter told them predicts to well
    below the raw (late, quantized) measurement's error."""
    sensor = SensorSettings(encoder_counts=4096,
                            velocity_source='differentiated', delay=0.01)
    actuator = ActuatorSettings(delay=0.01)
    (eq, edq), (rq, rdq) = noisy_run('PAAAA', sensor, actuator, kind='ekf',
                                     use_velocity=False, encoder_counts=4096,
                                     position_noise=0.0, process_noise=1.0)
    assert rms(eq) < 0.05 * rms(rq)
    assert rms(edq) < 0.05 * rms(rdq)
    # the delays alone, predicted with the commands sent (no filter)
    (eq, _), (rq, _) = noisy_run('PA', SensorSettings(delay=0.01),
                                 ActuatorSettings(delay=0.004), kind='none')
    assert rms(eq) < 1e-6 < rms(rq)


def test_the_low_pass_filters_and_none_passes_through():
    """At rest the low-pass takes most of the noise out; on a swinging
    chain its lag is the larger error (why the EKF is the choice there)."""
    robot = Robot.from_pattern('PA')
    sim = Simulator(robot, STEP, perturbations=Perturbations(
        seed=2, sensor=SensorSettings(velocity_noise=0.3)), period_steps=2)
    est = StateEstimator(robot, EstimatorSettings(kind='lowpass',
                                                  cutoff=5.0), PERIOD, STEP)
    errors = []
    for k in range(1000):
        errors.append(est.update(*sim.measured)[1] - sim.dq)
        est.commanded(np.zeros(2))
        sim.advance(np.zeros(2), 2)
    assert rms(errors[100:]) < 0.3 * 0.3
    sensor = SensorSettings(velocity_noise=0.3)
    (_, edq), (_, rdq) = noisy_run('PA', sensor, kind='lowpass', cutoff=5.0)
    assert rms(edq) > rms(rdq)
    est = StateEstimator(robot, EstimatorSettings(), PERIOD, STEP)
    q, dq = np.array([0.1, 0.2]), np.array([0.3, 0.4])
    qe, dqe = est.update(q, dq)
    assert np.array_equal(qe, q) and np.array_equal(dqe, dq)


@pytest.mark.parametrize('settings, name', [
    (dict(kind='kalman'), 'estimator.kind'),
    (dict(kind='ekf', position_noise=0.0), 'estimator.position_noise'),
    (dict(kind='ekf', velocity_noise=0.0), 'estimator.velocity_noise'),
    (dict(kind='ekf', process_noise=0.0), 'estimator.process_noise'),
    (dict(kind='lowpass', cutoff=0.0), 'estimator.cutoff'),
    (dict(measurement_delay=0.003), 'estimator.measurement_delay'),
    (dict(actuation_delay=-0.002), 'estimator.actuation_delay'),
    (dict(encoder_counts=-1), 'estimator.encoder_counts'),
    (dict(velocity_noise=float('nan')), 'estimator.velocity_noise'),
    (dict(disturbance=-1.0), 'estimator.disturbance'),
])
def test_bad_settings_are_refused_by_name(settings, name):
    with pytest.raises(ValueError, match=name.replace('.', r'\.')):
        StateEstimator(Robot.from_pattern('PA'), EstimatorSettings(
            **settings), PERIOD, STEP)


def test_the_disturbance_is_estimated_on_a_plant_with_friction():
    """Viscous friction the model does not know: the filter's disturbance
    torque follows -b q' on every joint, and its velocities from the
    positions alone stay well below the raw velocity noise."""
    from tspfl_core.plant import Plant
    robot = Robot.from_pattern('PA')
    b = 0.05
    sim = Simulator(robot, STEP, [0.8, 0.2], None,
                    plant=Plant.make(robot, viscous=b),
                    perturbations=Perturbations(seed=4, sensor=SensorSettings(
                        velocity_noise=0.3)), period_steps=2)
    est = StateEstimator(robot, EstimatorSettings(
        kind='ekf', use_velocity=False, position_noise=1e-4,
        process_noise=0.3, disturbance=2.0), PERIOD, STEP)
    d_err, v_err, friction = [], [], []
    for k in range(2000):
        _, dqe = est.update(*sim.measured)
        if k > 500:
            d_err.append(est.disturbance + b * sim.dq)
            v_err.append(dqe - sim.dq)
            friction.append(b * sim.dq)
        est.commanded(np.zeros(2))
        sim.advance(np.zeros(2), 2)
    assert rms(d_err) < 0.5 * rms(friction)
    assert rms(v_err) < 0.1 * 0.3
    assert StateEstimator(robot, EstimatorSettings(kind='ekf'), PERIOD,
                          STEP).disturbance.tolist() == [0.0, 0.0]
