"""The task-space PFL law (Theorems 1 and 2) checked against Pinocchio.

The central check applies the law's torque through Pinocchio's articulated
body algorithm (``pin.aba``, not the law's own algebra) and reads y'' from
Pinocchio's point accelerations (math_helpers.true_task_acceleration): it
must equal the commanded v. Seeded RNGs throughout.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from math_helpers import (PATTERNS, random_state, random_v, reference_law,
                          true_task_acceleration)
from tspfl_core.dynamics import NonFiniteStateError, split_dynamics
from tspfl_core.model import Robot
from tspfl_core.pfl import (NULL_SPACE_MODES, apply_torque_limits,
                            pd_task_acceleration, pfl_map, task_space_pfl)
from tspfl_core.task_space import TASK_SPACES, make_task_space

#: |y'' - v| <= REL * max(1, |v|) (inf-norms): 1e-8 relative.
REL = 1e-8


def applicable_tasks(robot):
    """The task spaces the law can serve on this robot: p <= l."""
    out = []
    for name in TASK_SPACES:
        task = make_task_space(name)
        if name == 'noncollocated' and robot.passive.size == 0:
            continue
        p = task.evaluate(robot, np.zeros(robot.n), np.zeros(robot.n)).y.size
        if p <= robot.actuated.size:
            out.append((name, task))
    return out


def y_err(robot, task, q, dq, tau, v):
    ddq = pin.aba(robot.model, robot.data, q, dq, tau)
    y2 = true_task_acceleration(robot, task, q, dq, ddq)
    return np.max(np.abs(y2 - v)) / max(1.0, np.max(np.abs(v)))


def test_applicable_tasks_are_the_expected_ones():
    names = {pat: [n for n, _ in applicable_tasks(Robot.from_pattern(pat))]
             for pat in ('PA', 'AAAAA', 'PAPAP')}
    assert names['PA'] == ['theta_com', 'theta_end', 'collocated',
                           'noncollocated']
    assert 'noncollocated' not in names['AAAAA']       # no passive joint
    assert 'noncollocated' not in names['PAPAP']       # m = 3 > l = 2
    assert 'com_polar' in names['PAPAP']


@pytest.mark.parametrize('pattern', PATTERNS)
@pytest.mark.parametrize('null_space', ['none', 'min_torque'])
def test_law_torque_through_aba_gives_commanded_task_acceleration(
        pattern, null_space):
    """Theorem 1 (and 2 with min-torque): y'' = v at 200 random states and
    random v per task space, tau exactly 0 on every passive joint."""
    robot = Robot.from_pattern(pattern)
    rng = np.random.default_rng(1000 + 10 * PATTERNS.index(pattern)
                                + NULL_SPACE_MODES.index(null_space))
    tasks = applicable_tasks(robot)
    assert len(tasks) >= 4
    states = 200
    checked = {name: 0 for name, _ in tasks}
    worst = {name: 0.0 for name, _ in tasks}
    for _ in range(states):
        q, dq = random_state(rng, robot.n)
        for name, task in tasks:
            v = random_v(rng, task.evaluate(robot, q, dq).y.size)
            sol = task_space_pfl(robot, q, dq, task, v, null_space=null_space)
            assert np.all(sol.tau[robot.passive] == 0.0)
            if not sol.rank_ok:
                continue
            checked[name] += 1
            worst[name] = max(worst[name], y_err(robot, task, q, dq,
                                                 sol.tau, v))
    for name, _ in tasks:
        # generic random states satisfy the rank condition (5)
        assert checked[name] >= 0.98 * states, (name, checked[name])
        assert worst[name] <= REL, (name, worst[name])


@pytest.mark.parametrize('pattern', PATTERNS)
def test_law_matches_literal_equations(pattern):
    """pfl_map's affine maps equal eq. (3), (6), (2), (11) written out with
    np.linalg.inv/pinv and block indexing (math_helpers.reference_law)."""
    robot = Robot.from_pattern(pattern)
    rng = np.random.default_rng(2000 + PATTERNS.index(pattern))
    for _ in range(12):
        q, dq = random_state(rng, robot.n)
        for name, task in applicable_tasks(robot):
            p = task.evaluate(robot, q, dq).y.size
            v = random_v(rng, p)
            ref = rng.normal(0.0, 10.0, robot.actuated.size)
            alpha = rng.uniform(0.2, 2.0)
            for mode in NULL_SPACE_MODES:
                law = pfl_map(robot, q, dq, task, null_space=mode,
                              ddq2_ref=ref, alpha=alpha)
                want = reference_law(robot, q, dq, task, v, null_space=mode,
                                     ddq2_ref=ref, alpha=alpha)
                got = (law.ddq2(v), law.ddq(v)[robot.passive],
                       law.torque(v), law.Jbar)
                for g, w in zip(got, want):
                    scale = max(1.0, np.max(np.abs(w), initial=0.0))
                    assert np.max(np.abs(g - w), initial=0.0) <= 1e-9 * scale
                sv = np.linalg.svd(want[3], compute_uv=False)
                assert law.sigma_min == pytest.approx(sv[-1], rel=1e-9)


@pytest.mark.parametrize('pattern', ['PAAAA', 'PAPAA'])
def test_min_torque_fallback_when_closed_form_declines(pattern, monkeypatch):
    """When the closed-form least-torque step declines (H ill-conditioned),
    the law falls back to the least-squares one (the minimum-norm map first,
    whose Jbar^+ the undamped min-torque path had skipped): same result."""
    import tspfl_core.pfl as pfl_module
    monkeypatch.setattr(pfl_module, '_least_torque_closed_form',
                        lambda *args: None)
    robot = Robot.from_pattern(pattern)
    task = make_task_space('com_polar')
    rng = np.random.default_rng(2500 + len(pattern))
    for _ in range(10):
        q, dq = random_state(rng, robot.n)
        v = random_v(rng, 2)
        law = pfl_map(robot, q, dq, task, null_space='min_torque')
        want = reference_law(robot, q, dq, task, v, null_space='min_torque')
        for g, w in zip((law.ddq2(v), law.torque(v)), (want[0], want[2])):
            assert np.max(np.abs(g - w)) <= 1e-9 * max(1.0, np.max(np.abs(w)))


@pytest.mark.parametrize('pattern', PATTERNS)
def test_collocated_closed_form(pattern):
    """y = q2: Jbar = I, q2'' = v and
    tau = -M21 M11^-1 (M12 v + h1 + phi1) + M22 v + h2 + phi2."""
    robot = Robot.from_pattern(pattern)
    task = make_task_space('collocated')
    rng = np.random.default_rng(3000 + PATTERNS.index(pattern))
    for _ in range(50):
        q, dq = random_state(rng, robot.n)
        v = random_v(rng, robot.actuated.size)
        law = pfl_map(robot, q, dq, task)
        np.testing.assert_array_equal(law.Jbar, np.eye(robot.actuated.size))
        assert law.sigma_min == pytest.approx(1.0, rel=1e-12)
        assert law.rank_ok
        np.testing.assert_allclose(law.ddq2(v), v, rtol=1e-12, atol=1e-12)
        d = split_dynamics(robot, q, dq)
        if robot.passive.size:
            tau = (-d.M21 @ np.linalg.solve(d.M11, d.M12 @ v + d.h1 + d.phi1)
                   + d.M22 @ v + d.h2 + d.phi2)
        else:
            tau = d.M @ v + d.h + d.phi
        np.testing.assert_allclose(law.torque(v), tau, rtol=1e-10,
                                   atol=1e-10 * max(1, np.abs(tau).max()))


@pytest.mark.parametrize('pattern', [p for p in PATTERNS
                                     if 0 < p.count('P') <= p.count('A')])
def test_noncollocated_closed_form(pattern):
    """y = q1: Jbar = -M11^-1 M12, q2'' = -M12^+ (M11 v + h1 + phi1) (10),
    and the rank condition is rank(M12) = m."""
    robot = Robot.from_pattern(pattern)
    task = make_task_space('noncollocated')
    rng = np.random.default_rng(4000 + PATTERNS.index(pattern))
    for _ in range(50):
        q, dq = random_state(rng, robot.n)
        v = random_v(rng, robot.passive.size)
        law = pfl_map(robot, q, dq, task)
        d = split_dynamics(robot, q, dq)
        np.testing.assert_allclose(law.Jbar, -np.linalg.solve(d.M11, d.M12),
                                   rtol=1e-10, atol=1e-12)
        ddq2 = -np.linalg.pinv(d.M12) @ (d.M11 @ v + d.h1 + d.phi1)
        np.testing.assert_allclose(law.ddq2(v), ddq2, rtol=1e-9,
                                   atol=1e-9 * max(1, np.abs(ddq2).max()))
        np.testing.assert_allclose(law.ddq(v)[robot.passive], v, rtol=1e-9,
                                   atol=1e-9 * max(1, np.abs(v).max()))
        assert law.rank_ok == (np.linalg.matrix_rank(d.M12) ==
                               robot.passive.size)


def test_noncollocated_rank_check_fires_without_inertial_coupling():
    """An Acrobot whose coupling M12 = I2 + m2 (c2^2 + l1 c2 cos q2) vanishes
    at cos q2 = -(I2 + m2 c2^2) / (m2 l1 c2): strong inertial coupling fails
    there, and only there."""
    robot = Robot.from_pattern('PA', mass=1.0, length=1.0, inertia=0.01)
    task = make_task_space('noncollocated')
    q2 = np.arccos(-(0.01 + 0.25) / 0.5)
    dq = np.array([0.3, -0.2])
    law = pfl_map(robot, np.array([0.4, q2]), dq, task)
    assert abs(split_dynamics(robot, [0.4, q2], dq).M12[0, 0]) < 1e-12
    assert not law.rank_ok and law.sigma_min < 1e-12
    sol = task_space_pfl(robot, np.array([0.4, q2]), dq, task, [1.0])
    assert not sol.rank_ok                 # reported to the caller
    for off in (-0.3, 0.3):
        assert pfl_map(robot, np.array([0.4, q2 + off]), dq, task).rank_ok


@pytest.mark.parametrize('pattern', ['AAAAA', 'PAAAA', 'PAPAA',
                                     'PAPAAPAAPA'])
def test_null_space_reference_leaves_task_acceleration_unchanged(pattern):
    """Theorem 2 (11): for random q2''_ref and alpha, y'' = v still holds (by
    aba), while q2'' really changes."""
    robot = Robot.from_pattern(pattern)
    rng = np.random.default_rng(5000 + PATTERNS.index(pattern))
    moved = 0
    for name in ('com_polar', 'theta_com', 'theta_end'):
        task = make_task_space(name)
        for _ in range(40):
            q, dq = random_state(rng, robot.n)
            v = random_v(rng, task.evaluate(robot, q, dq).y.size)
            ref = rng.normal(0.0, 20.0, robot.actuated.size)
            alpha = rng.uniform(0.1, 3.0)
            base = task_space_pfl(robot, q, dq, task, v)
            sol = task_space_pfl(robot, q, dq, task, v, null_space='reference',
                                 ddq2_ref=ref, alpha=alpha)
            assert sol.rank_ok
            assert y_err(robot, task, q, dq, sol.tau, v) <= REL
            dq2 = sol.ddq[robot.actuated] - base.ddq[robot.actuated]
            moved += np.linalg.norm(dq2) > 1e-3
    assert moved == 120


@pytest.mark.parametrize('pattern', ['AAAAA', 'PAAAA', 'PAPAA',
                                     'PAPAAPAAPA'])
def test_min_torque_is_no_larger_than_minimum_norm_law(pattern):
    """'min_torque' gives |tau| <= the minimum-norm law's |tau| for the same
    v, and no null-space step (random directions) lowers it further."""
    robot = Robot.from_pattern(pattern)
    rng = np.random.default_rng(6000 + PATTERNS.index(pattern))
    gains = []
    for name in ('com_polar', 'theta_end'):
        task = make_task_space(name)
        for _ in range(40):
            q, dq = random_state(rng, robot.n)
            v = random_v(rng, task.evaluate(robot, q, dq).y.size)
            t_norm = np.linalg.norm(task_space_pfl(robot, q, dq, task, v).tau)
            law = pfl_map(robot, q, dq, task, null_space='min_torque')
            t_min = np.linalg.norm(law.torque(v))
            assert t_min <= t_norm * (1 + 1e-12)
            gains.append(t_min / t_norm)
            # optimality: perturb q2'' inside null(Jbar)
            Z = np.linalg.svd(law.Jbar)[2][law.Jbar.shape[0]:].T
            d = split_dynamics(robot, q, dq)
            P, A = robot.passive, robot.actuated
            Mbar, bbar = d.M22, d.h2 + d.phi2
            if P.size:
                K = np.linalg.solve(d.M11, np.column_stack(
                    [d.M12, d.h1 + d.phi1]))
                Mbar = Mbar - d.M21 @ K[:, :-1]
                bbar = bbar - d.M21 @ K[:, -1]
            for _ in range(5):
                dz = Z @ rng.normal(0.0, 1.0, Z.shape[1])
                t2 = np.linalg.norm(Mbar @ (law.ddq2(v) + dz) + bbar)
                assert t2 >= t_min * (1 - 1e-12)
    assert np.median(gains) < 0.9        # it does reduce torque, typically


@pytest.mark.parametrize('pattern', ['AAAAA', 'PAAAA', 'PAPAA'])
def test_rank_check_fires_at_straight_poses_and_not_at_generic_ones(pattern):
    """(theta_com, r_com): J_r = 0 wherever the chain is straight (r is
    maximal), at the hanging start q = 0 and upright included."""
    robot = Robot.from_pattern(pattern)
    task = make_task_space('com_polar')
    dq = np.linspace(-1.0, 1.0, robot.n)
    for q1 in (0.0, 0.7, -2.0, np.pi):
        q = np.zeros(robot.n)
        q[0] = q1
        law = pfl_map(robot, q, dq, task)
        assert not law.rank_ok, q1
        assert law.sigma_min < 1e-12
        sol = task_space_pfl(robot, q, dq, task, [0.5, 0.1])
        assert not sol.rank_ok and sol.sigma_min < 1e-12
    rng = np.random.default_rng(7000)
    for _ in range(200):
        q, dq = random_state(rng, robot.n)
        assert pfl_map(robot, q, dq, task).rank_ok
    # a slightly bent pose clears the threshold again
    q = np.zeros(robot.n)
    q[1:] = 0.05
    assert pfl_map(robot, q, dq, task).rank_ok


@pytest.mark.parametrize('mode', NULL_SPACE_MODES)
def test_damped_law_error_bound_and_null_space(mode):
    """Damped pseudo-inverse, lambda: y'' - v = -lambda^2 (Jbar Jbar^T +
    lambda^2)^-1 w, so |y'' - v| <= lambda^2 / (sigma_min^2 + lambda^2) |w|;
    the null-space choice does not change y'' beyond that; at a straight pose
    (rank loss) the damped torque stays bounded and y'' is the same as the
    minimum-norm law's."""
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    rng = np.random.default_rng(8000 + NULL_SPACE_MODES.index(mode))
    for lam in (1e-4, 1e-2):
        for _ in range(60):
            q, dq = random_state(rng, robot.n)
            v = random_v(rng, 2)
            ref = rng.normal(0.0, 10.0, 4)
            sol = task_space_pfl(robot, q, dq, task, v, null_space=mode,
                                 ddq2_ref=ref, damping=lam)
            base = task_space_pfl(robot, q, dq, task, v, damping=lam)
            ddq = pin.aba(robot.model, robot.data, q, dq, sol.tau)
            ddq0 = pin.aba(robot.model, robot.data, q, dq, base.tau)
            y2 = true_task_acceleration(robot, task, q, dq, ddq)
            y20 = true_task_acceleration(robot, task, q, dq, ddq0)
            _, _, _, Jbar = reference_law(robot, q, dq, task, v)
            w = Jbar @ reference_law(robot, q, dq, task, v)[0]  # = w exactly
            s = sol.sigma_min
            bound = lam ** 2 / (s ** 2 + lam ** 2) * np.linalg.norm(w)
            slack = 1e-9 * max(1.0, np.linalg.norm(v))
            assert np.linalg.norm(y20 - v) <= bound * (1 + 1e-6) + slack
            if mode == 'min_torque':
                # among the q2'' with the damped law's y'', least |tau|
                assert np.linalg.norm(y2 - y20) <= slack
                assert (np.linalg.norm(sol.tau) <=
                        np.linalg.norm(base.tau) * (1 + 1e-12))
            elif mode == 'reference':
                # literal (11) with the damped inverse: y'' moves by at most
                # lambda^2 / (sigma^2 + lambda^2) |Jbar ref|
                lim = bound + lam ** 2 / (s ** 2 + lam ** 2) * \
                    np.linalg.norm(Jbar @ ref)
                assert np.linalg.norm(y2 - v) <= lim * (1 + 1e-6) + slack
    q = np.zeros(5)
    dq = np.array([0.5, -0.3, 0.2, 0.1, -0.4])
    v = np.array([1.0, 0.5])
    sol = task_space_pfl(robot, q, dq, task, v, null_space=mode,
                         ddq2_ref=np.ones(4), damping=1e-4)
    base = task_space_pfl(robot, q, dq, task, v, damping=1e-4)
    assert not sol.rank_ok
    assert np.all(np.isfinite(sol.tau)) and np.abs(sol.tau).max() < 1e3
    y2, y20 = (true_task_acceleration(
        robot, task, q, dq, pin.aba(robot.model, robot.data, q, dq, t))
        for t in (sol.tau, base.tau))
    assert abs(y2[0] - v[0]) < 1e-6 * abs(v[0])    # the angle is still served
    if mode == 'min_torque':
        assert np.max(np.abs(y2 - y20)) < 1e-9


