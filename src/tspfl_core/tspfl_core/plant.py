"""A plant that is not the model: its own link parameters, joint friction
and motor inertia (plain numpy and numba, no rclpy).

The planner and the controller keep the nominal :class:`~tspfl_core.model.
Robot`; the simulator can integrate another one. In relative joint
coordinates the plant is

    (M(q) + M_motor) q'' + h(q, q') + phi(q) = tau - f(q'),
    f_i(q')  = b_i q_i' + c_i (2 / pi) atan(q_i' / v_c),

with M, h, phi of the plant's own links (``tspfl_core.chain``'s closed
form), ``M_motor`` a constant symmetric matrix (the reflected inertia of the
motors: ``diag(motor_inertia)`` unless given whole), ``b`` the viscous and
``c`` the Coulomb friction per joint. The Coulomb term is smoothed over
``v_c`` (rad/s) so that RK4 can integrate it; it reaches 0.5 c at q' = v_c
and c as |q'| grows. (RealAIGym's ``cf atan(100 q')`` is c = cf pi / 2,
v_c = 0.01.) The tests hold it to Pinocchio's ``aba`` with
``model.armature`` and the friction torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numba
import numpy as np

from tspfl_core.chain import (ChainParams, chain_params, cholesky_solve_into,
                              dynamics_into)
from tspfl_core.model import Robot

#: rad/s, the Coulomb term's default smoothing velocity
COULOMB_VELOCITY = 0.01


@numba.njit(cache=True, nogil=True)
def plant_accel_into(q, dq, tau, inertia, beta, ggamma, motor, viscous,
                     coulomb, v_c, out, M, sn, cs, om):
    """q'' of the plant (module docstring) into ``out``; M (n, n), sn, cs,
    om (n,) are scratch."""
    n = q.shape[0]
    dynamics_into(q, dq, inertia, beta, ggamma, M, out, sn, cs, om)
    for i in range(n):
        f = viscous[i] * dq[i]
        if coulomb[i] != 0.0:
            f += coulomb[i] * (2.0 / np.pi) * np.arctan(dq[i] / v_c)
        out[i] = tau[i] - f - out[i]
        for j in range(i + 1):
            M[i, j] += motor[i, j]
    cholesky_solve_into(M, out)


@numba.njit(cache=True, nogil=True)
def _plant_rk4(q, dq, tau, dt, steps, inertia, beta, ggamma, motor, viscous,
               coulomb, v_c):
    n = q.shape[0]
    V = np.empty((4, n))
    K = np.empty((4, n))
    qt, vt = np.empty(n), np.empty(n)
    M = np.empty((n, n))
    sn, cs, om = np.empty(n), np.empty(n), np.empty(n)
    for _ in range(steps):
        for s in range(4):
            c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
            for i in range(n):
                qt[i] = q[i] + c * dt * (V[s - 1, i] if s else 0.0)
                vt[i] = dq[i] + c * dt * (K[s - 1, i] if s else 0.0)
                V[s, i] = vt[i]
            plant_accel_into(qt, vt, tau, inertia, beta, ggamma, motor,
                             viscous, coulomb, v_c, K[s], M, sn, cs, om)
        for i in range(n):
            q[i] += dt / 6.0 * (V[0, i] + 2.0 * V[1, i] + 2.0 * V[2, i]
                                + V[3, i])
            dq[i] += dt / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i]
                                 + K[3, i])


def _per_joint(name: str, value, n: int, *, low: float = 0.0) -> np.ndarray:
    """One value for every joint or one per joint, each finite and >= low."""
    x = np.atleast_1d(np.asarray(value, dtype=float))
    if x.size == 1:
        x = np.full(n, float(x[0]))
    if x.shape != (n,):
        raise ValueError(f'{name}: need 1 or {n} values, got {x.size}')
    if not np.all(np.isfinite(x)) or np.any(x < low):
        raise ValueError(f'{name}: every value must be finite and >= {low:g}'
                         f', got {x.tolist()}')
    return x


@dataclass(frozen=True)
class Plant:
    """The simulated robot: ``links`` (its own link parameters; may differ
    from the robot the controller is given) and the joint terms of the
    module docstring. Build with :meth:`make`."""
    links: Robot
    chain: ChainParams
    motor: np.ndarray            # (n, n) kg m^2, added to M
    viscous: np.ndarray          # (n,) N m s/rad
    coulomb: np.ndarray          # (n,) N m
    coulomb_velocity: float      # rad/s

    @classmethod
    def make(cls, links: Robot, *, viscous=0.0, coulomb=0.0,
             coulomb_velocity: float = COULOMB_VELOCITY, motor_inertia=0.0,
             motor_matrix=None, names=('plant.viscous_friction',
                                       'plant.coulomb_friction',
                                       'plant.coulomb_velocity',
                                       'plant.motor_inertia')) -> 'Plant':
        """Checks every value (ValueError naming it, by ``names``).
        ``motor_matrix`` (n, n), when given, replaces diag(motor_inertia)."""
        n = links.n
        vis = _per_joint(names[0], viscous, n)
        cou = _per_joint(names[1], coulomb, n)
        if not (math.isfinite(coulomb_velocity) and coulomb_velocity > 0):
            raise ValueError(f'{names[2]}: must be finite and > 0 rad/s, got '
                             f'{coulomb_velocity}')
        if motor_matrix is None:
            motor = np.diag(_per_joint(names[3], motor_inertia, n))
        else:
            motor = np.array(motor_matrix, dtype=float)
            if motor.shape != (n, n) or not np.all(np.isfinite(motor)) or \
                    not np.allclose(motor, motor.T) or \
                    np.linalg.eigvalsh(motor).min() < -1e-12:
                raise ValueError(f'{names[3]}: need a finite symmetric '
                                 f'positive semi-definite ({n}, {n}) matrix')
        return cls(links=links, chain=chain_params(links), motor=motor,
                   viscous=vis, coulomb=cou,
                   coulomb_velocity=float(coulomb_velocity))

    @property
    def nominal(self) -> bool:
        """No friction and no motor inertia (the links may still differ)."""
        return not (self.viscous.any() or self.coulomb.any()
                    or self.motor.any())

    def friction(self, dq) -> np.ndarray:
        """f(q') (n,), N m: the torque friction takes off each joint."""
        dq = np.asarray(dq, dtype=float)
        return self.viscous * dq + self.coulomb * (2.0 / np.pi) * \
            np.arctan(dq / self.coulomb_velocity)

    def steps(self, q, dq, tau, dt: float, steps: int = 1):
        """(q, dq) after ``steps`` RK4 steps of ``dt`` s with tau (n,) held
        (new arrays)."""
        q = np.array(q, dtype=float)
        dq = np.array(dq, dtype=float)
        c = self.chain
        _plant_rk4(q, dq, np.ascontiguousarray(tau, dtype=float), float(dt),
                   int(steps), c.inertia, c.beta, c.ggamma, self.motor,
                   self.viscous, self.coulomb, self.coulomb_velocity)
        return q, dq


def plant_links(robot: Robot, *, mass: Optional[Sequence[float]] = None,
                length: Optional[Sequence[float]] = None,
                com_distance: Optional[Sequence[float]] = None,
                inertia: Optional[Sequence[float]] = None,
                prefix: str = 'plant.') -> Robot:
    """``robot`` with the link parameters given replaced (None or empty:
    the robot's own; one value: for every link); the torque limits and
    joint names stay. Refuses bad values with a ValueError naming
    ``prefix`` + the field."""
    from tspfl_core.model import ModelSpecError
    s = robot.spec
    values = {}
    for name, given, own in (('mass', mass, s.masses),
                             ('length', length, s.lengths),
                             ('com_distance', com_distance, s.com_distances),
                             ('inertia', inertia, s.inertias)):
        if given is not None and np.isscalar(given):
            given = [given]
        if given is None or len(given) == 0:
            values[name] = list(own)
        else:                       # one value for every link, or one each
            given = list(given)
            values[name] = given[0] if len(given) == 1 else given
    try:
        return Robot.from_pattern(
            s.pattern, torque_limit=list(s.torque_limits),
            position_limit=(None if s.position_limits is None
                            else list(s.position_limits)),
            gravity=s.gravity, joint_names=list(s.joint_names), **values)
    except ModelSpecError as exc:
        raise ValueError(f'{prefix}{exc}') from None
