"""Joint-torque feedback and balancing at the upright (tspfl_core.balance).

The period map's linearization agrees with Pinocchio's RK4; the hold gain
balances the Acrobot and PAAAA at the upright on the simulator's physics
with the torque held per control period and clipped; the time-varying LQR
along a short plan keeps a perturbed start near the plan and hands over to
the hold; malformed hold positions, gains and regions are refused by name.
"""

import math

import numpy as np
import pytest

from tspfl_core import balance
from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.dynamics import rk4_step
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import Reference, ReferenceTrajectory

PERIOD, STEP = 0.002, 0.001


def upright(robot, branch=0):
    q = np.zeros(robot.n)
    q[0] = math.pi + 2 * math.pi * branch
    return q


def pinocchio_period(robot, x, tau):
    n = robot.n
    q, dq = x[:n].copy(), x[n:].copy()
    for _ in range(round(PERIOD / STEP)):
        q, dq = rk4_step(robot, q, dq, tau, STEP)
    return np.concatenate([q, dq])


@pytest.mark.parametrize('pattern', ['PA', 'PAPAA'])
def test_period_map_jacobians_match_pinocchio(pattern):
    """A, B (closed-form batch RK4) = central differences of Pinocchio's
    RK4 over one control period, at random states and torques."""
    robot = Robot.from_pattern(pattern)
    rng = np.random.default_rng(2)
    n, act = robot.n, robot.actuated
    states = [(rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n),
               robot.full_torque(rng.normal(0, 1, act.size)))
              for _ in range(3)]
    Ab, Bb = balance.period_map_jacobians_batch(
        robot, [s[0] for s in states], [s[1] for s in states],
        [s[2] for s in states], PERIOD, STEP)
    eps = 1e-6
    for k, (q, dq, tau) in enumerate(states):
        A, B = balance.period_map_jacobians(robot, q, dq, tau, PERIOD, STEP)
        assert A.shape == (2 * n, 2 * n) and B.shape == (2 * n, act.size)
        assert np.array_equal(A, Ab[k]) and np.array_equal(B, Bb[k])
        x = np.concatenate([q, dq])
        A_ref = np.empty_like(A)
        for i in range(2 * n):
            d = np.zeros(2 * n)
            d[i] = eps
            A_ref[:, i] = (pinocchio_period(robot, x + d, tau)
                           - pinocchio_period(robot, x - d, tau)) / (2 * eps)
        B_ref = np.empty_like(B)
        for j, a in enumerate(act):
            d = np.zeros(n)
            d[a] = eps
            B_ref[:, j] = (pinocchio_period(robot, x, tau + d)
                           - pinocchio_period(robot, x, tau - d)) / (2 * eps)
        assert np.abs(A - A_ref).max() < 1e-6 * (1 + np.abs(A_ref).max())
        assert np.abs(B - B_ref).max() < 1e-6 * (1 + np.abs(B_ref).max())


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA'])
def test_hold_gain_balances_at_the_upright(pattern):
    """The DLQR hold on the simulator's physics (RK4 at 1 ms, the torque
    held 2 ms and clipped, passive torque 0): from 0.01 rad off, still
    within 1e-3 rad after 10 s; the closed loop's eigenvalues are inside
    the unit circle."""
    robot = Robot.from_pattern(pattern)
    n = robot.n
    q_star = upright(robot, branch=-1)      # another 2 pi branch
    q_star[1:] = 2 * math.pi * np.arange(1, n) % (4 * math.pi)
    K, S = balance.upright_hold_gain(robot, q_star, PERIOD, STEP)
    assert K.shape == (robot.actuated.size, 2 * n) and S.shape == (2 * n,) * 2
    assert np.allclose(S, S.T) and np.all(np.linalg.eigvalsh(S) > 0)
    A, B = balance.period_map_jacobians(robot, q_star, np.zeros(n),
                                        np.zeros(n), PERIOD, STEP)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0
    # S solves the Riccati equation
    Q = np.diag([10.0] * n + [1.0] * n)
    R = np.eye(robot.actuated.size)
    S1 = Q + A.T @ S @ A - A.T @ S @ B @ np.linalg.solve(
        R + B.T @ S @ B, B.T @ S @ A)
    assert np.abs(S1 - S).max() < 1e-8 * np.abs(S).max()
    law = balance.HoldLaw(robot, q_star, K, region=1.0)
    p = chain_params(robot)
    q = q_star + 0.01 * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    dq = np.zeros(n)
    limits = robot.torque_limits
    for _ in range(round(10.0 / PERIOD)):
        out, inside, deviation = law(q, dq)
        assert inside
        assert np.all(out.tau[robot.passive] == 0.0)
        assert np.all(np.abs(out.tau) <= limits)
        q, dq = rk4_steps(p, q, dq, out.tau, STEP, 2)
    assert np.max(np.abs(q - q_star)) < 1e-3
    assert np.max(np.abs(dq)) < 1e-3


