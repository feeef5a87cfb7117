"""The simulator node's logic without ROS: which command advances the plant,
the lockstep wait and resend, the realtime pacing, which topics a state
goes out on, the /sim/status figures, refusals and reset.

:class:`SimCore` holds every piece of state the node acts on. It never
reads a clock: each method that depends on wall time takes ``now``
(monotonic seconds), and sim time is the plant's integer nanoseconds. The
node (``sim_node.py``) turns messages into calls and the answers into
messages and log lines.

Lockstep: the state at t is published; a well-formed command stamped t
advances the plant one publish period; one stamped earlier is stale
(counted, ignored); one stamped later is refused (``stamp``). Without an
answer sim time stands still and the waiting state is published again every
``resend_period`` of wall time.

Realtime: sim time follows the wall clock times ``real_time_factor``; the
last accepted command is held, zero torque after ``command_timeout`` of
sim time without one. At most :data:`MAX_CATCH_UP` publish periods are
integrated per tick; further behind, the pacing restarts from the present
(sim time slows down instead of integrating a long stretch at once).

Imperfect worlds (``plant.*``, ``sensor.*``, ``actuator.*``, ``pushes.*``,
all off by default): the plant may differ from the model
(:class:`PlantConfig`), the sensors, the actuators and pushes sit between
it and the controller (``tspfl_core.perturbation``). Then /joint_states
carries what the sensors measure and the true state goes out as well
(``publish_true``); pushes are also asked for at run time (:meth:`SimCore.
push`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from tspfl_core.dynamics import NonFiniteStateError
from tspfl_core.model import Robot
from tspfl_core.perturbation import (GAUSSIAN_SPAN, PUSH_SHAPES,
                                     ActuatorSettings, Perturbations, Push,
                                     RandomPushes, SensorSettings)
from tspfl_core.plant import COULOMB_VELOCITY, Plant, plant_links
from tspfl_core.simulator import (REFUSAL_KINDS, Command, CommandChecker,
                                  CommandError, Simulator, period_steps)

NS = 1_000_000_000

#: realtime: at most this many publish periods are integrated at once to
#: catch up with the wall clock; further behind, sim time slows down instead
#: (as a simulator that cannot keep up does), so that the controller still
#: sees every period
MAX_CATCH_UP = 5
#: a refusal or clip sends /sim/status at once, at most this often (s)
STATUS_PUSH_PERIOD = 0.05
#: lockstep: wall time (s) of waiting before the wait is reported
WAIT_REPORT_AFTER = 2.0
#: the task target is shown for this long (ns of sim time) after its stamp
TARGET_SHOWN_NS = NS


#: N m, the largest |torque| of a push asked for at run time
PUSH_TORQUE_MAX = 1000.0
#: s, the longest duration of a push asked for at run time
PUSH_DURATION_MAX = 60.0


def _values(x) -> Optional[List[float]]:
    """A parameter's array as a list (None stays None)."""
    return None if x is None else [float(v) for v in x]


@dataclass
class PlantConfig:
    """The ``plant.*`` parameters: the simulated robot where it differs
    from the model (link arrays None or empty = the model's; one value =
    every link or joint)."""
    mass: Optional[Sequence[float]] = None
    length: Optional[Sequence[float]] = None
    com_distance: Optional[Sequence[float]] = None
    inertia: Optional[Sequence[float]] = None
    viscous_friction: Sequence[float] = (0.0,)
    coulomb_friction: Sequence[float] = (0.0,)
    coulomb_velocity: float = COULOMB_VELOCITY
    motor_inertia: Sequence[float] = (0.0,)

    def build(self, robot: Robot) -> Optional[Plant]:
        """The plant, or None when it is the model itself (the simulator's
        fast path). Raises ValueError naming the parameter."""
        links = plant_links(robot, mass=self.mass, length=self.length,
                            com_distance=self.com_distance,
                            inertia=self.inertia)
        plant = Plant.make(links, viscous=list(self.viscous_friction),
                           coulomb=list(self.coulomb_friction),
                           coulomb_velocity=self.coulomb_velocity,
                           motor_inertia=list(self.motor_inertia))
        if plant.nominal and _same_links(links, robot):
            return None
        return plant


def _same_links(a: Robot, b: Robot) -> bool:
    sa, sb = a.spec, b.spec
    return all(tuple(getattr(sa, k)) == tuple(getattr(sb, k)) for k in
               ('masses', 'lengths', 'com_distances', 'inertias'))


