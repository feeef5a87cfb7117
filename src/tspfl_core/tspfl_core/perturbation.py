"""What makes the simulated robot imperfect: its sensors, its actuators and
pushes from outside (plain numpy, no rclpy). Everything is off by default.

Each publish period of the simulator runs, in this order:

1. **actuation** (:class:`Actuator`): the accepted command, ``delay`` s
   late (whole publish periods; zero torque until the first one arrives),
   goes through the torque response ``tau = tau_prev + response (tau_cmd -
   tau_prev)`` (RealAIGym's, once per period), then a first-order lag of
   ``time_constant`` s per physics step, then Gaussian torque noise
   (``torque_noise`` N m, drawn once per period), and is clipped to the
   limits; passive joints get exactly 0;
2. **pushes** (:class:`Pushes`): external torque pulses on any joint,
   passive ones included, evaluated at the middle of each physics step
   (so a rectangle whose edges fall on physics steps covers exactly its
   steps, and a Gaussian's impulse is its integral by the midpoint rule);
3. the **plant** (``tspfl_core.plant``) integrates the physics steps;
4. **measurement** (:class:`Sensor`): the true state ``delay`` s ago
   (whole publish periods), positions through an encoder of
   ``encoder_counts`` per turn (rounded to the nearest count) plus Gaussian
   ``position_noise``; velocities either the true ones plus Gaussian
   ``velocity_noise`` (``velocity_source`` 'sensor') or the measured
   positions differentiated over the publish period, as a motor driver
   without a velocity sensor gives them ('differentiated', plus the same
   noise if set).

Random draws come from one ``numpy.random.SeedSequence(seed)`` split into
independent streams for the sensor, the actuator and the random pushes, so
switching one on does not change another's draws and a run repeats
exactly for the same seed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

VELOCITY_SOURCES = ('sensor', 'differentiated')
PUSH_SHAPES = ('rectangle', 'gaussian')
#: a Gaussian pulse is applied over this many widths either side of its
#: centre (its impulse is then amplitude * width * sqrt(2 pi) to 1e-6)
GAUSSIAN_SPAN = 5.0


def _check(name: str, value, low: float, high: float = math.inf) -> float:
    x = float(value)
    if not (math.isfinite(x) and low <= x <= high):
        raise ValueError(f'{name}: must be in [{low:g}, {high:g}], got '
                         f'{value!r}')
    return x


def delay_periods(name: str, delay: float, period: float) -> int:
    """A delay (s) as whole publish periods; refuses one that is not."""
    _check(name, delay, 0.0, 10.0)
    k = round(delay / period)
    if abs(k * period - delay) > 1e-9 + 1e-6 * period:
        raise ValueError(f'{name}: {delay} s is not a whole multiple of the '
                         f'publish period {period} s')
    return int(k)


# --- settings ---------------------------------------------------------------

@dataclass(frozen=True)
class SensorSettings:
    position_noise: float = 0.0     # rad, standard deviation
    velocity_noise: float = 0.0     # rad/s, standard deviation
    encoder_counts: int = 0         # counts per turn; 0: exact positions
    velocity_source: str = 'sensor'  # one of VELOCITY_SOURCES
    delay: float = 0.0              # s, a whole number of publish periods

    def validate(self) -> 'SensorSettings':
        _check('sensor.position_noise', self.position_noise, 0.0, 1.0)
        _check('sensor.velocity_noise', self.velocity_noise, 0.0, 100.0)
        c = self.encoder_counts
        if not (isinstance(c, (int, np.integer)) and 0 <= c <= 2 ** 31):
            raise ValueError(f'sensor.encoder_counts: must be an integer in '
                             f'[0, 2^31] (0: exact), got {c!r}')
        if c and c < 4:
            raise ValueError(f'sensor.encoder_counts: {c} counts per turn is '
                             f'no encoder (need >= 4, or 0 for exact)')
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f'sensor.velocity_source: must be one of '
                             f'{VELOCITY_SOURCES}, got '
                             f'{self.velocity_source!r}')
        _check('sensor.delay', self.delay, 0.0, 10.0)
        return self

    @property
    def exact(self) -> bool:
        return (self.position_noise == 0 and self.velocity_noise == 0
                and self.encoder_counts == 0 and self.delay == 0
                and self.velocity_source == 'sensor')


@dataclass(frozen=True)
class ActuatorSettings:
    torque_noise: float = 0.0       # N m, standard deviation per period
    response: float = 1.0           # RealAIGym's k, per publish period
    time_constant: float = 0.0      # s, first-order lag; 0: none
    delay: float = 0.0              # s, a whole number of publish periods

    def validate(self) -> 'ActuatorSettings':
        _check('actuator.torque_noise', self.torque_noise, 0.0, 1000.0)
        r = _check('actuator.response', self.response, 0.0, 2.0)
        if r == 0.0:
            raise ValueError('actuator.response: must be > 0 (0 would never '
                             'apply a command)')
        _check('actuator.time_constant', self.time_constant, 0.0, 10.0)
        _check('actuator.delay', self.delay, 0.0, 10.0)
        return self

    @property
    def exact(self) -> bool:
        return (self.torque_noise == 0 and self.response == 1.0
                and self.time_constant == 0 and self.delay == 0)


@dataclass(frozen=True)
class Push:
    """A torque pulse on joint ``joint`` (index): ``amplitude`` N m from
    ``start`` s of sim time for ``duration`` s ('rectangle'), or a Gaussian
    bump centred at ``start`` with standard deviation ``duration``
    ('gaussian')."""
    joint: int
    amplitude: float
    start: float
    duration: float
    shape: str = 'rectangle'

    def check(self, n: int, name: str = 'push') -> 'Push':
        if not (isinstance(self.joint, (int, np.integer))
                and 0 <= self.joint < n):
            raise ValueError(f'{name}: joint {self.joint!r} is not one of the '
                             f'{n} joints')
        _check(f'{name}: amplitude (N m)', self.amplitude, -1000.0, 1000.0)
        _check(f'{name}: start (s)', self.start, -1e9, 1e9)
        d = _check(f'{name}: duration (s)', self.duration, 0.0, 60.0)
        if d == 0.0:
            raise ValueError(f'{name}: duration must be > 0 s')
        if self.shape not in PUSH_SHAPES:
            raise ValueError(f'{name}: shape must be one of {PUSH_SHAPES}, '
                             f'got {self.shape!r}')
        return self

    @property
    def end(self) -> float:
        if self.shape == 'rectangle':
            return self.start + self.duration
        return self.start + GAUSSIAN_SPAN * self.duration

    @property
    def begin(self) -> float:
        if self.shape == 'rectangle':
            return self.start
        return self.start - GAUSSIAN_SPAN * self.duration

    def torque(self, t: float) -> float:
        if not self.begin <= t < self.end:
            return 0.0
        if self.shape == 'rectangle':
            return self.amplitude
        z = (t - self.start) / self.duration
        return self.amplitude * math.exp(-0.5 * z * z)

    @property
    def impulse(self) -> float:
        """N m s, the pulse's integral."""
        if self.shape == 'rectangle':
            return self.amplitude * self.duration
        return self.amplitude * self.duration * math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class RandomPushes:
    """``count`` Gaussian pulses at uniform random times in [start, end) s,
    each on a joint drawn uniformly from ``joints`` (empty: all), with an
    amplitude drawn uniformly from +-[amplitude_min, amplitude_max] N m and
    a width (standard deviation) drawn uniformly from [width_min,
    width_max] s."""
    count: int = 0
    start: float = 0.0
    end: float = 10.0
    amplitude_min: float = 0.0
    amplitude_max: float = 0.0
    width_min: float = 0.01
    width_max: float = 0.01
    joints: Tuple[int, ...] = ()

    def validate(self, n: int) -> 'RandomPushes':
        c = self.count
        if not (isinstance(c, (int, np.integer)) and 0 <= c <= 10_000):
            raise ValueError(f'pushes.random_count: must be an integer in '
                             f'[0, 10000], got {c!r}')
        a = _check('pushes.random_start', self.start, 0.0, 1e9)
        b = _check('pushes.random_end', self.end, 0.0, 1e9)
        if c and b <= a:
            raise ValueError(f'pushes.random_end: {b} s must be later than '
                             f'pushes.random_start {a} s')
        lo = _check('pushes.random_amplitude_min', self.amplitude_min, 0.0,
                    1000.0)
        hi = _check('pushes.random_amplitude_max', self.amplitude_max, 0.0,
                    1000.0)
        if hi < lo:
            raise ValueError(f'pushes.random_amplitude_max: {hi} N m is below '
                             f'pushes.random_amplitude_min {lo} N m')
        wl = _check('pushes.random_width_min', self.width_min, 1e-4, 10.0)
        wh = _check('pushes.random_width_max', self.width_max, 1e-4, 10.0)
        if wh < wl:
            raise ValueError(f'pushes.random_width_max: {wh} s is below '
                             f'pushes.random_width_min {wl} s')
        for j in self.joints:
            if not (isinstance(j, (int, np.integer)) and 0 <= j < n):
                raise ValueError(f'pushes.random_joints: {j!r} is not a joint'
                                 f' index of the {n} joints')
        return self

    def draw(self, rng: np.random.Generator, n: int) -> List[Push]:
        joints = list(self.joints) or list(range(n))
        out = []
        for _ in range(self.count):
            t = rng.uniform(self.start, self.end)
            j = int(joints[rng.integers(len(joints))])
            amp = rng.uniform(self.amplitude_min, self.amplitude_max) * \
                (1.0 if rng.random() < 0.5 else -1.0)
            width = rng.uniform(self.width_min, self.width_max)
            out.append(Push(j, float(amp), float(t), float(width),
                            'gaussian'))
        return sorted(out, key=lambda p: p.start)