def test_hold_law_output():
    robot = Robot.from_pattern('PAAAA')
    n = robot.n
    q_star = upright(robot)
    K, _ = balance.upright_hold_gain(robot, q_star, PERIOD, STEP)
    law = balance.HoldLaw(robot, q_star, K, region=0.1)
    q = q_star.copy()
    q[0] += 0.05
    dq = np.zeros(n)
    dq[2] = -0.2
    out, inside, deviation = law(q, dq)
    assert not inside and deviation == pytest.approx(0.2)
    want = -K @ np.concatenate([q - q_star, dq])
    assert np.allclose(out.tau_unclipped[robot.actuated], want)
    assert np.all(out.tau_unclipped[robot.passive] == 0.0)
    assert np.allclose(out.tau, np.clip(out.tau_unclipped, -2, 2))
    assert np.array_equal(out.saturated, np.abs(out.tau_unclipped) > 2.0)
    assert out.sigma_min == math.inf and out.rank_ok and out.plan_feedback
    # the task space: theta_com, r_com of the state; error against the
    # upright's
    y = make_task_space('com_polar').compute(robot, q, dq).y
    assert np.allclose(out.y, y)
    assert abs(out.error[0]) == pytest.approx(abs(np.pi - abs(y[0])), abs=1e-9)
    assert np.all(out.v == 0.0)
    assert law.reference.y[0] == pytest.approx(np.pi) or \
        law.reference.y[0] == pytest.approx(-np.pi)


def test_malformed_hold_refused_by_name():
    robot = Robot.from_pattern('PA')
    q_star = upright(robot)
    K, _ = balance.upright_hold_gain(robot, q_star, PERIOD, STEP)
    for region in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='region'):
            balance.HoldLaw(robot, q_star, K, region)
    for gain in (K.T, K[:, :2], np.full_like(K, np.nan), np.zeros((2, 4))):
        with pytest.raises(ValueError, match='gain'):
            balance.HoldLaw(robot, q_star, gain, 0.1)
    for position in ([math.pi], [math.pi, math.nan]):
        with pytest.raises(ValueError, match='position'):
            balance.HoldLaw(robot, position, K, 0.1)
    # the hold gain is designed only near an upright equilibrium
    with pytest.raises(ValueError, match='hold_position'):
        balance.upright_hold_gain(robot, [0.0, 0.0], PERIOD, STEP)
    with pytest.raises(ValueError, match='hold_position'):
        balance.upright_hold_gain(robot, [math.pi, 0.5], PERIOD, STEP)
    with pytest.raises(ValueError, match='torque_weight'):
        balance.upright_hold_gain(robot, q_star, PERIOD, STEP,
                                  torque_weight=0.0)
    with pytest.raises(ValueError, match='period'):
        balance.upright_hold_gain(robot, q_star, 0.0025, STEP)


def test_dare_refuses_an_unstabilizable_system():
    A = np.diag([1.1, 0.5])
    B = np.array([[0.0], [1.0]])          # the unstable mode is not reached
    with pytest.raises(ValueError, match='converge|stabiliz|Riccati'):
        balance.dare(A, B, np.eye(2), np.eye(1))


def com_rows(robot, q, dq):
    task = make_task_space('com_polar')
    states = [task.compute(robot, a, b) for a, b in zip(q, dq)]
    return np.array([s.y for s in states]), np.array([s.dy for s in states])