def test_least_torque_action_minimises_torque():
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    rng = np.random.default_rng(9000)
    for _ in range(20):
        q, dq = random_state(rng, robot.n)
        law = pfl_map(robot, q, dq, task, null_space='min_torque')
        v = law.least_torque_action()
        r = law.torque(v)
        np.testing.assert_allclose(law.G.T @ r, 0.0,
                                   atol=1e-9 * np.abs(law.g).max())
        for _ in range(5):
            dv = rng.normal(0.0, 1.0, 2)
            assert np.linalg.norm(law.torque(v + dv)) >= np.linalg.norm(r)


def test_pd_task_acceleration_and_angle_wrap():
    task = make_task_space('com_polar')
    v = pd_task_acceleration(task, [0.2, 0.4], [0.1, -0.1], [0.5, 0.45],
                             [0.0, 0.0], [1.0, 2.0], kp=100.0, kd=20.0)
    np.testing.assert_allclose(v, [1.0 - 2.0 + 30.0, 2.0 + 2.0 + 5.0])
    # theta is periodic: the short way round; r is not
    v = pd_task_acceleration(task, [np.pi - 0.1, 0.3], [0.0, 0.0],
                             [-np.pi + 0.1, 0.3], [0.0, 0.0], [0.0, 0.0],
                             kp=[10.0, 1.0], kd=0.0)
    np.testing.assert_allclose(v, [2.0, 0.0], atol=1e-12)


