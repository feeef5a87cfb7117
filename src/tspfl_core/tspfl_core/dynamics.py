"""Full underactuated dynamics of a :class:`~tspfl_core.model.Robot`, by Pinocchio.

    M(q) q'' + h(q, q') + phi(q) = tau,      tau[passive] = 0

split by actuation into the passive rows (eq. 1) and the actuated rows
(eq. 2) of the paper (docs/design.md), for any pattern of passive joints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import pinocchio as pin

from tspfl_core.model import Robot


class NonFiniteStateError(ValueError):
    """A state or input holds NaN or inf."""


def _checked(name: str, x, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f'{name}: expected shape ({n},), got {x.shape}')
    # NaN and inf always make the sum non-finite, so a finite sum proves
    # every entry finite; only a non-finite one (NaN/inf, or an overflow of
    # values near 1e308) needs the elementwise test. (Fast: this runs on
    # every law evaluation; Python's sum over tolist() is ~4x cheaper than
    # ndarray.sum() at these sizes.)
    if not math.isfinite(sum(x.tolist())) and not np.isfinite(x).all():
        raise NonFiniteStateError(f'{name}: holds NaN or inf: {x}')
    return x


def check_state(robot: Robot, q, dq=None, tau=None):
    """Return q, dq (and tau) as float arrays; refuse wrong sizes or NaN/inf."""
    n = robot.n
    out = [_checked('q', q, n)]
    if dq is not None:
        out.append(_checked('dq', dq, n))
    if tau is not None:
        out.append(_checked('tau', tau, n))
    return out


@dataclass(frozen=True)
class SplitDynamics:
    """M (n x n), h = C(q, q') q' (n,), phi = gravity (n,), and their blocks.

    Index 1 is passive (P), 2 is actuated (A), as in eq. (1) and (2).
    """
    M: np.ndarray
    h: np.ndarray
    phi: np.ndarray
    passive: np.ndarray
    actuated: np.ndarray

    def _block(self, rows, cols):
        return self.M[np.ix_(rows, cols)]

    @property
    def M11(self):
        return self._block(self.passive, self.passive)

    @property
    def M12(self):
        return self._block(self.passive, self.actuated)

    @property
    def M21(self):
        return self._block(self.actuated, self.passive)

    @property
    def M22(self):
        return self._block(self.actuated, self.actuated)

    @property
    def h1(self):
        return self.h[self.passive]

    @property
    def h2(self):
        return self.h[self.actuated]

    @property
    def phi1(self):
        return self.phi[self.passive]

    @property
    def phi2(self):
        return self.phi[self.actuated]


def split_dynamics(robot: Robot, q, dq) -> SplitDynamics:
    q, dq = check_state(robot, q, dq)
    model, data = robot.model, robot.data
    M = pin.crba(model, data, q).copy()
    # pin.crba from Python returns the symmetrized matrix; make sure anyway
    # (the C++ algorithm fills only the upper triangle: pinocchio#1298).
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(model, data, q, dq).copy()
    phi = pin.computeGeneralizedGravity(model, data, q).copy()
    return SplitDynamics(M, nle - phi, phi, robot.passive, robot.actuated)


def forward_dynamics(robot: Robot, q, dq, tau) -> np.ndarray:
    """q'' for the full joint torque tau (n,), by Pinocchio's ABA.

    Raises if tau is non-zero on a passive joint: an underactuated model must
    never be driven there.
    """
    q, dq, tau = check_state(robot, q, dq, tau)
    if np.any(tau[robot.passive] != 0.0):
        raise ValueError(f'tau: non-zero torque on passive joint(s) '
                         f'{robot.passive.tolist()}: {tau[robot.passive]}')
    return pin.aba(robot.model, robot.data, q, dq, tau).copy()


def rk4_step(robot: Robot, q, dq, tau, dt: float):
    """One classical 4th-order Runge-Kutta step with tau held (zero-order hold).

    Returns (q, dq) after dt seconds. (Written out: the stage slopes of q are
    the stage velocities, so each stage is one pin.aba call and two updates;
    this runs twice per control period in the simulator.)
    """
    model, data, aba = robot.model, robot.data, pin.aba
    h = 0.5 * dt
    a1 = aba(model, data, q, dq, tau)
    v2 = dq + h * a1
    a2 = aba(model, data, q + h * dq, v2, tau)
    v3 = dq + h * a2
    a3 = aba(model, data, q + h * v2, v3, tau)
    v4 = dq + dt * a3
    a4 = aba(model, data, q + dt * v3, v4, tau)
    s = dt / 6.0
    return (q + s * (dq + 2 * v2 + 2 * v3 + v4),
            dq + s * (a1 + 2 * a2 + 2 * a3 + a4))


@dataclass
class Tape:
    """A simulated run: times (k,), q (k, n), dq (k, n), tau (k, n).

    ``tau[i]`` is the torque applied from ``t[i]`` to ``t[i+1]`` (the last row
    repeats the last applied torque).
    """
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray


def simulate(robot: Robot, q0, dq0, *, duration: float, dt: float = 1e-3,
             torque: Optional[Callable[[float, np.ndarray, np.ndarray],
                                       np.ndarray]] = None) -> Tape:
    """Integrate the full dynamics with RK4 at a fixed step ``dt`` (s).

    ``torque(t, q, dq)`` returns the (l,) actuated torques, evaluated once per
    step and held over it (as a digital controller would); None = unactuated.
    """
    q, dq = check_state(robot, q0, dq0)
    steps = int(round(duration / dt))
    t = np.arange(steps + 1) * dt
    Q = np.empty((steps + 1, robot.n))
    V = np.empty_like(Q)
    T = np.zeros_like(Q)
    Q[0], V[0] = q, dq
    for k in range(steps):
        tau = np.zeros(robot.n)
        if torque is not None:
            tau = robot.full_torque(torque(t[k], q, dq))
        T[k] = tau
        q, dq = rk4_step(robot, q, dq, tau, dt)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise NonFiniteStateError(f'simulation diverged at t={t[k]:.3f} s')
        Q[k + 1], V[k + 1] = q, dq
    T[-1] = T[-2] if steps else 0.0
    return Tape(t, Q, V, T)


def kinetic_energy(robot: Robot, q, dq) -> float:
    q, dq = check_state(robot, q, dq)
    return float(pin.computeKineticEnergy(robot.model, robot.data, q, dq))


def potential_energy(robot: Robot, q) -> float:
    """Gravity potential (J), zero with every COM at the pivot's height."""
    q, = check_state(robot, q)
    return float(pin.computePotentialEnergy(robot.model, robot.data, q))


def total_energy(robot: Robot, q, dq) -> float:
    return kinetic_energy(robot, q, dq) + potential_energy(robot, q)


def upright_energy(robot: Robot) -> float:
    """Total energy of the chain at rest upright and straight (the goal)."""
    q, dq = robot.upright_state()
    return total_energy(robot, q, dq)


def center_of_mass(robot: Robot, q, dq):
    """Chain COM position and velocity in the world frame, (3,) each (m, m/s)."""
    q, dq = check_state(robot, q, dq)
    pin.centerOfMass(robot.model, robot.data, q, dq)
    return robot.data.com[0].copy(), robot.data.vcom[0].copy()
