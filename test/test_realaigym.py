"""bench/realaigym.py, the RealAIGym v2 protocol: its scores reproduce the
published ones from the published criteria and per-run results, its
success test, its pulses, and the plant it builds on tspfl_core.plant
against RealAIGym's equations of motion."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO

sys.path.insert(0, str(REPO / 'bench'))
import realaigym as rg  # noqa: E402

from tspfl_core.model import Robot  # noqa: E402
from tspfl_core.perturbation import Push  # noqa: E402
from tspfl_core.plant import plant_accel_into  # noqa: E402


def robot(pattern):
    p = rg.PARAMS
    return Robot.from_pattern(pattern, mass=list(p['m']), length=list(p['l']),
                              com_distance=list(p['r']),
                              inertia=list(rg.com_inertia(p['m'], p['r'],
                                                          p['I'])),
                              torque_limit=[rg.TORQUE_LIMIT])


def accel(plant, x, tau):
    n = 2
    out, M = np.empty(n), np.empty((n, n))
    c = plant.chain
    plant_accel_into(np.array(x[:2], float), np.array(x[2:], float),
                     np.array(tau, float), c.inertia, c.beta, c.ggamma,
                     plant.motor, plant.viscous, plant.coulomb,
                     plant.coulomb_velocity, out, M, np.empty(n),
                     np.empty(n), np.empty(n))
    return out


@pytest.mark.parametrize('robot_name', ['acrobot', 'pendubot'])
def test_performance_scores_from_the_published_criteria(robot_name):
    for name, e in rg.PUBLISHED_PERF[robot_name].items():
        s = rg.performance_score(rg.published_perf_criteria(robot_name, name))
        assert f'{s:.3f}' == e[-2], name
        assert s == pytest.approx(e[-1], abs=2e-5)   # criteria are rounded


def test_performance_score_needs_success_and_uses_pi():
    c = rg.published_perf_criteria('acrobot', 'TVLQR')
    assert rg.performance_score({**c, 'success': 0}) == 0.0
    assert rg.performance_score({k: (1 if k == 'success' else 0.0)
                                 for k in c}) == 1.0
    t = dict(success=1, swingup_time=20.0, energy=0.0, tau_cost=0.0,
             tau_smoothness=0.0, velocity_cost=0.0)
    assert rg.performance_score(t) == pytest.approx(1 - math.tanh(math.pi) / 5)


@pytest.mark.parametrize('robot_name', ['acrobot', 'pendubot'])
def test_robustness_scores_from_the_published_runs(robot_name):
    for name, (d, counts, score) in rg.PUBLISHED_ROB[robot_name].items():
        f = rg.fractions_of_pattern(rg.PUBLISHED_PATTERNS[f'{robot_name}_{d}'])
        assert f == rg.published_fractions(robot_name, name), name
        assert tuple(round(100 * f[c], 1) for c in rg.CRITERIA) == \
            rg.PUBLISHED_ROB_PERCENT[(robot_name, name)], name
        assert f'{rg.robustness_score(f):.3f}' == score, name


def test_a_noise_level_passes_with_more_than_half():
    assert rg.level_passed([True] * 6 + [False] * 4)
    assert not rg.level_passed([True] * 5 + [False] * 5)


def test_success_on_the_final_state():
    pi = math.pi
    assert rg.final_success([pi, 0, 0, 0])
    assert rg.final_success([pi + 2 * pi * 3, 0.1, 0.5, -0.5])  # wound
    assert rg.final_success([-pi + 0.3, -0.3 + 4 * pi, 0.99, 0])
    assert not rg.final_success([pi + 0.35, 0, 0, 0])            # strict
    assert not rg.final_success([pi, 0.36, 0, 0])
    assert not rg.final_success([pi, 0, 1.0, 0])
    assert not rg.final_success([0, 0, 0, 0])                    # hanging
    assert not rg.final_success([pi, pi, 0, 0])                  # folded


def test_swingup_time_and_the_criteria_of_a_made_run():
    T = np.arange(5000) * rg.DT
    X = np.zeros((5000, 4))
    X[2500:, 0] = math.pi              # up from t = 5 s
    U = np.zeros((5000, 2))
    U[:, 1] = 1.0
    c = rg.performance_criteria(T, X, U)
    assert c['swingup_time'] == pytest.approx(5.0)
    assert c['success'] == 1
    assert c['tau_cost'] == pytest.approx(T[-1])       # sum dt * 1
    assert c['energy'] == pytest.approx(math.pi * 0.0)  # q1 moved, tau1 = 0
    X[-2, 0] = 0.0                      # down at the second-to-last sample
    assert rg.performance_criteria(T, X, U)['success'] == 0


def test_the_sweeps():
    s = rg.model_sweep()
    assert set(s) == set(rg.MODEL_KEYS)
    assert all(len(v) == 21 for v in s.values())
    assert s['m1r1'][10] == pytest.approx(0.10469204604620541)
    assert s['m2r2'][10] == pytest.approx(0.1599533219099692)
    assert s['b1'][0] == -0.1 and s['cf2'][20] == 0.2
    assert [rg.delay_steps(d) for d in rg.DELAYS] == list(range(21))
    p = rg.varied('m2r2', 1.25 * 0.1599533219099692)
    assert p['m'] == rg.PARAMS['m'] and p['I'] == rg.PARAMS['I']
    assert p['r'][1] == pytest.approx(1.25 * rg.PARAMS['r'][1])
    assert rg.varied('b2', -0.1)['b'] == (0.0, -0.1)


def test_pulse_profiles_and_the_gaussian_convention():
    rng = np.random.default_rng(3)
    for _ in range(20):
        pulses = rg.pulse_profile(rng)
        assert len(pulses) == 6 and sorted(p.joint for p in pulses) == \
            [0, 0, 0, 1, 1, 1]
        mu = sorted(p.center for p in pulses)
        assert 1.0 <= mu[0] and mu[-1] <= 9.0
        assert np.all(np.diff(mu) >= 1.0 - 1e-12)
        assert all(0.5 <= abs(p.amplitude) <= 5.0 for p in pulses)
        assert all(0.05 <= p.sigma <= 0.1 for p in pulses)
    p = pulses[0]
    t = np.linspace(p.center - 0.2, p.center + 0.2, 41)
    theirs = rg.gaussian_profile([p], t)[p.joint]
    push = Push(p.joint, p.amplitude, p.center, p.sigma, 'gaussian')
    assert np.allclose([push.torque(x) for x in t], theirs, rtol=1e-12,
                       atol=1e-12)


def test_the_configs_carry_the_published_robots():
    p = rg.PARAMS
    for name, pattern in rg.ROBOTS.items():
        s = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())
        r = s['/**']['ros__parameters']
        assert r['robot.pattern'] == pattern
        assert r['robot.mass'] == list(p['m'])
        assert r['robot.length'] == list(p['l'])
        assert r['robot.com_distance'] == list(p['r'])
        assert r['robot.inertia'] == pytest.approx(
            list(rg.com_inertia(p['m'], p['r'], p['I'])), rel=1e-15)
        assert r['robot.torque_limit'] == [rg.TORQUE_LIMIT]


def _random_states(rng, k=6):
    return [np.concatenate([rng.uniform(-4, 4, 2), rng.uniform(-8, 8, 2)])
            for _ in range(k)]


def test_the_model_mass_matrix_is_realaigyms():
    """Our COM inertias give RealAIGym's M (about the joints)."""
    from tspfl_core.dynamics import split_dynamics
    rob = robot('PA')
    for q2 in (0.0, 0.7, -2.0, math.pi):
        M = split_dynamics(rob, np.array([0.3, q2]), np.zeros(2)).M
        assert np.allclose(M, rg.mass_matrix(rg.PARAMS, q2), rtol=1e-12,
                           atol=1e-14)


