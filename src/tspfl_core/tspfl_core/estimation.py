"""State estimation for the controller: filters of the measured joint
states and the prediction over known delays (plain numpy and numba, no
rclpy).

A real robot's joint states are noisy (encoders, differentiated
velocities) and late (the sensor's and the actuators' delays). The laws
want the true state at the moment their torque takes effect.
:class:`StateEstimator` gives it, once per control period, from the
measurement and the torques the controller commanded:

- ``'none'``: the measurement as it is (the default: a perfect simulator);
- ``'lowpass'``: first-order low-pass filters of the positions and of the
  velocities (with ``use_velocity`` false the velocities are the filtered
  positions differentiated), cut-off ``cutoff`` Hz. Cheap, model-free, but
  it lags: at the upright the lag eats the LQR's margin;
- ``'ekf'``: an extended Kalman filter on the chain's own dynamics. The
  prediction is the period map (RK4 at the physics step of the nominal
  model, the commanded torque held) and its Jacobian by central
  differences; the process noise is white joint acceleration of
  ``process_noise`` rad/s^2 (what model error, friction and torque noise
  look like to the model); the update takes the positions (standard
  deviation ``position_noise`` rad, at least the encoder's step / sqrt(12))
  and, with ``use_velocity``, the velocities (``velocity_noise`` rad/s).
  With ``disturbance`` > 0 (N m/sqrt(s)) the filter also estimates a
  torque per joint that the model misses (a random walk added to the
  torque: friction, mass errors), so that the velocities it makes from
  the positions are not biased by the model's errors.

Delays: a measurement stamped t describes the state at t -
``measurement_delay``, and a command sent at t acts from t +
``actuation_delay`` (both whole control periods). The filter runs on the
delayed time line with the torques that acted then, and its estimate is
predicted forward over both delays with the commands already sent, so the
law computes its torque for the state at the time it will act.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional, Tuple

import numba
import numpy as np

from tspfl_core.chain import chain_params, rk4_step_into, rk4_steps
from tspfl_core.model import Robot

ESTIMATORS = ('none', 'lowpass', 'ekf')
#: central-difference step of the EKF's Jacobian (rad, rad/s)
JACOBIAN_EPS = 1e-6


@numba.njit(cache=True, nogil=True)
def _advance(q, dq, tau, dt, steps, inertia, beta, ggamma, s):
    """q, dq advanced in place by ``steps`` RK4 steps (s: scratch tuple)."""
    k1, k2, k3, k4, qt, vt, sn, cs, L, rhs = s
    for _ in range(steps):
        rk4_step_into(q, dq, tau, dt, inertia, beta, ggamma, k1, k2, k3, k4,
                      qt, vt, sn, cs, L, rhs)


@numba.njit(cache=True, nogil=True)
def period_map_and_jacobian(q, dq, tau, dt, steps, inertia, beta, ggamma,
                            eps, F):
    """(q, dq) after ``steps`` RK4 steps of ``dt`` with tau held (new
    arrays), and the Jacobian of that map by central differences into
    ``F``: (2n, 2n) in x = (q, q'), or (2n, 3n) in (q, q', tau)."""
    n = q.shape[0]
    s = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
         np.empty(n), np.empty(n), np.empty(n), np.empty((n, n)),
         np.empty(n))
    q1, dq1 = q.copy(), dq.copy()
    _advance(q1, dq1, tau, dt, steps, inertia, beta, ggamma, s)
    for j in range(F.shape[1]):
        for sign in (1.0, -1.0):
            qp, dqp, tp = q.copy(), dq.copy(), tau.copy()
            if j < n:
                qp[j] += sign * eps
            elif j < 2 * n:
                dqp[j - n] += sign * eps
            else:
                tp[j - 2 * n] += sign * eps
            _advance(qp, dqp, tp, dt, steps, inertia, beta, ggamma, s)
            w = sign / (2.0 * eps)
            for i in range(n):
                if sign > 0:
                    F[i, j] = qp[i] * w
                    F[n + i, j] = dqp[i] * w
                else:
                    F[i, j] += qp[i] * w
                    F[n + i, j] += dqp[i] * w
    return q1, dq1


@dataclass(frozen=True)
class EstimatorSettings:
    kind: str = 'none'                  # one of ESTIMATORS
    use_velocity: bool = True           # the measured velocities are used
    cutoff: float = 30.0                # Hz, 'lowpass'
    position_noise: float = 1e-3        # rad, 'ekf' measurement std
    velocity_noise: float = 0.1         # rad/s, 'ekf' measurement std
    encoder_counts: int = 0             # counts per turn (0: none)
    process_noise: float = 5.0          # rad/s^2, 'ekf' acceleration std
    disturbance: float = 0.0            # N m/sqrt(s), 'ekf' torque drift
    measurement_delay: float = 0.0      # s, whole control periods
    actuation_delay: float = 0.0        # s, whole control periods

    def validate(self, period: float) -> 'EstimatorSettings':
        if self.kind not in ESTIMATORS:
            raise ValueError(f'estimator.kind: must be one of {ESTIMATORS}, '
                             f'got {self.kind!r}')
        for name, x, lo, hi in (
                ('estimator.cutoff', self.cutoff, 0.0, 1e6),
                ('estimator.position_noise', self.position_noise, 0.0, 1.0),
                ('estimator.velocity_noise', self.velocity_noise, 0.0, 1e3),
                ('estimator.process_noise', self.process_noise, 0.0, 1e6),
                ('estimator.disturbance', self.disturbance, 0.0, 1e6),
                ('estimator.measurement_delay', self.measurement_delay, 0.0,
                 10.0),
                ('estimator.actuation_delay', self.actuation_delay, 0.0,
                 10.0)):
            if not (isinstance(x, (int, float)) and math.isfinite(x)
                    and lo <= x <= hi):
                raise ValueError(f'{name}: must be in [{lo:g}, {hi:g}], got '
                                 f'{x!r}')
        if self.kind == 'lowpass' and self.cutoff <= 0:
            raise ValueError('estimator.cutoff: must be > 0 Hz')
        if self.kind == 'ekf':
            if self.position_noise <= 0 and self.encoder_counts <= 0:
                raise ValueError('estimator.position_noise: must be > 0 rad '
                                 '(the EKF weighs the positions by it)')
            if self.use_velocity and self.velocity_noise <= 0:
                raise ValueError('estimator.velocity_noise: must be > 0 rad/s'
                                 ' when estimator.use_velocity is true')
            if self.process_noise <= 0:
                raise ValueError('estimator.process_noise: must be > 0 '
                                 'rad/s^2')
        c = self.encoder_counts
        if not (isinstance(c, (int, np.integer)) and 0 <= c <= 2 ** 31):
            raise ValueError(f'estimator.encoder_counts: must be an integer '
                             f'in [0, 2^31], got {c!r}')
        for name in ('measurement_delay', 'actuation_delay'):
            d = getattr(self, name)
            k = round(d / period)
            if abs(k * period - d) > 1e-9 + 1e-6 * period:
                raise ValueError(f'estimator.{name}: {d} s is not a whole '
                                 f'multiple of the control period {period} s')
        return self


class StateEstimator:
    """One control period at a time (module docstring): :meth:`update` with
    the measurement, then :meth:`commanded` with the torque sent for it."""

    def __init__(self, robot: Robot, settings: EstimatorSettings,
                 period: float, physics_step: float):
        self.s = settings.validate(period)
        self.robot, self.n = robot, robot.n
        self.period = float(period)
        self.physics_step = float(physics_step)
        self.substeps = max(1, int(round(period / physics_step)))
        self.chain = chain_params(robot)
        self.lag_m = int(round(settings.measurement_delay / period))
        self.lag_a = int(round(settings.actuation_delay / period))
        n = self.n
        # sent commands, newest last: the last lag_m + lag_a + 1 of them
        self.sent: deque = deque(maxlen=self.lag_m + self.lag_a + 1)
        # the filter's state: (q, q') and, with a disturbance, a torque d
        # per joint that the model misses (a random walk, added to tau)
        self.with_d = settings.kind == 'ekf' and settings.disturbance > 0
        dim = 3 * n if self.with_d else 2 * n
        self.dim = dim
        self.F = np.empty((2 * n, dim))
        h = self.period
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * settings.cutoff * h)
        # process noise of white acceleration over one period, per joint
        a2 = settings.process_noise ** 2
        G = np.array([[h ** 4 / 4, h ** 3 / 2], [h ** 3 / 2, h ** 2]]) * a2
        self.Qp = np.zeros((dim, dim))
        for i in range(n):
            self.Qp[np.ix_([i, n + i], [i, n + i])] = G
        if self.with_d:
            self.Qp[2 * n:, 2 * n:] = np.eye(n) * settings.disturbance ** 2 * h
        step = (2 * math.pi / settings.encoder_counts
                if settings.encoder_counts else 0.0)
        r_q = max(settings.position_noise ** 2, step ** 2 / 12.0)
        rows = 2 * n if settings.use_velocity else n
        self.H = np.eye(rows, dim)
        self.R = np.diag(([r_q] * n + [settings.velocity_noise ** 2] * n)
                         [:rows])
        self.reset()

    def reset(self) -> None:
        """Forget the past (a new time line): the next measurement starts
        the estimate."""
        self.x: Optional[np.ndarray] = None     # on the delayed time line
        self.P: Optional[np.ndarray] = None
        self.q_prev: Optional[np.ndarray] = None
        self.sent.clear()
        self.estimate: Optional[Tuple[np.ndarray, np.ndarray]] = None

    def _sent(self, ago: int) -> np.ndarray:
        """The command sent ``ago`` periods before the current one (1: the
        latest), zero before the first."""
        return self.sent[-ago] if ago <= len(self.sent) else \
            np.zeros(self.n)

    def _step(self, x, tau, F=None):
        """The state one period on with the torque ``tau`` (plus the
        disturbance, when estimated); ``F`` (2n, dim) gets the Jacobian of
        (q, q') in the filter's state."""
        c = self.chain
        n = self.n
        d = x[2 * n:]
        if d.size:
            tau = tau + d
        if F is None:
            q, dq = rk4_steps(c, x[:n], x[n:2 * n], tau, self.physics_step,
                              self.substeps)
        else:
            q, dq = period_map_and_jacobian(
                x[:n].copy(), x[n:2 * n].copy(),
                np.ascontiguousarray(tau, float), self.physics_step,
                self.substeps, c.inertia, c.beta, c.ggamma, JACOBIAN_EPS, F)
        return np.concatenate((q, dq, d))

    def update(self, q, dq) -> Tuple[np.ndarray, np.ndarray]:
        """The measurement of this period in, the estimate of the state
        when this period's command acts out (q, dq)."""
        s, n = self.s, self.n
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if s.kind == 'none':
            x = np.concatenate((q, dq))
        elif s.kind == 'lowpass':
            x = self._lowpass(q, dq)
        else:
            x = self._ekf(q, dq)
        # Forward over both delays: over the i-th period from the delayed
        # time (now - lag_m) to when this command acts (now + lag_a) the
        # command sent lag_m + lag_a - i periods ago acts: all already sent.
        lags = self.lag_m + self.lag_a
        for i in range(lags):
            x = self._step(x, self._sent(lags - i))
        self.estimate = (x[:n].copy(), x[n:2 * n].copy())
        return self.estimate

    def commanded(self, tau) -> None:
        """The torque (n,) sent for the latest update."""
        self.sent.append(np.array(tau, dtype=float))

    def _lowpass(self, q, dq):
        a = self.alpha
        if not self.s.use_velocity:
            dq = (np.zeros(self.n) if self.q_prev is None
                  else (q - self.q_prev) / self.period)
            self.q_prev = q
        x = np.concatenate((q, dq))
        if self.x is None:
            self.x = x
        else:
            self.x = self.x + a * (x - self.x)
        return self.x.copy()

    def _ekf(self, q, dq):
        n, dim = self.n, self.dim
        z = np.concatenate((q, dq)) if self.s.use_velocity else q
        if self.x is None:
            x = np.zeros(dim)
            x[:n] = q
            # unmeasured velocities: 1 rad/s to begin with; the disturbance
            # as large as one second of its drift
            p0 = np.ones(dim)
            p0[:n] = np.diag(self.R)[:n]
            if self.s.use_velocity:
                x[n:2 * n] = dq
                p0[n:2 * n] = np.diag(self.R)[n:]
            p0[2 * n:] = self.s.disturbance ** 2
            P = np.diag(p0)
        else:
            # over the period that ended at the measurement's own time the
            # command sent lag_m + lag_a + 1 periods ago acted
            x = self._step(self.x, self._sent(self.lag_m + self.lag_a + 1),
                           self.F)
            F = np.eye(dim)
            F[:2 * n] = self.F
            P = F @ self.P @ F.T + self.Qp
        H, R = self.H, self.R
        S = H @ P @ H.T + R
        Kg = np.linalg.solve(S, H @ P).T
        x = x + Kg @ (z - H @ x)
        IKH = np.eye(dim) - Kg @ H
        P = IKH @ P @ IKH.T + Kg @ R @ Kg.T
        self.x, self.P = x, 0.5 * (P + P.T)
        return self.x.copy()

    @property
    def disturbance(self) -> np.ndarray:
        """The estimated torque (n,) N m the model misses (zeros without
        it)."""
        if self.with_d and self.x is not None:
            return self.x[2 * self.n:].copy()
        return np.zeros(self.n)