@dataclass(frozen=True)
class Perturbations:
    """Everything that makes the simulated robot imperfect (the plant's own
    parameters are ``tspfl_core.plant.Plant``)."""
    seed: int = 0
    sensor: SensorSettings = field(default_factory=SensorSettings)
    actuator: ActuatorSettings = field(default_factory=ActuatorSettings)
    random_pushes: RandomPushes = field(default_factory=RandomPushes)

    def validate(self, n: int) -> 'Perturbations':
        s = self.seed
        if not (isinstance(s, (int, np.integer)) and 0 <= s < 2 ** 63):
            raise ValueError(f'perturbation.seed: must be an integer >= 0, '
                             f'got {s!r}')
        self.sensor.validate()
        self.actuator.validate()
        self.random_pushes.validate(n)
        return self

    @property
    def exact(self) -> bool:
        return (self.sensor.exact and self.actuator.exact
                and self.random_pushes.count == 0)

    def streams(self):
        """Independent generators (sensor, actuator, pushes)."""
        seq = np.random.SeedSequence(int(self.seed))
        return tuple(np.random.default_rng(s) for s in seq.spawn(3))


# --- the pipelines -----------------------------------------------------------

class Sensor:
    """The measurement of the true state, once per publish period (module
    docstring, step 4)."""

    def __init__(self, settings: SensorSettings, n: int, period: float,
                 rng: np.random.Generator):
        self.s = settings.validate()
        self.n, self.period, self.rng = n, float(period), rng
        self.lag = delay_periods('sensor.delay', settings.delay, period)
        self.step = (2.0 * math.pi / settings.encoder_counts
                     if settings.encoder_counts else 0.0)
        self.history: deque = deque(maxlen=self.lag + 1)
        self.q_prev: Optional[np.ndarray] = None

    def restart(self, q, dq) -> Tuple[np.ndarray, np.ndarray]:
        """A new time line (start or reset) at the true state (q, dq): the
        delay line is filled with it; returns its measurement."""
        self.history.clear()
        self.q_prev = None
        for _ in range(self.lag + 1):
            self.history.append((np.array(q, float), np.array(dq, float)))
        return self.measure(q, dq, fresh=False)

    def measure(self, q, dq, fresh: bool = True
                ) -> Tuple[np.ndarray, np.ndarray]:
        """The true state of this period in, the measurement out."""
        if fresh:
            self.history.append((np.array(q, float), np.array(dq, float)))
        q, dq = self.history[0]
        s, rng, n = self.s, self.rng, self.n
        qm = q.copy()
        if self.step:
            qm = np.round(qm / self.step) * self.step
        if s.position_noise:
            qm = qm + rng.normal(0.0, s.position_noise, n)
        if s.velocity_source == 'differentiated':
            prev = self.q_prev if self.q_prev is not None else qm
            dqm = (qm - prev) / self.period
        else:
            dqm = dq.copy()
        if s.velocity_noise:
            dqm = dqm + rng.normal(0.0, s.velocity_noise, n)
        self.q_prev = qm
        return qm, dqm