def simulated_plan(robot, duration, tilt):
    """A plan consistent with the simulator's physics (RK4 at 1 ms, torque
    held per 2 ms knot): the chain recovering from a base tilted by
    ``tilt`` rad to the upright under a gentle hold law (torque weight
    100); it ends near, not at, the upright."""
    p = chain_params(robot)
    n = robot.n
    q_star = upright(robot)
    K, _ = balance.upright_hold_gain(robot, q_star, PERIOD, STEP,
                                     torque_weight=100.0)
    gentle = balance.HoldLaw(robot, q_star, K, region=10.0)
    k = round(duration / PERIOD)
    t = PERIOD * np.arange(k + 1)
    q, dq = [q_star + np.eye(n)[0] * tilt], [np.zeros(n)]
    tau = []
    for i in range(k):
        u = gentle(q[-1], dq[-1])[0].tau
        assert np.all(np.abs(u) < 0.9 * robot.torque_limits + 1e-12)
        tau.append(u)
        a, b = rk4_steps(p, q[-1], dq[-1], u, STEP, 2)
        q.append(a)
        dq.append(b)
    tau.append(np.zeros(n))
    q, dq, tau = np.array(q), np.array(dq), np.array(tau)
    y, dy = com_rows(robot, q, dq)
    return ReferenceTrajectory(t=t, y=y, dy=dy, ddy=np.zeros_like(y), q=q,
                               dq=dq, ddq=np.zeros_like(q), tau=tau)


def run_plan(robot, traj, gains, x0, hold=None, hold_time=0.0):
    """The controller's loop on the simulator's physics: the joint-torque
    TVLQR along ``traj`` (2 ms period), then ``hold`` (a HoldLaw) for
    ``hold_time`` s: (largest |q - q_d| along the plan, |q - q_d| at its
    end, q and q' at the end of the hold)."""
    p = chain_params(robot)
    n = robot.n
    traj.feedback_gains, traj.feedback_period = gains, PERIOD
    law = balance.TorqueFeedbackLaw(robot)
    q, dq = x0[:n].copy(), x0[n:].copy()
    worst = 0.0
    steps = round(traj.duration / PERIOD)
    for k in range(steps):
        ref = traj.at(k * PERIOD)
        out = law(q, dq, ref)
        assert np.all(out.tau[robot.passive] == 0.0)
        assert np.all(np.abs(out.tau) <= robot.torque_limits)
        worst = max(worst, float(np.abs(q - ref.q).max()))
        q, dq = rk4_steps(p, q, dq, out.tau, STEP, 2)
    end = traj.at(traj.duration)
    at_end = np.abs(q - end.q).max()
    for _ in range(round(hold_time / PERIOD)):
        out, inside, _ = hold(q, dq)
        assert inside
        q, dq = rk4_steps(p, q, dq, out.tau, STEP, 2)
    return worst, at_end, q, dq


def test_tvlqr_at_a_constant_upright_is_the_hold():
    """Along a plan that stays at the upright, the TVLQR with the hold's
    cost-to-go as terminal cost is the hold gain at every period."""
    robot = Robot.from_pattern('PA')
    n = robot.n
    q_star = upright(robot)
    K, S = balance.upright_hold_gain(robot, q_star, PERIOD, STEP)
    t = np.array([0.0, 0.5, 1.0])
    q = np.repeat(q_star[None], 3, 0)
    zero = np.zeros((3, n))
    y, dy = com_rows(robot, q, zero)
    traj = ReferenceTrajectory(t=t, y=y, dy=dy, ddy=np.zeros_like(y), q=q,
                               dq=zero, ddq=zero, tau=zero)
    G = balance.joint_tvlqr(robot, traj, PERIOD, STEP, S)
    assert G.shape == (500, 1, 2 * n)
    assert np.abs(G - K[None]).max() < 1e-6 * np.abs(K).max()


@pytest.mark.parametrize('pattern, tilt, push', [('PA', 0.02, 0.005),
                                                  ('PAAAA', 0.003, 0.001)])