def _fmt(values, unit: str) -> str:
    v = [float(x) for x in np.atleast_1d(values)]
    if len(set(v)) == 1:
        return f'{v[0]:g} {unit}'
    return '[' + ', '.join(f'{x:g}' for x in v) + f'] {unit}'


def perturbation_summary(robot: Robot, plant: Optional[Plant],
                         pert: Perturbations) -> str:
    """One line: what makes the simulated robot imperfect ('' nothing)."""
    parts = []
    if plant is not None:
        bits = []
        sp, sr = plant.links.spec, robot.spec
        for key, label, unit in (('masses', 'mass', 'kg'),
                                 ('lengths', 'length', 'm'),
                                 ('com_distances', 'COM distance', 'm'),
                                 ('inertias', 'inertia', 'kg m^2')):
            if tuple(getattr(sp, key)) != tuple(getattr(sr, key)):
                bits.append(f'{label} {_fmt(getattr(sp, key), unit)}')
        if plant.viscous.any():
            bits.append(f'viscous friction '
                        f'{_fmt(plant.viscous, "N m s/rad")}')
        if plant.coulomb.any():
            bits.append(f'Coulomb friction {_fmt(plant.coulomb, "N m")} '
                        f'(half at {plant.coulomb_velocity:g} rad/s)')
        if plant.motor.any():
            bits.append(f'motor inertia '
                        f'{_fmt(np.diag(plant.motor), "kg m^2")}')
        parts.append('plant: ' + ', '.join(bits))
    s = pert.sensor
    if not s.exact:
        bits = []
        if s.position_noise:
            bits.append(f'position noise {s.position_noise:g} rad')
        if s.velocity_noise:
            bits.append(f'velocity noise {s.velocity_noise:g} rad/s')
        if s.encoder_counts:
            bits.append(f'encoder {s.encoder_counts} counts/turn')
        if s.velocity_source != 'sensor':
            bits.append(f'velocity {s.velocity_source}')
        if s.delay:
            bits.append(f'delay {s.delay:g} s')
        parts.append('sensor: ' + ', '.join(bits))
    a = pert.actuator
    if not a.exact:
        bits = []
        if a.torque_noise:
            bits.append(f'torque noise {a.torque_noise:g} N m')
        if a.response != 1.0:
            bits.append(f'response {a.response:g}')
        if a.time_constant:
            bits.append(f'time constant {a.time_constant:g} s')
        if a.delay:
            bits.append(f'delay {a.delay:g} s')
        parts.append('actuator: ' + ', '.join(bits))
    r = pert.random_pushes
    if r.count:
        joints = list(r.joints) or 'all'
        parts.append(f'pushes: {r.count} random in [{r.start:g}, {r.end:g})'
                     f' s, {r.amplitude_min:g}..{r.amplitude_max:g} N m, '
                     f'widths {r.width_min:g}..{r.width_max:g} s, joints '
                     f'{joints}')
    return '; '.join(parts)


@dataclass
class SimConfig:
    """The parameters :class:`SimCore` uses (units as in sim_parameters)."""
    mode: str = 'lockstep'
    physics_step: float = 0.001
    publish_period: float = 0.002
    clock_period: float = 0.01
    resend_period: float = 0.2
    real_time_factor: float = 1.0
    command_timeout: float = 0.1
    marker_period: float = 0.04
    initial_position: Optional[Sequence[float]] = None
    initial_velocity: Optional[Sequence[float]] = None
    plant: PlantConfig = field(default_factory=PlantConfig)
    perturbations: Perturbations = field(default_factory=Perturbations)

    @classmethod
    def from_parameters(cls, p: dict) -> 'SimConfig':
        plant = PlantConfig(
            mass=_values(p['plant.mass']), length=_values(p['plant.length']),
            com_distance=_values(p['plant.com_distance']),
            inertia=_values(p['plant.inertia']),
            viscous_friction=_values(p['plant.viscous_friction']),
            coulomb_friction=_values(p['plant.coulomb_friction']),
            coulomb_velocity=p['plant.coulomb_velocity'],
            motor_inertia=_values(p['plant.motor_inertia']))
        pert = Perturbations(
            seed=p['perturbation.seed'],
            sensor=SensorSettings(
                position_noise=p['sensor.position_noise'],
                velocity_noise=p['sensor.velocity_noise'],
                encoder_counts=p['sensor.encoder_counts'],
                velocity_source=p['sensor.velocity_source'],
                delay=p['sensor.delay']),
            actuator=ActuatorSettings(
                torque_noise=p['actuator.torque_noise'],
                response=p['actuator.response'],
                time_constant=p['actuator.time_constant'],
                delay=p['actuator.delay']),
            random_pushes=RandomPushes(
                count=p['pushes.random_count'],
                start=p['pushes.random_start'], end=p['pushes.random_end'],
                amplitude_min=p['pushes.random_amplitude_min'],
                amplitude_max=p['pushes.random_amplitude_max'],
                width_min=p['pushes.random_width_min'],
                width_max=p['pushes.random_width_max'],
                joints=tuple(int(j) for j in
                             (p['pushes.random_joints'] or ()))))
        return cls(mode=p['mode'], physics_step=p['physics_step'],
                   publish_period=p['publish_period'],
                   clock_period=p['clock_period'],
                   resend_period=p['lockstep.resend_period'],
                   real_time_factor=p['realtime.real_time_factor'],
                   command_timeout=p['realtime.command_timeout'],
                   marker_period=p['marker_period'],
                   initial_position=p['initial_position'],
                   initial_velocity=p['initial_velocity'],
                   plant=plant, perturbations=pert)


