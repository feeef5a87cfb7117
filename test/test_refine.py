"""The refinement to the upright at rest: its dynamics against Pinocchio,
its derivatives against CasADi's own, and small cases end to end. No
rclpy. The compiled interval functions are cached in $TSPFL_CACHE_DIR
(the first run compiles them: seconds for short chains)."""

import casadi as ca
import numpy as np
import pytest

from math_helpers import random_robot

from tspfl_core import chain, chain_symbolic
from tspfl_core.dynamics import forward_dynamics, rk4_step
from tspfl_core.goals import LEVEL_BALANCED, upright_deviation
from tspfl_core.model import Robot
from tspfl_planner import shooting
from tspfl_planner.refine import (RefineOptions, linear_guess, refine,
                                  upright_branch)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP', 'AAAAA'])
def test_symbolic_acceleration_is_pinocchios(pattern):
    rng = np.random.default_rng(11)
    robot = random_robot(pattern, rng)
    p = chain.chain_params(robot)
    n = robot.n
    q, dq, tau = (ca.SX.sym(s, n) for s in ('q', 'dq', 'tau'))
    f = ca.Function('a', [q, dq, tau], [chain_symbolic.accel(
        q, dq, tau, p.inertia, p.beta, p.ggamma)])
    for _ in range(20):
        x = rng.uniform(-np.pi, np.pi, n)
        v = rng.normal(0.0, 3.0, n)
        t = robot.full_torque(rng.normal(0.0, 2.0, robot.actuated.size))
        np.testing.assert_allclose(
            np.asarray(f(x, v, t)).ravel(),
            forward_dynamics(robot, x, v, t), rtol=0, atol=1e-9)


def test_compiled_interval_is_rk4_and_pinocchio():
    """F of the compiled library = chain.rk4_steps (the simulator's RK4)
    to round-off, and within RK4's own error of Pinocchio's RK4 at 1 ms."""
    rng = np.random.default_rng(12)
    robot = random_robot('PAA', rng)
    fns = shooting.IntervalFunctions(robot, 0.02, 4)
    p = chain.chain_params(robot)
    for _ in range(10):
        q = rng.uniform(-2.0, 2.0, 3)
        dq = rng.normal(0.0, 2.0, 3)
        u = rng.normal(0.0, 1.0, 2)
        tau = robot.full_torque(u)
        x = np.asarray(fns.F(np.concatenate([q, dq]), u)).ravel()
        qs, dqs = chain.rk4_steps(p, q, dq, tau, 0.005, 4)
        np.testing.assert_allclose(x, np.concatenate([qs, dqs]), rtol=0,
                                   atol=1e-12)
        qp, dqp = q.copy(), dq.copy()
        for _ in range(20):
            qp, dqp = rk4_step(robot, qp, dqp, tau, 0.001)
        np.testing.assert_allclose(x, np.concatenate([qp, dqp]), rtol=0,
                                   atol=5e-4)