class Actuator:
    """From the accepted command to the torque the motors apply (module
    docstring, step 1)."""

    def __init__(self, settings: ActuatorSettings, limits: np.ndarray,
                 period: float, physics_step: float,
                 rng: np.random.Generator):
        self.s = settings.validate()
        self.limits = np.asarray(limits, dtype=float)   # (n,), 0 passive
        self.active = self.limits > 0
        self.rng = rng
        self.lag = delay_periods('actuator.delay', settings.delay, period)
        self.alpha = (1.0 - math.exp(-physics_step / settings.time_constant)
                      if settings.time_constant > 0 else 1.0)
        self.restart()

    def restart(self) -> None:
        n = self.limits.size
        self.queue: deque = deque([np.zeros(n)] * self.lag)
        self.target = np.zeros(n)       # after the response factor
        self.motor = np.zeros(n)        # after the lag

    def period_torques(self, tau_cmd, steps: int) -> np.ndarray:
        """(steps, n): the torque over each physics step of this period,
        for the command given now."""
        s = self.s
        self.queue.append(np.array(tau_cmd, dtype=float))
        cmd = self.queue.popleft()
        # (k = 1 and no lag pass the command exactly, not to round-off)
        self.target = (cmd if s.response == 1.0 else
                       self.target + s.response * (cmd - self.target))
        noise = (self.rng.normal(0.0, s.torque_noise, self.limits.size)
                 if s.torque_noise else 0.0)
        out = np.empty((steps, self.limits.size))
        for k in range(steps):
            self.motor = (self.target if self.alpha == 1.0 else
                          self.motor + self.alpha * (self.target - self.motor))
            out[k] = self.motor + noise
        out = np.clip(out, -self.limits, self.limits)
        out[:, ~self.active] = 0.0
        return out