@pytest.mark.parametrize('pattern', ['PA', 'AP'])
@pytest.mark.parametrize('change', [
    {}, {'Ir': 6.287203962819607e-05}, {'Ir': 1e-4, 'b': (0.001, -0.1)},
    {'cf': (0.16, 0.12)}, {'cf': (-0.2, 0.2), 'b': (0.1, 0.001)},
    {'r': (0.25, 1.25 * 0.25569305436052964)},        # m r^2 above I
    {'m': (0.5234602302310271, 1.25 * 0.6255677234174437)},
    {'I': (0.75 * 0.031887199591513114, 1.25 * 0.05086984812807257)},
])
def test_the_plant_is_realaigyms_equations_of_motion(pattern, change):
    p = {**rg.PARAMS, **change}
    plant = rg.plant_of(robot(pattern), p)
    act = pattern.index('A')
    rng = np.random.default_rng(7)
    for x in _random_states(rng):
        tau = np.zeros(2)
        tau[act] = rng.uniform(-6, 6)
        ours = accel(plant, x, tau)
        theirs = rg.realaigym_accel(p, x, tau)
        # (atan(100 q') against the smoothed law differs by rounding only)
        assert np.allclose(ours, theirs, rtol=1e-9, atol=1e-9), (x, ours,
                                                                 theirs)


def test_the_friction_law():
    p = {**rg.PARAMS, 'b': (0.05, -0.02), 'cf': (0.16, -0.12)}
    plant = rg.plant_of(robot('PA'), p)
    for dq in ([0.0, 0.0], [0.004, -0.02], [1.5, -3.0], [-30.0, 0.01]):
        dq = np.array(dq)
        want = np.array(p['b']) * dq + np.array(p['cf']) * np.arctan(100 * dq)
        assert np.allclose(plant.friction(dq), want, rtol=1e-12, atol=1e-15)


def test_the_motor_matrix():
    M = rg.motor_matrix(1e-4)
    assert np.allclose(M, [[37e-4, -6e-4], [-6e-4, 36e-4]])
    assert np.all(np.linalg.eigvalsh(M) > 0)