@pytest.mark.parametrize('project', [False, True])
def test_assembled_derivatives_are_casadis(monkeypatch, project):
    """The constraint Jacobian and the Lagrangian's Hessian the solver is
    given (assembled from the compiled blocks) equal CasADi's automatic
    derivatives of the same problem (the torque cost, and the distance to
    the warm start of ``project``)."""
    rng = np.random.default_rng(13)
    robot = random_robot('PAA', rng)
    opts = shooting.ShootingOptions()
    fns = shooting.IntervalFunctions(robot, opts.interval, opts.substeps)
    p = chain.chain_params(robot)
    F_sym = fns._expressions(p, opts.interval, opts.substeps)[0]
    captured = {}

    def capture(name, plugin, nlp, solver_opts):
        captured.update(nlp=nlp, opts=solver_opts)
        raise RuntimeError('captured')
    monkeypatch.setattr(shooting.ca, 'nlpsol', capture)
    n, l, N = robot.n, robot.actuated.size, 5
    nx, nz = 2 * n, 2 * n + l
    with pytest.raises(RuntimeError, match='captured'):
        shooting.solve(fns, np.zeros(nx), np.zeros(nx),
                       rng.normal(0.0, 0.5, (N + 1, nx)),
                       rng.normal(0.0, 0.5, (N, l)),
                       limits=np.ones(l), options=opts, project=project)
    nlp, solver_opts = captured['nlp'], captured['opts']
    w = nlp['x']
    Z = ca.reshape(w[:nz * N], nz, N)
    g = ca.vec(F_sym.map(N)(Z[:nx, :], Z[nx:, :])
               - ca.horzcat(Z[:nx, 1:], w[nz * N:]))
    lam_f, lam_g = ca.MX.sym('lf'), ca.MX.sym('lg', nx * N)
    lagrangian = lam_f * nlp['f'] + ca.dot(lam_g, g)
    hess = ca.Function('h', [w, lam_f, lam_g],
                       [ca.triu(ca.hessian(lagrangian, w)[0])])
    jac = ca.Function('j', [w], [ca.jacobian(g, w)])
    for _ in range(3):
        wv = rng.normal(0.0, 0.7, w.shape[0])
        lg = rng.normal(0.0, 1.0, nx * N)
        H = solver_opts['hess_lag'].call([wv, ca.DM(0, 1), 0.7, lg])[0]
        J = solver_opts['jac_g'].call([wv, ca.DM(0, 1)])[1]
        np.testing.assert_allclose(H.full(), hess(wv, 0.7, lg).full(),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(J.full(), jac(wv).full(), rtol=1e-9,
                                   atol=1e-12)


def test_upright_branches():
    q = np.array([2 * np.pi + 3.0, 0.2, -6.0])
    end = upright_branch(q, unwound=False)
    theta = np.cumsum(end)
    assert np.allclose(np.mod(theta - np.pi, 2 * np.pi), 0.0)
    assert upright_deviation(end) < 1e-12
    assert np.array_equal(upright_branch(q, unwound=True),
                          [np.pi, 0.0, 0.0])
    assert np.array_equal(upright_branch(-q, unwound=True),
                          [-np.pi, 0.0, 0.0])


def test_options_refused_by_name():
    for kw, name in (({'guesses': ('magic',)}, 'refine.guesses'),
                     ({'bound_margin': 2.0}, 'refine.bound_margin'),
                     ({'linear_duration': 0.01}, 'refine.linear_duration'),
                     ({'max_joint_speed': -1.0}, 'refine.max_joint_speed')):
        with pytest.raises(ValueError, match=name):
            RefineOptions(**kw).validate()
    with pytest.raises(ValueError, match='refine.substeps'):
        shooting.ShootingOptions(substeps=0).validate()


def test_linear_guess_runs_from_start_to_end():
    robot = Robot.from_pattern('PA')
    x0 = np.zeros(4)
    gx, gu, N = linear_guess(robot, x0, np.array([np.pi, 0.0]), 2.0, 0.02)
    assert N == 100 and gx.shape == (101, 4) and gu.shape == (100, 1)
    assert np.allclose(gx[0, :2], 0) and np.allclose(gx[-1, :2], [np.pi, 0])


def _acrobot_balanced(max_joint_speed=0.0, rate_weight=None, **kw):
    kw.setdefault('max_time', 900.0)     # a budget, not a time test
    from tspfl_planner.balanced import BalanceOptions
    from tspfl_core.goals import GoalSpec
    from tspfl_planner.planning import plan_swing_up
    from tspfl_planner.search import SearchOptions
    robot = Robot.from_pattern('PA')
    opts = SearchOptions().with_overrides(
        task='theta_com', action_half_width=(1.5,), depth_limit=200,
        goal=GoalSpec(level=LEVEL_BALANCED), **kw)
    refine_kw = {}
    if rate_weight is not None:
        refine_kw['shooting'] = shooting.ShootingOptions(
            rate_weight=rate_weight)
    balance = BalanceOptions(refine=RefineOptions(
        guesses=('linear',), max_joint_speed=max_joint_speed, **refine_kw))
    return robot, plan_swing_up(robot, np.zeros(2), np.zeros(2), opts,
                                seed=1, balance=balance)


def test_acrobot_balanced_plan_end_to_end():
    """Level 4 for the Acrobot: a plan that ends upright at rest, passes
    the segment check at 1 ms, stays within the torque limits with the
    passive torque exactly 0, never whirls, and check (b) holds the chain
    upright for 10 s after it."""
    robot, out = _acrobot_balanced()
    assert out.success, out.message
    assert out.level == LEVEL_BALANCED
    plan = out.plan
    tr = plan.trajectory
    assert upright_deviation(tr.q[-1]) < 1e-6
    assert np.max(np.abs(tr.dq[-1])) < 1e-6
    assert out.segments.ok and out.segments.max_error < 5e-3
    assert np.all(tr.tau[:, robot.passive] == 0.0)
    assert np.all(np.abs(tr.tau) <= robot.torque_limits + 1e-12)
    assert np.all(np.abs(tr.q[:, 1]) <= np.pi)          # unwound
    assert np.all(np.abs(tr.q[:, 0]) <= 2 * np.pi)
    cl = out.closed_loop
    assert cl.level == LEVEL_BALANCED and cl.hold_duration >= 9.99
    assert cl.final_deviation < 1e-3
    assert np.all(cl.max_torque <= robot.torque_limits + 1e-12)
    assert cl.max_torque[robot.passive[0]] == 0.0
    assert plan.feedback_kind == 'joint_torque'
    assert plan.hold.gain.shape == (1, 4)
    assert tr.feedback_gains.shape[1:] == (1, 4)


def test_balanced_request_with_too_short_a_budget_says_so():
    from tspfl_planner.planning import ERROR_NO_PLAN, ERROR_TIMEOUT
    _, out = _acrobot_balanced(max_time=0.5)
    assert not out.success
    assert out.code in (ERROR_TIMEOUT, ERROR_NO_PLAN)
    assert 'refinement failed' in out.message or 'budget' in out.message


def test_a_joint_speed_bound_holds_in_the_verifiers_resimulation():
    """refine.max_joint_speed bounds the knots; the segment check's own
    1 ms Pinocchio re-integration of the plan keeps every joint within it
    too (the plan refined again from itself where a joint overshot between
    knots), and the plan still balances. Unbounded, the same request's
    joints go faster than the bound, so the bound is what keeps them."""
    bound = 10.0
    robot, free = _acrobot_balanced()
    assert free.success and free.segments.max_speed > 1.2 * bound
    robot, out = _acrobot_balanced(max_joint_speed=bound)
    assert out.success, out.message
    seg = out.segments
    assert seg.ok and seg.speed_ok
    assert seg.max_speed <= bound * (1 + 1e-3)
    assert np.max(np.abs(out.plan.trajectory.dq)) <= bound * (1 + 1e-3)
    assert f'bound {bound:g}' in seg.message
    assert out.closed_loop.level == LEVEL_BALANCED


def test_the_segment_check_refuses_a_joint_over_the_bound():
    from tspfl_planner.verify import verify_segments
    robot, out = _acrobot_balanced()
    fastest = out.segments.max_speed
    seg = verify_segments(robot, out.plan, max_joint_speed=0.9 * fastest)
    assert not seg.ok and not seg.speed_ok
    assert f'a joint reaches {fastest:.2f} rad/s > the bound' in seg.message


def test_a_replan_near_the_plan_starts_from_the_plan_and_balances():
    """A start pushed off the plan (0.1 rad and 0.5 rad/s on each joint,
    during its swing) re-planned with the plan as the reference: the
    'plan' warm start converges and the new plan passes both checks."""
    from tspfl_planner.balanced import BalanceOptions
    from tspfl_planner.planning import plan_swing_up
    robot, base = _acrobot_balanced()
    traj = base.plan.trajectory
    s = traj.at(0.4 * traj.duration)
    q0 = s.q + np.array([0.1, -0.1])
    dq0 = s.dq + np.array([0.5, -0.5])
    out = plan_swing_up(robot, q0, dq0, base.plan.result.options.with_overrides(
        max_time=900.0), seed=1, balance=BalanceOptions(refine=RefineOptions(
            guesses=('plan',))), reference=traj)
    assert out.success, out.message
    assert 'refined from the plan (its t = ' in out.message
    assert out.level == LEVEL_BALANCED
    assert out.closed_loop.level == LEVEL_BALANCED
    tr = out.plan.trajectory
    np.testing.assert_allclose(tr.q[0], q0, atol=1e-9)
    np.testing.assert_allclose(tr.dq[0], dq0, atol=1e-9)
    # a shorter plan than starting over: the rest of the old one
    assert tr.duration < traj.duration


def test_plan_guess_from_the_nearest_state_or_none_when_far():
    from tspfl_planner.refine import PLAN_GUESS_MIN_DURATION, plan_guess
    robot, base = _acrobot_balanced()
    traj = base.plan.trajectory
    s = traj.at(1.0)
    x0 = np.concatenate([s.q + 2 * np.pi * np.array([1, -1]), s.dq])
    gx, gu, N, t_from = plan_guess(robot, x0, traj, 0.02)
    assert abs(t_from - 1.0) < 0.05
    np.testing.assert_allclose(gx[0], x0)          # starts at the start
    # the rest of the plan, moved by the whole turns
    assert N == int(np.ceil(max(traj.duration - t_from,
                                PLAN_GUESS_MIN_DURATION) / 0.02 - 1e-9))
    np.testing.assert_allclose(gx[-1, :2] - 2 * np.pi * np.array([1, -1]),
                               traj.q[-1], atol=1e-9)
    assert gu.shape == (N, 1)
    far = np.concatenate([s.q, s.dq + 10.0])
    assert plan_guess(robot, far, traj, 0.02) is None


def test_a_higher_rate_weight_lowers_the_fastest_joint():
    """refine.rate_weight (the cost on the links' absolute rates) does what
    it says: a larger weight gives a balanced plan with slower links, at
    the price of more torque."""
    robot, low = _acrobot_balanced(rate_weight=1e-3)
    robot, high = _acrobot_balanced(rate_weight=0.3)
    assert low.success and high.success, (low.message, high.message)

    def link_rates(out):
        dq = out.plan.trajectory.dq
        return np.max(np.abs(np.cumsum(dq, axis=1)))

    def torque_cost(out):
        r = out.plan.result
        return float(np.sum(np.diff(r.t)[:, None] * r.tau ** 2))
    assert link_rates(high) < 0.9 * link_rates(low)
    assert torque_cost(high) > torque_cost(low)
