"""The simulator's plant without ROS: state, stepping, effort-command checks.

The simulator node's rules (``tspfl_sim/sim_core.py``) drive this plant; the
node (``sim_node.py``) wires them to topics and timers.

Time is counted in whole physics steps, so sim time is exact (an integer
number of nanoseconds) and every published stamp is unique: the state after
``k`` steps is at ``k * physics_step_ns`` ns.

Effort commands name the joints they command. :func:`check_command` turns
one into a full joint torque, or refuses it with a :class:`CommandError`
whose ``kind`` is one of :data:`REFUSAL_KINDS` (in the order of the
``REFUSED_*`` constants of ``tspfl_msgs/SimulatorStatus``). Passive joints
never receive torque: a command may name one only with effort exactly 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import pinocchio as pin

from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.dynamics import NonFiniteStateError, check_state
from tspfl_core.model import Robot
from tspfl_core.perturbation import (Actuator, Perturbations, Push, Pushes,
                                     Sensor)
from tspfl_core.plant import Plant

#: Why a command was refused; index i is tspfl_msgs/SimulatorStatus REFUSED_* = i.
REFUSAL_KINDS = ('length', 'unknown_name', 'duplicate_name', 'non_finite',
                 'passive_joint', 'stamp')


class CommandError(ValueError):
    """A refused effort command; ``kind`` is one of REFUSAL_KINDS."""

    def __init__(self, kind: str, message: str):
        assert kind in REFUSAL_KINDS, kind
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Command:
    """An accepted effort command as full joint vectors (n,), N m."""
    requested: np.ndarray   # as received, 0 where not named (passive)
    tau: np.ndarray         # clipped to the limits; exactly 0 on passive joints
    clipped: np.ndarray     # bool, |requested| > limit

    @property
    def any_clipped(self) -> bool:
        return bool(self.clipped.any())


class CommandChecker:
    """Validates named effort commands for one robot (see module docstring).

    ``check(names, efforts)`` returns a :class:`Command` or raises
    :class:`CommandError`. Every actuated joint must be named exactly once
    (any order); passive joints may be named only with effort 0.0; NaN and
    inf are refused; efforts beyond a limit are clipped (and marked).
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self.index = {name: i for i, name in enumerate(robot.joint_names)}
        self.actuated_names = [robot.joint_names[i] for i in robot.actuated]
        self.limits = robot.torque_limits

    def check(self, names: Sequence[str], efforts: Sequence[float]) -> Command:
        names = list(names)
        if names == self.actuated_names:
            # the usual command: every actuated joint once, in joint order
            values = np.asarray(efforts, dtype=float)
            if values.shape == (len(names),) and \
                    math.isfinite(sum(values.tolist())):
                requested = np.zeros(self.robot.n)
                requested[self.robot.actuated] = values
                return self._clip(requested)
        return self._check_slowly(names, list(efforts))

    def _clip(self, requested) -> Command:
        limits = self.limits
        # (minimum of maximum: np.clip's own overhead is a few us here)
        return Command(requested=requested,
                       tau=np.minimum(np.maximum(requested, -limits), limits),
                       clipped=np.abs(requested) > limits)  # 0 on passive

    def _check_slowly(self, names, efforts) -> Command:
        robot = self.robot
        if len(names) != len(efforts):
            raise CommandError('length', f'{len(names)} names but '
                               f'{len(efforts)} efforts')
        requested = np.zeros(robot.n)
        seen = set()
        for name, value in zip(names, efforts):
            i = self.index.get(name)
            if i is None:
                raise CommandError('unknown_name', f'unknown joint {name!r} '
                                   f'(the joints are '
                                   f'{list(robot.joint_names)})')
            if name in seen:
                raise CommandError('duplicate_name',
                                   f'joint {name!r} named twice')
            seen.add(name)
            value = float(value)
            if not math.isfinite(value):
                raise CommandError('non_finite',
                                   f'effort of {name!r} is {value}')
            if robot.spec.pattern[i] == 'P':
                if value != 0.0:
                    raise CommandError('passive_joint', f'{value} N m for '
                                       f'passive joint {name!r}: passive '
                                       f'joints take no torque')
                continue
            requested[i] = value
        missing = [n for n in self.actuated_names if n not in seen]
        if missing:
            raise CommandError('length', f'actuated joint(s) {missing} not '
                               f'commanded: name every actuated joint')
        return self._clip(requested)


