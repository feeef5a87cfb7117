"""Direct multiple shooting to the upright at rest (CasADi + IPOPT, no rclpy).

The search (Algorithms 1 and 2) pumps the chain up, but meets its goal by
passing the vertical at speed. This stage turns a motion into one that
ends exactly at the upright straight equilibrium at rest:

    minimize   dt sum_k |u_k|^2 + w dt sum_k |theta'_k|^2
    subject to x_(k+1) = F(x_k, u_k)         k = 0 .. N-1 (knot defects)
               x_0 = the start state,  x_N = (upright q*, 0)
               |u_k| <= (1 - margin) * torque limit
               optional bounds on q (unwound: |q_i| <= pi for i >= 2,
               |q_1| <= 2 pi, so the COM rises once and no link whirls)

or, to carry a solution over to other substeps (``solve(project=True)``),
minimize the squared distance to the warm start under the same
constraints.

x = (q, q'), u the actuated torques held over an interval of ``interval``
s, theta' the absolute link rates, and F the interval map: ``substeps``
classical RK4 steps of the closed-form chain dynamics
(``tspfl_core.chain_symbolic``, the simulator's own formula). With 5 ms
substeps the knots match RK4 at 1 ms to about 1e-4, so the plan passes
the planner's segment check.

Cost of building: IPOPT needs F, its Jacobian and the Hessian of
lam' F at every interval. Those three are generated as C once per robot,
compiled with the machine's gcc and cached on disk (``cache_dir()``); a
problem of any horizon then maps them over its intervals and assembles
the sparse Jacobian and Hessian from their blocks, so a new horizon
builds in well under a second.
"""

from __future__ import annotations

import fcntl
import hashlib
import math
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import casadi as ca
import numpy as np

from tspfl_core import chain, chain_symbolic
from tspfl_core.model import Robot

#: bumped when the generated functions change meaning
_FORMAT = 1
#: IPOPT's values of alpha_for_y
MULTIPLIER_STEPS = ('min-dual-infeas', 'primal', 'bound-mult', 'min', 'max',
                    'full', 'safer-min-dual-infeas', 'primal-and-full',
                    'dual-and-full', 'acceptor')


@dataclass(frozen=True)
class ShootingOptions:
    interval: float = 0.02        # s, each torque is held this long
    substeps: int = 4             # RK4 steps per interval
    torque_margin: float = 0.1    # fraction of each limit left to feedback
    rate_weight: float = 1e-3     # s^2/rad^2 weight of |theta'|^2 in the cost
    tolerance: float = 1e-5       # IPOPT tol
    max_iterations: int = 600     # IPOPT iterations per solve
    threads: int = 2              # threads evaluating the intervals' blocks
    #: stop at the first iterate whose knot defects are all below this
    #: (rad, rad/s): a trajectory that satisfies the dynamics, the bounds
    #: and the end is what the plan needs; IPOPT's optimality test often
    #: takes hundreds of iterations more on these problems (0: off)
    feasible_tolerance: float = 1e-5
    #: IPOPT's barrier update: 'adaptive' (Mehrotra's probing) takes
    #: about a third of the iterations of 'monotone' on these problems
    mu_strategy: str = 'adaptive'
    mu_init: float = 0.1          # IPOPT's initial barrier parameter
    #: IPOPT's bound_push and bound_frac: how far the start is moved into
    #: the bounds (small from a start that already satisfies them)
    bound_push: float = 1e-2
    #: IPOPT's alpha_for_y, the step taken in the constraints'
    #: multipliers: 'min-dual-infeas' (the step that most reduces the dual
    #: infeasibility) halves the iterations on PAAAA, PAPAA, AAAAA and the
    #: Acrobot against IPOPT's own 'primal' (the primal step), which
    #: PAPAP needs (docs/benchmarks.md)
    multiplier_step: str = 'min-dual-infeas'

    def validate(self) -> 'ShootingOptions':
        if not (math.isfinite(self.interval) and self.interval > 0):
            raise ValueError(f'refine.interval: must be > 0 s, got '
                             f'{self.interval}')
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f'refine.substeps: must be an integer >= 1, '
                             f'got {self.substeps!r}')
        if not (0.0 <= self.torque_margin < 1.0):
            raise ValueError(f'refine.torque_margin: must be in [0, 1), got '
                             f'{self.torque_margin}')
        for name in ('rate_weight', 'tolerance', 'feasible_tolerance'):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f'refine.{name}: must be finite and >= 0, '
                                 f'got {x}')
        for name in ('mu_init', 'bound_push'):
            x = getattr(self, name)
            if not (math.isfinite(x) and x > 0):
                raise ValueError(f'refine.{name}: must be finite and > 0, '
                                 f'got {x}')
        if self.mu_strategy not in ('monotone', 'adaptive'):
            raise ValueError(f"refine.mu_strategy: 'monotone' or 'adaptive', "
                             f"got {self.mu_strategy!r}")
        if self.multiplier_step not in MULTIPLIER_STEPS:
            raise ValueError(f'refine.multiplier_step: one of '
                             f'{", ".join(MULTIPLIER_STEPS)}, got '
                             f'{self.multiplier_step!r}')
        if not (isinstance(self.threads, int) and 1 <= self.threads <= 64):
            raise ValueError(f'refine.threads: must be an integer in 1..64, '
                             f'got {self.threads!r}')
        if not (isinstance(self.max_iterations, int)
                and self.max_iterations >= 1):
            raise ValueError(f'refine.max_iterations: must be >= 1, got '
                             f'{self.max_iterations!r}')
        return self


