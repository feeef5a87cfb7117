"""The chain's closed-form dynamics as CasADi expressions, from chain.py's own code.

Trajectory optimization (``tspfl_planner.shooting``) needs the dynamics as
symbolic expressions it can differentiate. They are not written a second
time: :func:`accel` runs the Python source of ``chain.accel`` (numba keeps
it as ``py_func``) on arrays of CasADi scalars, with ``np`` inside that
code bound to CasADi's sin, cos and sqrt. So the simulator's physics, the
search's kernels and the optimizer share one formula; ``test_chain.py``
holds all of them to Pinocchio.

The chain constants (``inertia``, ``beta``, ``ggamma``, see chain.py) may be
numbers or CasADi symbols: with symbols, one compiled function serves every
robot with the same number of links.
"""

from __future__ import annotations

import types

import casadi as ca
import numpy as np

from tspfl_core import chain


class _CasadiMath:
    """The three functions of ``np`` that chain.py's kernels call."""
    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)


def _python_kernel(name: str, namespace: dict):
    return types.FunctionType(getattr(chain, name).py_func.__code__,
                              namespace, name)


_NAMESPACE = dict(vars(chain))
_NAMESPACE['np'] = _CasadiMath
_NAMESPACE['absolute_into'] = _python_kernel('absolute_into', _NAMESPACE)
_NAMESPACE['cholesky_solve_into'] = _python_kernel('cholesky_solve_into',
                                                   _NAMESPACE)
_ACCEL = _python_kernel('accel', _NAMESPACE)


def elements(v) -> np.ndarray:
    """A CasADi column (or a sequence) as an object array of its entries."""
    if isinstance(v, (ca.SX, ca.MX)):
        return np.array(ca.vertsplit(v), dtype=object)
    return np.array(list(v), dtype=object)


def accel(q, dq, tau, inertia, beta, ggamma):
    """q'' (an SX column) of chain.accel for symbolic or numeric q, q', tau
    (n) and constants inertia (n), beta (n, n), ggamma (n)."""
    n = len(elements(q))
    obj = lambda *shape: np.empty(shape, dtype=object)  # noqa: E731
    out, sn, cs, rhs, L = obj(n), obj(n), obj(n), obj(n), obj(n, n)
    _ACCEL(elements(q), elements(dq), elements(tau), np.asarray(inertia,
           dtype=object), np.asarray(beta, dtype=object),
           np.asarray(ggamma, dtype=object), out, sn, cs, L, rhs)
    return ca.vertcat(*out)


def rk4(q, dq, tau, h, steps, inertia, beta, ggamma):
    """(q, q') after ``steps`` classical RK4 steps of ``h`` s with tau held:
    the stages of chain.rk4_step_into."""
    for _ in range(steps):
        k1 = accel(q, dq, tau, inertia, beta, ggamma)
        v2 = dq + 0.5 * h * k1
        k2 = accel(q + 0.5 * h * dq, v2, tau, inertia, beta, ggamma)
        v3 = dq + 0.5 * h * k2
        k3 = accel(q + 0.5 * h * v2, v3, tau, inertia, beta, ggamma)
        v4 = dq + h * k3
        k4 = accel(q + h * v3, v4, tau, inertia, beta, ggamma)
        q = q + h / 6.0 * (dq + 2.0 * v2 + 2.0 * v3 + v4)
        dq = dq + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return q, dq