def check_command(robot: Robot, names: Sequence[str],
                  efforts: Sequence[float]) -> Command:
    """One-off :meth:`CommandChecker.check` (build a checker to reuse)."""
    return CommandChecker(robot).check(names, efforts)


def period_steps(physics_step: float, period: float, *,
                 names=('physics_step', 'publish_period')) -> int:
    """How many physics steps make one period; refuses non-multiples.
    ``names``: the two parameters' names, for the error."""
    step_name, period_name = names
    if not (math.isfinite(physics_step) and physics_step > 0):
        raise ValueError(f'{step_name}: must be > 0 s, got {physics_step}')
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f'{period_name}: must be > 0 s, got {period}')
    k = round(period / physics_step)
    if k < 1 or abs(k * physics_step - period) > 1e-9 * period:
        raise ValueError(f'{period_name}: {period} s is not a whole multiple '
                         f'of {step_name} {physics_step} s')
    return int(k)


class Simulator:
    """The robot's state, integrated with RK4 at ``physics_step`` (s) and
    zero-order hold on the torque (the closed-form dynamics of
    ``tspfl_core.chain``, compiled; tested against Pinocchio's).

    ``time_ns`` is the sim time of the current state; ``tau`` the torque
    the motors applied over the last :meth:`advance` (what /joint_states
    reports as effort), exactly 0 on passive joints.

    Imperfect worlds (all off by default): ``plant`` integrates another
    robot than ``robot`` (its own links, friction and motor inertia,
    ``tspfl_core.plant``), and ``perturbations`` (``tspfl_core.
    perturbation``) put the sensor, the actuators and pushes between the
    state and the controller; ``period_steps`` physics steps make one
    publish period (the sensor's and the actuator's delays count those).
    ``q``, ``dq`` are always the true state and ``measured`` is what the
    robot's sensors report of it.
    """

    def __init__(self, robot: Robot, physics_step: float, q0=None, dq0=None,
                 *, plant: Optional[Plant] = None,
                 perturbations: Optional[Perturbations] = None,
                 period_steps: int = 1):
        if not (math.isfinite(physics_step) and physics_step > 0):
            raise ValueError(f'physics_step: must be > 0 s, got {physics_step}')
        self.robot = robot
        self.chain = chain_params(robot)
        self.physics_step = float(physics_step)
        self.step_ns = int(round(physics_step * 1e9))
        if self.step_ns < 1:
            raise ValueError(f'physics_step: {physics_step} s is below 1 ns')
        self.steps = 0
        self.offset_ns = 0          # time skipped by resets (see reset)
        self.tau = np.zeros(robot.n)
        # over the last physics step (no push: this one array, read-only)
        self._no_push = np.zeros(robot.n)
        self._no_push.flags.writeable = False
        self.push_torque = self._no_push
        if plant is not None and plant.links.n != robot.n:
            raise ValueError(f'plant: {plant.links.n} joints, the robot has '
                             f'{robot.n}')
        self.plant = plant
        self.perturbations = (perturbations or Perturbations()).validate(
            robot.n)
        pert = self.perturbations
        period = period_steps * self.physics_step
        sensor_rng, actuator_rng, push_rng = pert.streams()
        self.sensor = (None if pert.sensor.exact else
                       Sensor(pert.sensor, robot.n, period, sensor_rng))
        self.actuator = (None if pert.actuator.exact else
                         Actuator(pert.actuator, robot.torque_limits, period,
                                  self.physics_step, actuator_rng))
        self.pushes = Pushes(robot.n,
                             pert.random_pushes.draw(push_rng, robot.n))
        self.q, self.dq = self.initial_state(q0, dq0)
        self.measured = self._restart_sensor()
        # compiles the physics (numba; cached on disk) now, not in the
        # middle of the first control period
        rk4_steps(self.chain, self.q, self.dq, self.tau, self.physics_step, 0)
        if plant is not None:
            plant.steps(self.q, self.dq, self.tau, self.physics_step, 0)

    @property
    def imperfect(self) -> bool:
        """Anything between the model and the world is switched on."""
        return (self.plant is not None or self.sensor is not None
                or self.actuator is not None)

    def _restart_sensor(self):
        if self.sensor is None:
            return self.q, self.dq
        return self.sensor.restart(self.q, self.dq)

    def push(self, push: Push) -> None:
        """Apply ``push`` (its start in s of sim time; one already past
        starts now). Raises ValueError naming what is wrong."""
        self.pushes.add(push)

    def initial_state(self, q0=None, dq0=None):
        """(q, dq) from optional values; empty or None = hanging at rest."""
        n = self.robot.n
        q = np.zeros(n) if q0 is None or len(q0) == 0 else q0
        dq = np.zeros(n) if dq0 is None or len(dq0) == 0 else dq0
        try:
            q, dq = check_state(self.robot, q, dq)
        except ValueError as exc:
            raise ValueError(f'initial state: {exc} (for {self.robot.pattern}'
                             f' give {n} values, or none for rest)') from None
        return q.copy(), dq.copy()

    @property
    def time_ns(self) -> int:
        return self.steps * self.step_ns + self.offset_ns

    @property
    def time(self) -> float:
        return self.time_ns * 1e-9

    def advance(self, tau: np.ndarray, steps: int) -> None:
        """Integrate ``steps`` physics steps holding the command ``tau``
        (n,) (through the actuators, when they are imperfect).

        Raises NonFiniteStateError (state unchanged) if the integration
        diverges.
        """
        tau = np.asarray(tau, dtype=float)
        if tau[self.robot.passive].any():       # (NaN counts as non-zero)
            raise ValueError('torque on a passive joint')  # never: checked
        dt = self.physics_step
        t0 = self.time
        pushed = self.pushes.active or \
            self.pushes.next_start < t0 + steps * dt
        if self.actuator is None and not pushed:
            if self.plant is None:
                q, dq = rk4_steps(self.chain, self.q, self.dq, tau, dt, steps)
            else:
                q, dq = self.plant.steps(self.q, self.dq, tau, dt, steps)
            applied = tau
            push = None
        else:
            torques = (np.repeat(tau[None], steps, 0) if self.actuator is None
                       else self.actuator.period_torques(tau, steps))
            q, dq = self.q, self.dq
            push = None
            for k in range(steps):
                push = self.pushes.torque(t0 + k * dt, dt)
                u = torques[k] if push is None else torques[k] + push
                if self.plant is None:
                    q, dq = rk4_steps(self.chain, q, dq, u, dt)
                else:
                    q, dq = self.plant.steps(q, dq, u, dt)
            applied = torques[-1]
        # (a finite sum proves every entry finite: the cheap test)
        if not math.isfinite(sum(q.tolist()) + sum(dq.tolist())):
            raise NonFiniteStateError(
                f'the integration diverged after t = {self.time:.3f} s')
        self.q, self.dq = q, dq
        self.tau = applied.copy()
        self.push_torque = self._no_push if push is None else push
        self.steps += steps
        self.measured = (self.sensor.measure(q, dq) if self.sensor is not None
                         else (q, dq))

    def reset(self, q, dq, skip_steps: int) -> None:
        """Replace the state; time moves on by ``skip_steps`` physics steps
        (never back) so the new state has a stamp of its own."""
        q, dq = check_state(self.robot, q, dq)
        self.q, self.dq = q.copy(), dq.copy()
        self.tau = np.zeros(self.robot.n)
        self.push_torque = self._no_push
        self.offset_ns += skip_steps * self.step_ns
        if self.actuator is not None:
            self.actuator.restart()
        self.measured = self._restart_sensor()

    @property
    def body(self) -> Robot:
        """The robot as simulated: the plant's links, else the model."""
        return self.robot if self.plant is None else self.plant.links

    def chain_points(self) -> np.ndarray:
        """(n + 1, 3) world positions (m) of the joints and the tip (of the
        plant's links when they differ from the model's)."""
        robot = self.body
        model, data = robot.model, robot.data
        pin.forwardKinematics(model, data, self.q)
        pts = [np.array(data.oMi[j].translation) for j in range(1, model.njoints)]
        pts.append(np.array(pin.updateFramePlacement(
            model, data, robot.tip_frame).translation))
        return np.array(pts)

    def center_of_mass(self) -> np.ndarray:
        """(3,) world position of the chain's centre of mass (m)."""
        robot = self.body
        return np.array(pin.centerOfMass(robot.model, robot.data, self.q))