def test_torque_limits_reported_and_clipped():
    tau, sat = apply_torque_limits([3.0, -1.0, -2.5], [2.0, 2.0, 2.0],
                                   clip=False)
    np.testing.assert_array_equal(tau, [3.0, -1.0, -2.5])
    np.testing.assert_array_equal(sat, [True, False, True])
    tau, sat = apply_torque_limits([3.0, -1.0, -2.5], [2.0, 2.0, 2.0],
                                   clip=True)
    np.testing.assert_array_equal(tau, [2.0, -1.0, -2.0])
    task = make_task_space('com_polar')
    q = np.array([1.0, 0.5, -0.5, 0.3, 0.2])
    dq = np.zeros(5)
    # passive joints leading (sliced) and interleaved (gathered)
    for pattern in ('PAAAA', 'PAPAA'):
        robot = Robot.from_pattern(pattern)
        free = task_space_pfl(robot, q, dq, task, [30.0, 5.0])
        clipped = task_space_pfl(robot, q, dq, task, [30.0, 5.0], clip=True)
        assert free.saturated.any(), pattern
        assert not free.saturated[robot.passive].any()
        assert np.all(clipped.tau[robot.passive] == 0.0)
        np.testing.assert_array_equal(free.saturated, clipped.saturated)
        np.testing.assert_array_equal(
            free.saturated, np.abs(free.tau) > robot.torque_limits)
        np.testing.assert_array_equal(
            clipped.tau, np.clip(free.tau, -robot.torque_limits,
                                 robot.torque_limits))