def test_tvlqr_tracks_a_plan_and_hands_over(pattern, tilt, push):
    """A plan made by simulating a gentle recovery from a tilt: replayed
    open loop from a start pushed off it, it falls away; with the
    joint-torque TVLQR it stays near the plan, and the hold takes over at
    its end."""
    robot = Robot.from_pattern(pattern)
    n, l = robot.n, robot.actuated.size
    traj = simulated_plan(robot, 1.5, tilt)
    final = traj.q[-1]
    K_hold, S = balance.upright_hold_gain(robot, final, PERIOD, STEP)
    gains = balance.joint_tvlqr(robot, traj, PERIOD, STEP, S)
    assert gains.shape == (750, l, 2 * n)
    # the last gains approach the hold's
    assert np.abs(gains[-1] - K_hold).max() < 0.05 * np.abs(K_hold).max()
    x0 = np.concatenate([traj.q[0], traj.dq[0]])
    x0[0] += push
    worst_open, _, _, _ = run_plan(robot, traj, np.zeros_like(gains), x0)
    worst, at_end, _, _ = run_plan(robot, traj, gains, x0)
    assert worst < 0.1 and at_end < 0.005
    assert worst_open > 1.0
    q_eq = balance.upright_equilibrium(robot, final)
    hold = balance.HoldLaw(robot, q_eq, K_hold, region=1.0)
    _, _, q, dq = run_plan(robot, traj, gains, x0, hold, hold_time=5.0)
    assert np.abs(q - q_eq).max() < 1e-3 and np.abs(dq).max() < 1e-3


def test_torque_feedback_law_output():
    robot = Robot.from_pattern('PAPAA')
    rng = np.random.default_rng(4)
    n, l = robot.n, robot.actuated.size
    K = rng.normal(0, 5, (l, 2 * n))
    tau = robot.full_torque(rng.normal(0, 1, l))
    q_d, dq_d = rng.normal(size=n), rng.normal(size=n)
    y_d = make_task_space('com_polar').compute(robot, q_d, dq_d)
    ref = Reference(y=y_d.y, dy=y_d.dy, ddy=np.zeros(2), q=q_d, dq=dq_d,
                    ddq=np.zeros(n), tau=tau, K=K)
    q, dq = q_d + rng.normal(0, 0.1, n), dq_d + rng.normal(0, 0.1, n)
    law = balance.TorqueFeedbackLaw(robot)
    out = law(q, dq, ref)
    want = tau[robot.actuated] - K @ np.concatenate([q - q_d, dq - dq_d])
    assert np.allclose(out.tau_unclipped[robot.actuated], want)
    assert np.all(out.tau[robot.passive] == 0.0)
    assert np.all(out.tau_unclipped[robot.passive] == 0.0)
    assert np.allclose(out.tau, np.clip(out.tau_unclipped, -2, 2))
    assert out.plan_feedback and out.rank_ok and out.sigma_min == math.inf
    y = make_task_space('com_polar').compute(robot, q, dq)
    assert np.allclose(out.y, y.y) and np.allclose(out.dy, y.dy)
    # after the plan's end (no gain in the reference): the fallback gain
    after = Reference(y=y_d.y, dy=y_d.dy, ddy=np.zeros(2), q=q_d, dq=dq_d,
                      ddq=np.zeros(n), tau=tau)
    assert np.allclose(law(q, dq, after).tau_unclipped, tau)
    fallback = balance.TorqueFeedbackLaw(robot, fallback_gain=K)
    out2 = fallback(q, dq, after)
    assert np.allclose(out2.tau_unclipped, out.tau_unclipped)
    assert not out2.plan_feedback
    # a task-acceleration gain (p, 2n) is not a joint-torque gain
    bad = Reference(y=y_d.y, dy=y_d.dy, ddy=np.zeros(2), q=q_d, dq=dq_d,
                    ddq=np.zeros(n), tau=tau, K=np.zeros((2, 2 * n)))
    with pytest.raises(ValueError, match='ref.K'):
        law(q, dq, bad)
    with pytest.raises(ValueError):
        law(np.full(n, np.nan), dq, ref)