def cache_dir() -> Path:
    """Where compiled interval functions are kept: $TSPFL_CACHE_DIR, else
    ~/.cache/tspfl (``setup_env.sh`` points it into .venv)."""
    env = os.environ.get('TSPFL_CACHE_DIR')
    return Path(env) if env else Path.home() / '.cache' / 'tspfl'


def _source_hash() -> str:
    h = hashlib.sha1()
    for mod in (chain, chain_symbolic):
        h.update(Path(mod.__file__).read_bytes())
    h.update(f'{_FORMAT} {ca.__version__}'.encode())
    return h.hexdigest()


class IntervalFunctions:
    """F(x, u) -> x_next, jac_F (its Jacobian in x and u) and
    HF(x, u, lam) (the lower triangle of the Hessian of lam' F in (x, u))
    of one robot, compiled (see the module docstring)."""

    def __init__(self, robot: Robot, interval: float, substeps: int, *,
                 log: Optional[Callable[[str], None]] = None):
        self.n = robot.n
        self.substeps = int(substeps)
        self.actuated = robot.actuated.copy()
        self.l = self.actuated.size
        p = chain.chain_params(robot)
        key = hashlib.sha1(repr((
            _source_hash(), robot.n, robot.actuated.tolist(),
            np.round(p.inertia, 15).tolist(), np.round(p.beta, 15).tolist(),
            np.round(p.ggamma, 15).tolist(), float(interval),
            int(substeps))).encode()).hexdigest()[:16]
        self.library = cache_dir() / f'interval_{robot.pattern}_{key}.so'
        self.built = False
        if not self.library.exists():
            self._build(p, interval, substeps, log)
            self.built = True
        lib = str(self.library)
        self.F = ca.external('F', lib)
        self.jac_F = ca.external('jac_F', lib)
        self.HF = ca.external('HF', lib)

    def _expressions(self, p, interval, substeps):
        n, l = self.n, self.l
        x = ca.SX.sym('x', 2 * n)
        u = ca.SX.sym('u', l)
        lam = ca.SX.sym('lam', 2 * n)
        tau = ca.SX.zeros(n)
        for j, i in enumerate(self.actuated):
            tau[int(i)] = u[j]
        q, dq = chain_symbolic.rk4(x[:n], x[n:], tau, interval / substeps,
                                   substeps, p.inertia, p.beta, p.ggamma)
        xn = ca.vertcat(q, dq)
        opts = {'cse': True}
        F = ca.Function('F', [x, u], [xn], ['x', 'u'], ['xn'], opts)
        # jac_F has the signature CasADi looks for as F's Jacobian (the
        # nominal output as a structurally empty input), so F is
        # differentiable where CasADi needs it (multipliers at the end)
        out = ca.SX.sym('out_xn', ca.Sparsity(2 * n, 1))
        jac_F = ca.Function('jac_F', [x, u, out],
                            [ca.jacobian(xn, x), ca.jacobian(xn, u)],
                            ['x', 'u', 'out_xn'],
                            ['jac_xn_x', 'jac_xn_u'], opts)
        z = ca.vertcat(x, u)
        H = ca.tril(ca.hessian(ca.dot(lam, xn), z)[0])
        HF = ca.Function('HF', [x, u, lam], [H], ['x', 'u', 'lam'], ['H'],
                         opts)
        return F, jac_F, HF

    def _build(self, p, interval, substeps, log):
        folder = self.library.parent
        folder.mkdir(parents=True, exist_ok=True)
        lock_path = folder / (self.library.name + '.lock')
        with open(lock_path, 'w') as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)     # one compiler per library
            if self.library.exists():
                return
            t0 = time.perf_counter()
            if log:
                log(f'compiling the interval functions for '
                    f'{self.library.name} (once per robot; cached in '
                    f'{folder})')
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                cg = ca.CodeGenerator('interval.c')
                for fn in self._expressions(p, interval, substeps):
                    cg.add(fn)
                cwd = os.getcwd()
                try:
                    os.chdir(tmp)
                    cg.generate()
                finally:
                    os.chdir(cwd)
                target = Path(tmp) / 'interval.so'
                run = subprocess.run(
                    ['gcc', '-O0', '-fPIC', '-shared',
                     str(Path(tmp) / 'interval.c'), '-o', str(target),
                     '-lm'], capture_output=True, text=True)
                if run.returncode != 0:
                    raise RuntimeError(f'compiling the interval functions '
                                       f'failed: {run.stderr[-2000:]}')
                os.replace(target, self.library)
            if log:
                log(f'compiled in {time.perf_counter() - t0:.0f} s')