class Pushes:
    """The pushes to apply: the random profile's and those asked for while
    running (``add``), by sim time."""

    def __init__(self, n: int, random_pushes: Sequence[Push] = ()):
        self.n = n
        self.pending: List[Push] = sorted(random_pushes,
                                          key=lambda p: p.begin)
        self.active: List[Push] = []
        self.applied = 0                # pulses begun
        self.impulse = np.zeros(n)      # N m s applied so far, per joint
        self.last: Optional[Push] = None

    def add(self, push: Push) -> None:
        push.check(self.n)
        self.pending.append(push)
        self.pending.sort(key=lambda p: p.begin)

    def torque(self, t: float, dt: float) -> Optional[np.ndarray]:
        """(n,) N m over the physics step [t, t + dt), or None (no push)."""
        while self.pending and self.pending[0].begin < t + dt:
            p = self.pending.pop(0)
            if p.end <= t:              # asked for a time already past
                continue
            self.active.append(p)
            self.applied += 1
            self.last = p
        if not self.active:
            return None
        tau = np.zeros(self.n)
        mid = t + 0.5 * dt              # (edges on steps: no rounding)
        for p in self.active:
            tau[p.joint] += p.torque(mid)
        self.active = [p for p in self.active if p.end > t + dt]
        self.impulse += tau * dt
        return tau

    @property
    def next_start(self) -> float:
        return self.pending[0].begin if self.pending else math.inf