@dataclass
class Decision:
    """What became of one effort command.

    ``outcome``: 'accepted', 'stale' or 'refused'. ``stepped``: lockstep
    advanced the plant (publish the new state). ``diverged``: the
    integration diverged (the text says where). ``resumed``: the first
    command after a reported wait or timeout. ``push_status``: send
    /sim/status now."""
    outcome: str
    error: Optional[CommandError] = None
    command: Optional[Command] = None
    stepped: bool = False
    diverged: str = ''
    resumed: bool = False
    push_status: bool = False


@dataclass
class Tick:
    """What one realtime tick did: ``periods`` advanced (publish the state
    when > 0); ``behind``: s of sim time it was behind the wall clock when
    it gave up catching up (0: it was not); ``timed_out``: the command just
    timed out (zero torque from now); ``diverged``: as in Decision."""
    periods: int = 0
    behind: float = 0.0
    timed_out: bool = False
    diverged: str = ''


@dataclass
class Watchdog:
    """Lockstep watchdog: ``resend`` the waiting state; ``report_wait``:
    say (once) that the simulator waits."""
    resend: bool = False
    report_wait: bool = False


@dataclass
class Publication:
    """Which topics the state at ``time_ns`` goes out on besides
    /joint_states."""
    time_ns: int
    clock: bool
    markers: bool


@dataclass
class StatusFigures:
    """The /sim/status fields the core computes."""
    time_ns: int
    lockstep: bool
    steps: int
    physics_step: float
    publish_period: float
    waiting_for_command: bool
    waiting_time: float
    real_time_factor: float
    step_compute_time: float
    cycle_compute_time: float
    commands_accepted: int
    commands_stale: int
    commands_refused: List[int]
    commands_clipped: int
    last_refusal: str
    effort_requested: List[float]
    effort: List[float]
    clipped: List[bool]
    resets: int
    faults: int
    command_age_max: float
    command_timeouts: int
    perturbation_seed: int = 0
    perturbations: str = ''
    pushes_applied: int = 0
    push_impulse: List[float] = field(default_factory=list)
    push_torque: List[float] = field(default_factory=list)