@pytest.mark.parametrize('null_space', NULL_SPACE_MODES)
@pytest.mark.parametrize('pattern', ['PAAAA', 'PAPAA'])
def test_hot_path_results_are_complete_frozen_dataclasses(pattern,
                                                          null_space):
    """The law builds its results without the dataclass __init__
    (task_space.frozen_instance): every field is set, equality with a
    normally built instance holds, and they stay frozen."""
    robot = Robot.from_pattern(pattern)
    q, dq = random_state(np.random.default_rng(7), robot.n)
    sol = task_space_pfl(robot, q, dq, make_task_space('com_polar'),
                         [0.5, -0.2], null_space=null_space,
                         ddq2_ref=np.ones(robot.actuated.size))
    for obj in (sol, sol.law, sol.task):
        names = [f.name for f in dataclasses.fields(obj)]
        assert sorted(vars(obj)) == sorted(names), type(obj)
        assert obj == type(obj)(**{k: getattr(obj, k) for k in names})
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, names[0], None)


def test_bad_inputs_raise():
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    q, dq = np.full(5, 0.3), np.zeros(5)
    with pytest.raises(ValueError, match='null_space'):
        pfl_map(robot, q, dq, task, null_space='fastest')
    with pytest.raises(ValueError, match='ddq2_ref'):
        pfl_map(robot, q, dq, task, null_space='reference')
    with pytest.raises(ValueError, match='ddq2_ref'):
        pfl_map(robot, q, dq, task, null_space='reference',
                ddq2_ref=[1.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='v:'):
        task_space_pfl(robot, q, dq, task, [1.0])
    with pytest.raises(ValueError, match='v:'):
        task_space_pfl(robot, q, dq, task, [1.0, np.inf])
    for bad in (np.nan, np.inf, -np.inf):
        qb = q.copy()
        qb[2] = bad
        with pytest.raises(NonFiniteStateError, match='q'):
            pfl_map(robot, qb, dq, task)
        with pytest.raises(NonFiniteStateError, match='dq'):
            task_space_pfl(robot, q, qb, task, [0.0, 0.0])
    with pytest.raises(ValueError, match='shape'):
        pfl_map(robot, q[:4], dq, task)