@dataclass
class ShootingResult:
    converged: bool
    status: str                  # IPOPT's return status
    iterations: int
    cost: float                  # (N m)^2 s
    max_defect: float            # largest knot defect (rad, rad/s)
    time: float                  # s of wall time
    t: np.ndarray                # (N+1,) knot times
    x: np.ndarray                # (N+1, 2n) knot states
    u: np.ndarray                # (N, l) actuated torques per interval
    substeps: int                # RK4 steps per interval


def solve(fns: IntervalFunctions, x0, x_end, guess_x, guess_u, *,
          limits, options: ShootingOptions, lower=None, upper=None,
          should_stop=None, progress=None, project: bool = False,
          max_time: float = math.inf) -> ShootingResult:
    """One IPOPT solve of the problem in the module docstring.

    x0, x_end (2n): fixed start and end states; guess_x (N+1, 2n), guess_u
    (N, l): the warm start (N from its length); limits (l,) N m before
    the margin; lower/upper (2n,) bounds on the state (q, q') along the
    motion (None: unbounded). ``should_stop()`` true or ``max_time`` s passed ends the
    solve early (not converged). ``progress(iteration, violation, cost)``
    is called once per iteration.

    ``project``: minimize instead the squared distance to the warm start
    (rad, rad/s, N m), i.e. find the trajectory of these dynamics nearest
    to it: from a solution at other substeps this takes a few Newton
    steps, where the torque cost would pull the iterates away first.
    """
    n, l = fns.n, fns.l
    nx, nz = 2 * n, 2 * n + l
    N = guess_u.shape[0]
    dt = options.interval
    nw = nz * N + nx
    w = ca.MX.sym('w', nw)
    Z = ca.reshape(w[:nz * N], nz, N)
    Xk, Uk = Z[:nx, :], Z[nx:, :]
    Xnext = ca.horzcat(Xk[:, 1:], w[nz * N:])
    g = ca.vec(fns.F.map(N)(Xk, Uk) - Xnext)
    S = np.tril(np.ones((n, n)))               # q' -> absolute rates
    rates = ca.mtimes(ca.DM(S), Xnext[n:, :])
    if project:
        gx = np.asarray(guess_x, dtype=float)
        w_ref = np.concatenate([np.hstack([gx[:N], np.asarray(
            guess_u, dtype=float)]).ravel(), gx[N]])
        f = ca.sumsqr(w - ca.DM(w_ref))
    else:
        f = (dt * ca.sumsqr(Uk)
             + options.rate_weight * dt * ca.sumsqr(rates))

    k = np.arange(N)[:, None]
    # constraint Jacobian: the block of interval k is [dF/dx dF/du] at the
    # columns of z_k and -I at those of x_(k+1)
    rx = np.tile(np.arange(nx), nx)
    cx = np.repeat(np.arange(nx), nx)
    ru = np.tile(np.arange(nx), l)
    cu = np.repeat(np.arange(l), nx) + nx
    rows = np.concatenate([(nx * k + rx).ravel(), (nx * k + ru).ravel(),
                           (nx * k + np.arange(nx)).ravel()])
    cols = np.concatenate([(nz * k + cx).ravel(), (nz * k + cu).ravel(),
                           (nz * (k + 1) + np.arange(nx)).ravel()])
    def mapped(fn):
        return (fn.map(N, 'thread', options.threads) if options.threads > 1
                else fn.map(N))
    Jx, Ju = mapped(fns.jac_F)(Xk, Uk, ca.MX(nx, N))
    values = ca.vertcat(ca.vec(Jx), ca.vec(Ju), -ca.DM.ones(nx * N))
    order = np.lexsort((rows, cols))           # column-major nonzeros
    jac = ca.MX(ca.Sparsity.triplet(nx * N, nw, rows[order].tolist(),
                                    cols[order].tolist()),
                values[order.tolist()])
    p_sym = ca.MX.sym('p', 0)
    jac_g = ca.Function('jac_g_blocks', [w, p_sym], [g, jac],
                        ['x', 'p'], ['g', 'jac_g_x'])

    # Hessian of the Lagrangian (upper triangle): the intervals' blocks,
    # and the cost's constant part times lam_f
    lam_f = ca.MX.sym('lam_f')
    lam_g = ca.MX.sym('lam_g', nx * N)
    hr, hc = (np.array(a) for a in fns.HF.sparsity_out(0).get_triplet())
    R = (nz * k + hc).ravel()                  # (row, col) swapped: triu
    C = (nz * k + hr).ravel()
    # the mapped output's nonzeros: block by block, each in its own
    # column-major order (R, C above enumerate them so)
    blocks = mapped(fns.HF)(Xk, Uk, ca.reshape(lam_g, nx, N))
    order = np.lexsort((R, C))
    H = ca.MX(ca.Sparsity.triplet(nw, nw, R[order].tolist(),
                                  C[order].tolist()),
              blocks.nz[order.tolist()])
    cr, cc, cv = [], [], []
    block_u = 2.0 * dt * np.eye(l)
    block_r = 2.0 * options.rate_weight * dt * S.T @ S
    if project:
        cr = cc = list(range(nw))
        cv = [2.0] * nw
    for i in (range(N + 1) if not project else ()):
        base = nz * i
        if i < N:
            r, c = np.nonzero(np.triu(block_u))
            cr += (base + nx + r).tolist()
            cc += (base + nx + c).tolist()
            cv += block_u[r, c].tolist()
        if i >= 1:
            r, c = np.nonzero(np.triu(block_r))
            cr += (base + n + r).tolist()
            cc += (base + n + c).tolist()
            cv += block_r[r, c].tolist()
    H_cost = ca.DM.triplet(cr, cc, ca.DM(cv), nw, nw)
    hess = ca.Function('hess_lag_blocks', [w, p_sym, lam_f, lam_g],
                       [ca.triu(H + lam_f * ca.MX(H_cost))],
                       ['x', 'p', 'lam_f', 'lam_g'], ['hess_gamma_x_x'])

    t_start = time.perf_counter()
    state = {'iter': 0, 'feasible': False}

    class Monitor(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct('shooting_monitor', {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return 'ret'

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name in ('f',):
                return ca.Sparsity.scalar()
            if name in ('x', 'lam_x'):
                return ca.Sparsity.dense(nw, 1)
            if name in ('g', 'lam_g'):
                return ca.Sparsity.dense(nx * N, 1)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            state['iter'] += 1
            names = ca.nlpsol_out()
            gv = np.asarray(arg[names.index('g')]).ravel()
            violation = float(np.max(np.abs(gv))) if gv.size else 0.0
            if progress is not None:
                progress(state['iter'], violation,
                         float(arg[names.index('f')]))
            if violation < options.feasible_tolerance and state['iter'] > 1:
                state['feasible'] = True
                return [1]       # IPOPT stops: User_Requested_Stop
            if (should_stop is not None and should_stop()) or \
                    time.perf_counter() - t_start > max_time:
                return [1]
            return [0]

    monitor = Monitor()
    solver = ca.nlpsol('shooting', 'ipopt', {'x': w, 'f': f, 'g': g}, {
        'jac_g': jac_g, 'hess_lag': hess, 'iteration_callback': monitor,
        'calc_lam_p': False, 'print_time': False,
        'ipopt.tol': options.tolerance,
        'ipopt.constr_viol_tol': 1e-9,
        'ipopt.acceptable_tol': 1e-3, 'ipopt.acceptable_iter': 5,
        'ipopt.acceptable_constr_viol_tol': 1e-8,
        'ipopt.max_iter': options.max_iterations,
        'ipopt.mu_strategy': options.mu_strategy,
        'ipopt.alpha_for_y': options.multiplier_step,
        'ipopt.mu_init': options.mu_init,
        'ipopt.bound_push': options.bound_push,
        'ipopt.bound_frac': min(options.bound_push, 0.5),
        'ipopt.print_level': 0, 'ipopt.sb': 'yes'})
    lim = (1.0 - options.torque_margin) * np.asarray(limits, dtype=float)
    lb = np.full((N, nz), -np.inf)
    ub = np.full((N, nz), np.inf)
    if lower is not None:
        lb[:, :nx] = lower
    if upper is not None:
        ub[:, :nx] = upper
    lb[:, nx:], ub[:, nx:] = -lim, lim
    lb[0, :nx] = ub[0, :nx] = x0
    lbw = np.concatenate([lb.ravel(), x_end])
    ubw = np.concatenate([ub.ravel(), x_end])
    gx = np.asarray(guess_x, dtype=float)
    gu = np.clip(np.asarray(guess_u, dtype=float), -lim, lim)
    w0 = np.concatenate([np.hstack([gx[:N], gu]).ravel(), gx[N]])
    w0 = np.clip(w0, lbw, ubw)
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
    stats = solver.stats()
    wv = np.asarray(sol['x']).ravel()
    zk = wv[:nz * N].reshape(N, nz)
    x = np.vstack([zk[:, :nx], wv[nz * N:][None]])
    u = zk[:, nx:]
    defect = float(np.max(np.abs(np.asarray(sol['g'])))) if N else 0.0
    status = str(stats.get('return_status', 'unknown'))
    converged = bool(stats.get('success', False))
    if state['feasible'] and defect < max(options.feasible_tolerance, 1e-12):
        converged, status = True, 'Feasible_Point_Found'
    return ShootingResult(
        converged=converged, status=status,
        iterations=int(stats.get('iter_count', state['iter'])),
        cost=float(sol['f']), max_defect=defect,
        time=time.perf_counter() - t_start,
        t=dt * np.arange(N + 1), x=x, u=u, substeps=fns.substeps)