class SimCore:
    """The simulator's state and rules (see the module docstring)."""

    def __init__(self, robot: Robot, config: SimConfig, now: float):
        if config.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"mode: must be 'lockstep' or 'realtime', got "
                             f'{config.mode!r}')
        self.robot = robot
        self.config = config
        self.lockstep = config.mode == 'lockstep'
        self.period_steps = period_steps(config.physics_step,
                                         config.publish_period)
        self.plant = config.plant.build(robot)
        self.sim = Simulator(robot, config.physics_step,
                             config.initial_position, config.initial_velocity,
                             plant=self.plant,
                             perturbations=config.perturbations,
                             period_steps=self.period_steps)
        self.initial = self.sim.initial_state(config.initial_position,
                                              config.initial_velocity)
        self.perturbations = perturbation_summary(
            robot, self.plant, self.sim.perturbations)
        self.pushes_requested = 0
        #: publish the true state besides the measured one: the simulated
        #: robot is imperfect, or pushes are (or were) scheduled
        self.publish_true = self.sim.imperfect or bool(
            self.sim.pushes.pending)
        self.period_ns = self.period_steps * self.sim.step_ns
        self.checker = CommandChecker(robot)
        self.names = list(robot.joint_names)
        self.clock_period_ns = int(config.clock_period * 1e9)
        self.marker_period_ns = int(config.marker_period * 1e9)

        self.accepted = self.stale = self.clipped_count = self.resets = 0
        self.faults = 0
        self.refused = [0] * len(REFUSAL_KINDS)
        self.last_refusal = ''
        self.last_command: Optional[Command] = None
        self.diverged = False
        self.target = None                  # (stamp ns, point)
        self.next_clock_ns = 0
        self.next_marker_ns = 0
        self.last_publish_wall = -math.inf
        self.waiting_since = now
        self.said_waiting = False
        self.status_wall = (now, self.sim.time_ns)
        self.timing = [0, 0.0, 0.0]         # periods, step s, cycle s
        self.last_status_push = -math.inf
        self.rt_anchor = (now, self.sim.time_ns)
        self.rt_command_ns: Optional[int] = None
        self.said_timeout = False
        self.age_max_ns = 0                 # since the previous status
        self.timeouts = 0

    # -- parameters at run time ---------------------------------------------
    def set_parameter(self, name: str, value, now: float) -> Optional[str]:
        """Apply a writable parameter (sim_parameters); None when taken,
        else why not."""
        c = self.config
        if name == 'clock_period':
            c.clock_period = value
            self.clock_period_ns = int(value * 1e9)
            self.next_clock_ns = min(self.next_clock_ns,
                                     self.sim.time_ns + self.clock_period_ns)
        elif name == 'marker_period':
            c.marker_period = value
            self.marker_period_ns = int(value * 1e9)
            self.next_marker_ns = min(self.next_marker_ns,
                                      self.sim.time_ns + self.marker_period_ns)
        elif name == 'lockstep.resend_period':
            c.resend_period = value
        elif name == 'realtime.real_time_factor':
            c.real_time_factor = value
            self.rt_anchor = (now, self.sim.time_ns)
        elif name == 'realtime.command_timeout':
            c.command_timeout = value
        elif name in ('initial_position', 'initial_velocity'):
            q = value if name == 'initial_position' else self.initial[0]
            dq = value if name == 'initial_velocity' else self.initial[1]
            try:
                self.initial = self.sim.initial_state(q, dq)
            except ValueError as exc:
                return str(exc)
            setattr(c, name, value)
        else:
            return 'not a parameter the simulator applies at run time'
        return None

    @property
    def tick_period(self) -> float:
        """Realtime: wall seconds between pacing ticks."""
        return self.config.publish_period / self.config.real_time_factor

    @property
    def watchdog_period(self) -> float:
        """Lockstep: wall seconds between watchdog calls."""
        return min(0.05, self.config.resend_period)

    # -- commands -------------------------------------------------------------
    def refuse(self, error: CommandError, now: float) -> Decision:
        """Count a refused command (also one that is no JointState)."""
        self.refused[REFUSAL_KINDS.index(error.kind)] += 1
        self.last_refusal = f'{error.kind}: {error}'
        return Decision('refused', error=error,
                        push_status=self._push_due(now))

    def on_command(self, names: Sequence[str], efforts: Sequence[float],
                   stamp_ns: int, now: float) -> Decision:
        """Check an effort command and, in lockstep, step with it."""
        try:
            cmd = self.checker.check(names, efforts)
            if self.lockstep and stamp_ns > self.sim.time_ns:
                raise CommandError('stamp', f'stamped {stamp_ns * 1e-9:.6f} s,'
                                   f' later than the state at '
                                   f'{self.sim.time:.6f} s it would answer')
        except CommandError as exc:
            return self.refuse(exc, now)
        if self.lockstep and stamp_ns < self.sim.time_ns:
            self.stale += 1                 # an answer to an older state
            return Decision('stale')
        self.accepted += 1
        self.last_command = cmd
        d = Decision('accepted', command=cmd)
        if cmd.any_clipped:
            self.clipped_count += 1
            d.push_status = self._push_due(now)
        if self.lockstep:
            if not self.diverged:
                d.diverged = self._advance(cmd.tau)
                d.stepped = not d.diverged
            if d.stepped and self.said_waiting:
                self.said_waiting = False
                d.resumed = True
        else:
            self.rt_command_ns = self.sim.time_ns
            if self.said_timeout:
                self.said_timeout = False
                d.resumed = True
        return d

    def _advance(self, tau) -> str:
        try:
            self.sim.advance(tau, self.period_steps)
        except NonFiniteStateError as exc:
            self.diverged = True
            return str(exc)
        return ''

    def _push_due(self, now: float) -> bool:
        return now - self.last_status_push >= STATUS_PUSH_PERIOD

    def on_target(self, stamp_ns: int, point) -> None:
        self.target = (stamp_ns, point)

    def shown_target(self):
        """The task target to show now, or None (none recent)."""
        if self.target is not None and \
                self.sim.time_ns - self.target[0] <= TARGET_SHOWN_NS:
            return self.target[1]
        return None

    def fault(self) -> None:
        """An unexpected error in the node: the safe state. The held command
        is dropped (realtime: zero torque from the next period; lockstep: the
        plant waits for the next command, as always)."""
        self.faults += 1
        self.last_command = None
        self.rt_command_ns = None

    # -- time -----------------------------------------------------------------
    def on_watchdog(self, now: float) -> Watchdog:
        """Lockstep: resend the waiting state once ``resend_period`` of wall
        time passed since it was last published."""
        w = Watchdog()
        if now - self.last_publish_wall >= self.config.resend_period:
            w.resend = True
            if not self.said_waiting and \
                    now - self.waiting_since > WAIT_REPORT_AFTER:
                self.said_waiting = True
                w.report_wait = True
        return w

    def on_tick(self, now: float) -> Tick:
        """Realtime: advance sim time to the wall clock (see the module
        docstring)."""
        t = Tick()
        if self.diverged:
            return t
        c = self.config
        wall0, sim0 = self.rt_anchor
        target = sim0 + int((now - wall0) * c.real_time_factor * 1e9)
        periods = (target - self.sim.time_ns) // self.period_ns
        if periods <= 0:
            return t
        if periods > MAX_CATCH_UP:      # behind: overloaded or suspended
            t.behind = periods * self.period_ns * 1e-9
            self.rt_anchor = (now, self.sim.time_ns)
            periods = 1
        timeout_ns = c.command_timeout * 1e9
        zeros = np.zeros(self.robot.n)
        for _ in range(periods):
            cmd = self.last_command
            # (a command and its arrival are set and dropped together)
            age = (None if cmd is None
                   else self.sim.time_ns - self.rt_command_ns)
            fresh = age is not None and age <= timeout_ns
            if age is not None:
                self.age_max_ns = max(self.age_max_ns, age)
                if not fresh:
                    self.timeouts += 1
                    if not self.said_timeout:
                        self.said_timeout = True
                        t.timed_out = True
            t.diverged = self._advance(cmd.tau if fresh else zeros)
            if t.diverged:
                return t
            t.periods += 1
        return t

    def publication(self, now: float) -> Publication:
        """The current state is being published: which other topics go too
        (/clock every clock_period, /markers every marker_period of sim
        time)."""
        now_ns = self.sim.time_ns
        clock = now_ns >= self.next_clock_ns
        if clock:
            self.next_clock_ns = now_ns + self.clock_period_ns
        markers = self.marker_period_ns > 0 and now_ns >= self.next_marker_ns
        if markers:
            self.next_marker_ns = now_ns + self.marker_period_ns
        self.last_publish_wall = now
        return Publication(now_ns, clock, markers)

    def stepped(self, now: float) -> None:
        """Lockstep: a new state is out; its wait begins."""
        self.waiting_since = now

    def timed(self, step_s: float, cycle_s: float) -> None:
        """CPU time of one period's work (to the state sent; all of it)."""
        self.timing[0] += 1
        self.timing[1] += step_s
        self.timing[2] += cycle_s

    # -- status ---------------------------------------------------------------
    def status(self, now: float) -> StatusFigures:
        """The /sim/status figures; the rate and timing since the previous
        call."""
        sim = self.sim
        waiting = self.lockstep and not self.diverged
        wall0, sim0 = self.status_wall
        rtf = (sim.time_ns - sim0) * 1e-9 / (now - wall0) if now > wall0 \
            else 0.0
        periods, step_s, cycle_s = self.timing
        self.timing = [0, 0.0, 0.0]
        age_max, self.age_max_ns = self.age_max_ns * 1e-9, 0
        self.status_wall = (now, sim.time_ns)
        self.last_status_push = now
        cmd = self.last_command
        n = self.robot.n
        return StatusFigures(
            time_ns=sim.time_ns, lockstep=self.lockstep, steps=sim.steps,
            physics_step=sim.physics_step,
            publish_period=self.period_ns * 1e-9,
            waiting_for_command=waiting,
            waiting_time=now - self.waiting_since if waiting else 0.0,
            real_time_factor=rtf,
            step_compute_time=step_s / periods if periods else 0.0,
            cycle_compute_time=cycle_s / periods if periods else 0.0,
            commands_accepted=self.accepted, commands_stale=self.stale,
            commands_refused=list(self.refused),
            commands_clipped=self.clipped_count,
            last_refusal=self.last_refusal,
            effort_requested=cmd.requested.tolist() if cmd else [0.0] * n,
            effort=sim.tau.tolist(),
            clipped=cmd.clipped.tolist() if cmd else [False] * n,
            resets=self.resets, faults=self.faults,
            command_age_max=age_max,
            command_timeouts=self.timeouts,
            perturbation_seed=int(sim.perturbations.seed),
            perturbations=self.perturbations_text(),
            pushes_applied=sim.pushes.applied,
            push_impulse=sim.pushes.impulse.tolist(),
            push_torque=sim.push_torque.tolist())

    def perturbations_text(self) -> str:
        """/sim/status ``perturbations``: the start-up summary, and the
        pushes asked for on /sim/push."""
        text = self.perturbations
        if self.pushes_requested:
            asked = f'{self.pushes_requested} pushes requested'
            text = f'{text}; {asked}' if text else asked
        return text

    # -- pushes ---------------------------------------------------------------
    def push(self, joint: str, torque: float, duration: float,
             start_time: float, shape: str) -> Push:
        """Schedule a push (the /sim/push request's fields: joint name, N m,
        s, s of sim time, '' | 'rectangle' | 'gaussian'). A pulse that would
        begin before now begins now (a Gaussian's peak is then
        GAUSSIAN_SPAN durations later). Returns the push scheduled; raises
        ValueError naming the field (nothing scheduled)."""
        if joint not in self.names:
            raise ValueError(f'joint: unknown joint {joint!r} (the joints '
                             f'are {self.names})')
        torque, duration, start_time = (float(torque), float(duration),
                                        float(start_time))
        if not (math.isfinite(torque) and abs(torque) <= PUSH_TORQUE_MAX):
            raise ValueError(f'torque: must be finite and within '
                             f'+-{PUSH_TORQUE_MAX:g} N m, got {torque}')
        if not (math.isfinite(duration)
                and 0.0 < duration <= PUSH_DURATION_MAX):
            raise ValueError(f'duration: must be in (0, '
                             f'{PUSH_DURATION_MAX:g}] s, got {duration}')
        if not (math.isfinite(start_time) and start_time <= 1e9):
            raise ValueError(f'start_time: must be finite and at most 1e9 s '
                             f'of sim time, got {start_time}')
        shape = shape or 'rectangle'
        if shape not in PUSH_SHAPES:
            raise ValueError(f"shape: must be '' or one of "
                             f'{list(PUSH_SHAPES)}, got {shape!r}')
        now = self.sim.time
        lead = 0.0 if shape == 'rectangle' else GAUSSIAN_SPAN * duration
        start = max(start_time, now + lead)
        p = Push(self.names.index(joint), torque, start, duration, shape)
        self.sim.push(p)
        self.pushes_requested += 1
        self.publish_true = True
        return p

    # -- reset ----------------------------------------------------------------
    def reset(self, q, dq, now: float) -> None:
        """Set the state (empty = the initial state); sim time moves on one
        publish period. Raises ValueError (state unchanged) naming the
        problem."""
        q = list(q) if q is not None and len(q) else self.initial[0]
        dq = list(dq) if dq is not None and len(dq) else self.initial[1]
        try:
            self.sim.reset(q, dq, skip_steps=self.period_steps)
        except ValueError as exc:
            raise ValueError(f'{exc} ({self.robot.pattern} has '
                             f'{self.robot.n} joints; empty = initial '
                             f'state)') from None
        self.diverged = False
        self.resets += 1
        self.last_command = None
        self.rt_command_ns = None
        self.rt_anchor = (now, self.sim.time_ns)
