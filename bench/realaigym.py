"""The RealAIGym double-pendulum v2 benchmarks' protocol as plain functions
(numpy; no rclpy): the robots' published parameters, the plant they
define on tspfl_core.plant, the v2 performance criteria and score, the
robustness sweeps, success test and score, and the published entries.

RealAIGym is the benchmark of the dfki-ric-underactuated-lab
``double_pendulum`` code (design C.1, model 1.1) and its
``real_ai_gym_leaderboard``. bench/robustness_bench.py runs it with this
project's planner and controller; test/test_realaigym.py checks these
functions against the published scores and the published equations of
motion.

Conventions are RealAIGym's and this project's alike: q1 is link 1's angle
from hanging down, q2 link 2's relative to link 1, up is (pi, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Dict, List, Sequence, Tuple

import numpy as np

#: s, RK4 step and control period of every RealAIGym simulation
DT = 0.002
T_FINAL = 10.0
STEPS = 5000                      # t_final / dt
N_VAR = 21                        # values per swept criterion
REPETITIONS = 10                  # runs per noise level
PULSE_PROFILES = 50

#: design C.1, model 1.1 (Ir, b and cf set to 0 by the v2 scripts)
PARAMS = dict(m=(0.5234602302310271, 0.6255677234174437), l=(0.2, 0.3),
              r=(0.2, 0.25569305436052964),
              I=(0.031887199591513114, 0.05086984812807257),   # about the joint
              b=(0.0, 0.0), cf=(0.0, 0.0), Ir=0.0, gr=6.0, g=9.81)
TORQUE_LIMIT = 6.0                # N m on the actuated joint
ROBOTS = {'acrobot': 'PA', 'pendubot': 'AP'}

#: v2 performance: weights are 1 for these five criteria, normalizations
PERF_NORMALIZE = dict(swingup_time=20.0, energy=60.0, tau_cost=20.0,
                      tau_smoothness=0.1, velocity_cost=400.0)
#: v2 robustness: final state within these of the goal (angles wrapped)
EPS = (0.35, 0.35, 1.0, 1.0)
HEIGHT_FRACTION = 0.9             # performance: tip above 0.9 (l1 + l2)
CRITERIA = ('model', 'vnoise', 'tnoise', 'response', 'delay', 'pulses')
CRITERION_NAMES = dict(model='Model', vnoise='Vel. noise',
                       tnoise='Torque noise', response='Torque resp.',
                       delay='Time delay', pulses='Perturbations')
MODEL_KEYS = ('Ir', 'm1r1', 'I1', 'b1', 'cf1', 'm2r2', 'm2', 'I2', 'b2',
              'cf2')
#: Coulomb smoothing: RealAIGym's cf atan(100 q') is tspfl_core.plant's
#: c (2/pi) atan(q'/v_c) with c = cf pi/2, v_c = 0.01 rad/s
COULOMB_VELOCITY = 0.01


# --- the plant ---------------------------------------------------------------

def motor_matrix(Ir: float, gr: float = PARAMS['gr']) -> np.ndarray:
    """The motors' reflected inertia in RealAIGym's mass matrix (relative
    joint coordinates): M00 += (gr^2 + 1) Ir, M01 -= gr Ir, M11 += gr^2 Ir."""
    return Ir * np.array([[gr * gr + 1.0, -gr], [-gr, gr * gr]])


def com_inertia(m: Sequence[float], r: Sequence[float],
                I_joint: Sequence[float]) -> Tuple[float, float]:
    """RealAIGym's inertias about the joints as tspfl's about the COMs."""
    return tuple(float(I_joint[i] - m[i] * r[i] ** 2) for i in range(2))


def mass_matrix(p: dict, q2: float) -> np.ndarray:
    """RealAIGym's M(q) (DoublePendulumPlant), motor inertia included."""
    m1, m2 = p['m']
    l1 = p['l'][0]
    r2 = p['r'][1]
    I1, I2 = p['I']
    Ir, gr = p['Ir'], p['gr']
    c = math.cos(q2)
    m00 = I1 + I2 + m2 * l1 ** 2 + 2 * m2 * l1 * r2 * c + gr ** 2 * Ir + Ir
    m01 = I2 + m2 * l1 * r2 * c - gr * Ir
    m11 = I2 + gr ** 2 * Ir
    return np.array([[m00, m01], [m01, m11]])


def realaigym_accel(p: dict, x: Sequence[float], tau: Sequence[float]
                    ) -> np.ndarray:
    """q'' of RealAIGym's equations of motion at x = (q1, q2, q1', q2')
    with joint torque tau (2,): M^-1 (G + tau - C q' - F)."""
    q1, q2, d1, d2 = (float(v) for v in x)
    m1, m2 = p['m']
    l1 = p['l'][0]
    r1, r2 = p['r']
    g = p['g']
    s2 = math.sin(q2)
    C = np.array([[-2 * m2 * l1 * r2 * s2 * d2, -m2 * l1 * r2 * s2 * d2],
                  [m2 * l1 * r2 * s2 * d1, 0.0]])
    G = np.array([-m1 * g * r1 * math.sin(q1)
                  - m2 * g * (l1 * math.sin(q1) + r2 * math.sin(q1 + q2)),
                  -m2 * g * r2 * math.sin(q1 + q2)])
    dq = np.array([d1, d2])
    F = np.array(p['b']) * dq + np.array(p['cf']) * np.arctan(100.0 * dq)
    rhs = G + np.asarray(tau, dtype=float) - C @ dq - F
    return np.linalg.solve(mass_matrix(p, q2), rhs)


def plant_of(robot, p: dict):
    """A ``tspfl_core.plant.Plant`` of RealAIGym's parameters ``p`` for the
    two-link ``robot`` (its pattern and limits; its links only draw it).

    The chain's constants are set directly from p: RealAIGym's sweeps give
    m r^2 above the joint inertia at their upper ends (a negative inertia
    about the COM, which a RobotSpec refuses, though M stays positive
    definite) and negative friction, which Plant.make refuses."""
    from tspfl_core.chain import chain_params
    from tspfl_core.plant import Plant
    m = np.array(p['m'], dtype=float)
    l1 = p['l'][0]
    r = np.array(p['r'], dtype=float)
    a = np.array([[r[0], 0.0], [l1, r[1]]])       # lever of COM k about joint i
    beta = np.einsum('k,ki,kj->ij', m, a, a)
    gamma = m @ a
    base = chain_params(robot)
    chain = replace(base, inertia=np.array(p['I'], dtype=float) - m * r * r,
                    beta=beta, gamma=gamma, total_mass=float(m.sum()),
                    gravity=float(p['g']), ggamma=float(p['g']) * gamma)
    return Plant(links=robot, chain=chain, motor=motor_matrix(p['Ir'],
                                                              p['gr']),
                 viscous=np.array(p['b'], dtype=float),
                 coulomb=np.array(p['cf'], dtype=float) * math.pi / 2.0,
                 coulomb_velocity=COULOMB_VELOCITY)


# --- the robustness sweeps -------------------------------------------------

def par_list(x0: float, lo: float = 0.75, hi: float = 1.25,
             n: int = N_VAR) -> np.ndarray:
    return np.linspace(lo, hi, n) * x0


def model_sweep(p: dict = PARAMS) -> Dict[str, np.ndarray]:
    """The 10 model parameters' 21 values each (criterion (a))."""
    m1, m2 = p['m']
    r1, r2 = p['r']
    I1, I2 = p['I']
    return dict(Ir=np.linspace(0.0, 1e-4, N_VAR), m1r1=par_list(m1 * r1),
                I1=par_list(I1), b1=np.linspace(-0.1, 0.1, N_VAR),
                cf1=np.linspace(-0.2, 0.2, N_VAR), m2r2=par_list(m2 * r2),
                m2=par_list(m2), I2=par_list(I2),
                b2=np.linspace(-0.1, 0.1, N_VAR),
                cf2=np.linspace(-0.2, 0.2, N_VAR))


def varied(key: str, value: float, p: dict = PARAMS) -> dict:
    """p with one swept parameter set (m1r1 and m2r2 change r, the mass
    kept; m2 changes the mass alone; the inertias are never recomputed)."""
    q = {k: (list(v) if isinstance(v, tuple) else v) for k, v in p.items()}
    if key == 'Ir':
        q['Ir'] = float(value)
    elif key in ('m1r1', 'm2r2'):
        i = int(key[1]) - 1
        q['r'][i] = float(value) / q['m'][i]
    else:
        i = int(key[-1]) - 1
        name = key[:-1]
        q[name][i] = float(value)
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in q.items()}


VNOISE_LEVELS = np.linspace(0.0, 0.5, N_VAR)     # rad/s, on both velocities
TNOISE_LEVELS = np.linspace(0.0, 1.1, N_VAR)     # N m, on the actuated joint
RESPONSES = np.linspace(0.1, 2.0, N_VAR)         # k of the torque response
DELAYS = np.linspace(0.0, 0.04, N_VAR)           # s, positions and velocities


def delay_steps(delay: float, dt: float = DT) -> int:
    """RealAIGym's int(delay/dt) (0, 1, ..., 20 over DELAYS)."""
    return int(delay / dt)


@dataclass(frozen=True)
class Pulse:
    joint: int          # 0 or 1
    amplitude: float    # N m, peak
    center: float       # s
    sigma: float        # s, the Gaussian's standard deviation


def pulse_profile(rng: np.random.Generator, tmax: float = T_FINAL,
                  n_per_joint: int = 3, min_t_dist: float = 1.0,
                  sigma_minmax=(0.05, 0.1), amplitude_minmax=(0.5, 5.0)
                  ) -> List[Pulse]:
    """One random profile of criterion (f): 2 n_per_joint Gaussian pulses,
    centres at least min_t_dist apart, shuffled over the two joints; each
    a exp(-(t - mu)^2 / (2 sigma^2)), |a| in amplitude_minmax with a
    random sign, sigma in sigma_minmax (RealAIGym's generator, drawn from
    ``rng``)."""
    n = 2 * n_per_joint
    wiggle = (tmax - (n + 1) * min_t_dist) / n
    mu = []
    for i in range(n):
        mu.append((min_t_dist if i == 0 else mu[-1] + min_t_dist)
                  + rng.random() * wiggle)
    mu = np.array(mu)
    rng.shuffle(mu)
    mu = mu.reshape(2, n_per_joint)
    lo, hi = sigma_minmax
    sigma = lo + rng.random((2, n_per_joint)) * (hi - lo)
    a_lo, a_hi = amplitude_minmax
    amp = rng.uniform(-(a_hi - a_lo), a_hi - a_lo, size=(2, n_per_joint))
    amp += a_lo * np.sign(amp)
    return [Pulse(j, float(amp[j, i]), float(mu[j, i]), float(sigma[j, i]))
            for j in range(2) for i in range(n_per_joint)]


def gaussian_profile(pulses: Sequence[Pulse], t: np.ndarray) -> np.ndarray:
    """(2, len(t)) the profile's torque per joint (RealAIGym's array)."""
    out = np.zeros((2, len(t)))
    for p in pulses:
        out[p.joint] += p.amplitude * np.exp(-(t - p.center) ** 2
                                             / (2 * p.sigma ** 2))
    return out


# --- success and scores --------------------------------------------------------

def wrap_angles_top(x: Sequence[float]) -> np.ndarray:
    y = np.array(x, dtype=float)
    y[0] = y[0] % (2 * math.pi)
    y[1] = (y[1] + math.pi) % (2 * math.pi) - math.pi
    return y


def final_success(x_final: Sequence[float], eps=EPS) -> bool:
    """Robustness success: the final state (q1, q2, q1', q2') within eps
    of (pi, 0, 0, 0), angles wrapped, strict."""
    y = wrap_angles_top(x_final)
    return bool(abs(y[0] - math.pi) < eps[0] and abs(y[1]) < eps[1]
                and abs(y[2]) < eps[2] and abs(y[3]) < eps[3])


def level_passed(successes: Sequence[bool]) -> bool:
    """A noise level passes when more than half its repetitions succeed."""
    return float(np.mean(successes)) > 0.5


def robustness_score(fractions: Dict[str, float]) -> float:
    """The mean of the six criterion fractions."""
    return sum(fractions[c] for c in CRITERIA) / len(CRITERIA)


def tip_height(X: np.ndarray, l=PARAMS['l']) -> np.ndarray:
    return -l[0] * np.cos(X[:, 0]) - l[1] * np.cos(X[:, 0] + X[:, 1])


def swingup_time(T: np.ndarray, X: np.ndarray, l=PARAMS['l'],
                 t_final: float = T_FINAL) -> float:
    """The first time from which the tip stays above 0.9 (l1 + l2) to the
    end (RealAIGym's scan backwards from the second-to-last sample)."""
    if T[-1] < 0.99 * t_final:
        return math.inf
    up = tip_height(X, l) > HEIGHT_FRACTION * (l[0] + l[1])
    index = len(T) - 1
    for i in range(len(up) - 2, 0, -1):
        if up[i]:
            index = i
        else:
            break
    return float(T[index])


def performance_criteria(T: np.ndarray, X: np.ndarray, U: np.ndarray,
                         l=PARAMS['l']) -> Dict[str, float]:
    """The v2 performance criteria of a run: T (N,), X (N, 4) the true
    states, U (N, 2) the torque applied from X[k] to X[k+1] (RealAIGym's
    CSV rows: the last state dropped)."""
    t_up = swingup_time(T, X, l)
    dt = np.diff(T)
    dq = np.diff(X[:, :2], axis=0)
    u = U[:-1]
    return dict(
        success=int(t_up < T[-1]), swingup_time=t_up,
        energy=float(np.sum(np.abs(dq * u))),
        max_tau=float(np.max(np.abs(U))),
        tau_cost=float(np.sum(dt * np.sum(u * u, axis=1))),
        tau_smoothness=float(np.std(np.diff(U[:, 0]))
                             + np.std(np.diff(U[:, 1]))),
        velocity_cost=float(np.sum(dt * np.sum(X[:-1, 2:] ** 2, axis=1))))


def performance_score(c: Dict[str, float]) -> float:
    """S = success (1 - 1/5 sum tanh(pi c_i / n_i)) over the five
    criteria of PERF_NORMALIZE."""
    s = sum(math.tanh(math.pi * c[k] / n) for k, n in PERF_NORMALIZE.items())
    return c['success'] * (1.0 - s / len(PERF_NORMALIZE))


def criterion_fraction(criterion: str, results) -> float:
    """The fraction of criterion ``criterion`` from its per-run successes:
    'model' {key: [21 bools]}, 'vnoise'/'tnoise' [21 lists of the
    repetitions' bools] (levels passed / 21), the rest [bools]."""
    if criterion == 'model':
        runs = [s for key in results for s in results[key]]
        return sum(runs) / len(runs)
    if criterion in ('vnoise', 'tnoise'):
        return sum(level_passed(r) for r in results) / len(results)
    return sum(results) / len(results)


def fractions_of_pattern(entry: dict) -> Dict[str, float]:
    """A published entry's six fractions from its per-value patterns."""
    def bits(s):
        return [c == '1' for c in s]

    def levels(s):
        return [[True] * int(k) + [False] * (REPETITIONS - int(k))
                for k in s.split()]
    return dict(
        model=criterion_fraction('model', {k: bits(v) for k, v in
                                           entry['model'].items()}),
        vnoise=criterion_fraction('vnoise', levels(entry['vnoise'])),
        tnoise=criterion_fraction('tnoise', levels(entry['tnoise'])),
        response=criterion_fraction('response', bits(entry['response'])),
        delay=criterion_fraction('delay', bits(entry['delay'])),
        pulses=criterion_fraction('pulses', bits(entry['pulses'])))


# --- the published v2 leaderboards -------------------------------------------------
# (real_ai_gym_leaderboard at 81ea5bc; scores.csv, scores.yml and the
# benchmark_results.pkl of each entry; evolsac ran with a 3 N m limit)

#: name -> (swingup_time, energy, tau_cost, tau_smoothness, velocity_cost,
#: score as printed, score to 5 digits)
PUBLISHED_PERF = {
    'acrobot': {
        'History SAC': (1.000, 8.0777, 1.8037, 0.009547, 88.4966, '0.655', 0.65527),
        'AR-EAPO': (1.394, 8.3228, 1.5170, 0.008077, 117.9616, '0.633', 0.63261),
        'evolsac (3 N m)': (0.964, 9.2606, 2.7130, 0.030048, 96.5628, '0.524', 0.52406),
        'TVLQR': (4.046, 10.4331, 1.8689, 0.015538, 105.8303, '0.504', 0.50423),
        'iLQR Riccati Gains': (4.044, 10.5535, 1.9803, 0.067391, 106.4915, '0.396', 0.39583),
        'iLQR MPC stabilization': (4.858, 11.5416, 2.6822, 0.095628, 110.4038, '0.345', 0.34479),
        'mcpilco': (1.446, 19.4253, 3.2204, 0.096908, 253.5898, '0.316', 0.31648),
    },
    'pendubot': {
        'History SAC': (1.152, 7.6740, 2.3595, 0.007147, 62.0726, '0.682', 0.68238),
        'AR-EAPO': (1.150, 7.7191, 2.4270, 0.010329, 64.3260, '0.659', 0.65885),
        'evolsac (3 N m)': (0.706, 9.8279, 4.3731, 0.013973, 58.1529, '0.596', 0.59597),
        'iLQR Riccati Gains': (4.130, 9.5297, 1.2546, 0.005226, 211.3409, '0.536', 0.53608),
        'TVLQR': (4.130, 9.5317, 1.2566, 0.006820, 211.1212, '0.526', 0.52638),
        'mcpilco': (1.138, 8.3462, 2.4245, 0.053894, 114.2579, '0.480', 0.47979),
        'iLQR MPC stabilization': (4.122, 9.9052, 1.7655, 0.083436, 211.9836, '0.353', 0.35252),
    },
}

#: name -> (published directory, (model /210, vnoise /21, tnoise /21,
#: response /21, delay /21, pulses /50), overall as printed)
PUBLISHED_ROB = {
    'acrobot': {
        'History SAC': ('history_sac', (122, 5, 21, 21, 19, 39), '0.751'),
        'AR-EAPO': ('ar_eapo', (142, 6, 21, 21, 16, 32), '0.727'),
        'evolsac (3 N m)': ('evolsac', (136, 5, 21, 21, 10, 38), '0.687'),
        'TVLQR': ('ilqr_tvlqr', (101, 4, 21, 20, 5, 39), '0.607'),
        'iLQR MPC stabilization': ('ilqr_ilqrmpc_lqr', (14, 2, 19, 11, 1, 21), '0.343'),
        'mcpilco': ('mcpilco', (19, 2, 4, 11, 1, 25), '0.241'),
        'iLQR Riccati Gains': ('ilqr_riccati_lqr', (10, 2, 2, 11, 1, 1), '0.138'),
    },
    'pendubot': {
        'AR-EAPO': ('ar_eapo', (184, 17, 21, 21, 17, 49), '0.913'),
        'evolsac (3 N m)': ('evolsac', (158, 12, 21, 21, 15, 34), '0.786'),
        'History SAC': ('history_sac', (143, 10, 21, 21, 21, 23), '0.770'),
        'TVLQR': ('ilqr_tvlqr_lqr', (132, 19, 21, 21, 9, 32), '0.767'),
        'iLQR MPC stabilization': ('ilqr_ilqrmpc_lqr', (67, 19, 21, 21, 8, 22), '0.674'),
        'mcpilco': ('mcpilco', (52, 16, 13, 20, 6, 41), '0.614'),
        'iLQR Riccati Gains': ('ilqr_riccati_lqr', (11, 8, 2, 18, 3, 0), '0.255'),
    },
}
#: the published leaderboards' percentages (1 decimal), same order
PUBLISHED_ROB_PERCENT = {
    ('acrobot', 'History SAC'): (58.1, 23.8, 100.0, 100.0, 90.5, 78.0),
    ('acrobot', 'AR-EAPO'): (67.6, 28.6, 100.0, 100.0, 76.2, 64.0),
    ('acrobot', 'evolsac (3 N m)'): (64.8, 23.8, 100.0, 100.0, 47.6, 76.0),
    ('acrobot', 'TVLQR'): (48.1, 19.0, 100.0, 95.2, 23.8, 78.0),
    ('acrobot', 'iLQR MPC stabilization'): (6.7, 9.5, 90.5, 52.4, 4.8, 42.0),
    ('acrobot', 'mcpilco'): (9.0, 9.5, 19.0, 52.4, 4.8, 50.0),
    ('acrobot', 'iLQR Riccati Gains'): (4.8, 9.5, 9.5, 52.4, 4.8, 2.0),
    ('pendubot', 'AR-EAPO'): (87.6, 81.0, 100.0, 100.0, 81.0, 98.0),
    ('pendubot', 'evolsac (3 N m)'): (75.2, 57.1, 100.0, 100.0, 71.4, 68.0),
    ('pendubot', 'History SAC'): (68.1, 47.6, 100.0, 100.0, 100.0, 46.0),
    ('pendubot', 'TVLQR'): (62.9, 90.5, 100.0, 100.0, 42.9, 64.0),
    ('pendubot', 'iLQR MPC stabilization'): (31.9, 90.5, 100.0, 100.0, 38.1, 44.0),
    ('pendubot', 'mcpilco'): (24.8, 76.2, 61.9, 95.2, 28.6, 82.0),
    ('pendubot', 'iLQR Riccati Gains'): (5.2, 38.1, 9.5, 85.7, 14.3, 0.0),
}
#: targets of this project's controller
TARGETS = dict(acrobot=0.80, pendubot=0.93)
RUNS = dict(model=210, vnoise=21, tnoise=21, response=21, delay=21,
            pulses=50)


def published_fractions(robot: str, name: str) -> Dict[str, float]:
    counts = PUBLISHED_ROB[robot][name][1]
    return {c: counts[i] / RUNS[c] for i, c in enumerate(CRITERIA)}


def published_median(robot: str) -> Dict[str, float]:
    names = PUBLISHED_ROB[robot]
    return {c: float(np.median([published_fractions(robot, n)[c]
                                for n in names])) for c in CRITERIA}


def published_best(robot: str) -> Dict[str, float]:
    names = PUBLISHED_ROB[robot]
    return {c: max(published_fractions(robot, n)[c] for n in names)
            for c in CRITERIA}


def published_perf_criteria(robot: str, name: str) -> Dict[str, float]:
    t, e, tc, ts, vc, _, _ = PUBLISHED_PERF[robot][name]
    return dict(success=1, swingup_time=t, energy=e, tau_cost=tc,
                tau_smoothness=ts, velocity_cost=vc)


#: the per-value successes of each published robustness entry (their
#: benchmark_results.pkl): model bits per parameter (21 values in sweep
#: order), vnoise/tnoise successes of 10 per level, response, delay and
#: pulses bits
PUBLISHED_PATTERNS = {
    'acrobot_ar_eapo': dict(
        model=dict(Ir='111111111111111111111',
                   m1r1='000000001111111111111',
                   I1='111111111111111111110',
                   b1='110000001111111110000',
                   cf1='000000000110000000000',
                   m2r2='111111111111000000000',
                   m2='011111111111100000000',
                   I2='000011111111111111110',
                   b2='111111111111111111111',
                   cf2='011111111111111000000'),
        vnoise='10 10 9 10 6 8 2 1 0 2 1 0 2 1 0 1 1 0 0 0 1',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 9 10 10 10 10 10',
        response='111111111111111111111', delay='111111111111111100000',
        pulses='11110010110111010010111011011101011101001110110101'),
    'acrobot_evolsac': dict(
        model=dict(Ir='111111111111100000000',
                   m1r1='000001111111111111111',
                   I1='111111111111110000001',
                   b1='000000000111111000000',
                   cf1='010000010110000000000',
                   m2r2='010101111111100000000',
                   m2='111111111111111110000',
                   I2='000000001111111111111',
                   b2='111111111111111111111',
                   cf2='111111111111111111111'),
        vnoise='10 9 8 3 5 6 7 2 2 0 1 1 0 0 0 0 0 0 0 0 1',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 9 10 10 10 9 10',
        response='111111111111111111111', delay='111111111100000000000',
        pulses='01011111101110111111111111100001110111111111101010'),
    'acrobot_history_sac': dict(
        model=dict(Ir='111111111111111110111',
                   m1r1='000000000111110111110',
                   I1='111111111111111111010',
                   b1='000000011111100000000',
                   cf1='000000000010000000000',
                   m2r2='101001101010000000000',
                   m2='011111111111000000000',
                   I2='000000111111111111110',
                   b2='111111111111111111111',
                   cf2='101100111111111010010'),
        vnoise='10 10 7 8 7 1 2 1 0 0 0 0 0 0 2 0 2 0 0 0 0',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 8 7 9 8 7 10 10 8 7 7',
        response='111111111111111111111', delay='111111111111111111100',
        pulses='11111111111110001110111110110011111111010110111110'),
    'acrobot_ilqr_ilqrmpc_lqr': dict(
        model=dict(Ir='100000000000000000000',
                   m1r1='000000000110000000000',
                   I1='000000000010000000000',
                   b1='000000000010000000000',
                   cf1='000000000010000000000',
                   m2r2='000000000010000000000',
                   m2='000000000010000000000',
                   I2='000000000010000000000',
                   b2='000000000110000000000',
                   cf2='000000000110100000000'),
        vnoise='10 9 5 5 1 1 3 1 1 0 1 0 0 1 0 0 0 0 0 0 0',
        tnoise='10 10 9 10 9 8 9 9 9 7 7 6 8 8 8 8 7 4 5 6 8',
        response='000000000111111111110', delay='100000000000000000000',
        pulses='00010100100101110000100011100100000001101111110010'),
    'acrobot_ilqr_riccati_lqr': dict(
        model=dict(Ir='100000000000000000000',
                   m1r1='000000000010000000000',
                   I1='000000000010000000000',
                   b1='000000000010000000000',
                   cf1='000000000010000000000',
                   m2r2='000000000010000000000',
                   m2='000000000010000000000',
                   I2='000000000010000000000',
                   b2='000000000010000000000',
                   cf2='000000000010000000000'),
        vnoise='10 10 2 3 4 1 0 0 0 0 1 0 0 0 0 0 0 0 0 0 0',
        tnoise='10 8 4 4 1 1 2 0 3 0 2 1 0 0 2 0 0 0 0 0 2',
        response='000000000111111111110', delay='100000000000000000000',
        pulses='00000000000000000000000000000001000000000000000000'),
    'acrobot_ilqr_tvlqr': dict(
        model=dict(Ir='111111111111000000000',
                   m1r1='000000001111111111111',
                   I1='001111111111110000000',
                   b1='000000000111100000000',
                   cf1='000000000010000000000',
                   m2r2='000000011111000000000',
                   m2='000000001111111000000',
                   I2='000000111111100000011',
                   b2='000111111111111111111',
                   cf2='111111111111111111110'),
        vnoise='10 10 6 9 5 4 2 0 2 0 0 1 0 0 0 0 1 0 0 0 0',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10',
        response='111111111111111111110', delay='111100010000000000000',
        pulses='01111111111101110111010110111110101110111101111110'),
    'acrobot_mcpilco': dict(
        model=dict(Ir='100000000000000000000',
                   m1r1='000000000101000100000',
                   I1='000000000010000000000',
                   b1='000000000010000000000',
                   cf1='000000000010000000000',
                   m2r2='000000000010000000000',
                   m2='000000000011110000010',
                   I2='000000101100000000000',
                   b2='000000000010000000000',
                   cf2='000000000011000000000'),
        vnoise='4 7 5 5 6 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0',
        tnoise='10 9 8 8 5 4 3 3 2 5 1 3 2 2 2 3 0 2 0 1 2',
        response='000000010011111111101', delay='100000000000000000000',
        pulses='10010000010111001101100011110100110000010011101111'),
    'pendubot_ar_eapo': dict(
        model=dict(Ir='111111111111111111111',
                   m1r1='111111111111111111111',
                   I1='111111111111111111111',
                   b1='111111111111111111111',
                   cf1='111111111111111111111',
                   m2r2='001111111111111111100',
                   m2='000011111111111111111',
                   I2='000111111111111111111',
                   b2='011111111111111100000',
                   cf2='111111111111000000000'),
        vnoise='10 10 10 10 10 10 10 10 9 10 9 10 9 10 9 8 6 5 1 2 1',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10',
        response='111111111111111111111', delay='111111111111111110000',
        pulses='11111111111111111111111111011111111111111111111111'),
    'pendubot_evolsac': dict(
        model=dict(Ir='111111111111111111111',
                   m1r1='111111111111111111111',
                   I1='011111111111111111111',
                   b1='111111111111111111111',
                   cf1='111111111111111111111',
                   m2r2='000011001111111110000',
                   m2='001011011111011111110',
                   I2='111111110111111101100',
                   b2='000100001110000000000',
                   cf2='000110011111000000000'),
        vnoise='10 10 10 10 10 10 10 8 9 10 8 6 3 2 2 1 0 2 1 0 3',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10',
        response='111111111111111111111', delay='111111111111010000011',
        pulses='11110111111111110000111010001110101111000011111011'),
    'pendubot_history_sac': dict(
        model=dict(Ir='111111111111111111111',
                   m1r1='111111111111111111111',
                   I1='111111111111111111111',
                   b1='111111111111111111111',
                   cf1='111111111111111111000',
                   m2r2='000000011111100000000',
                   m2='000100111111100000000',
                   I2='000000001111111000110',
                   b2='001101001111001100000',
                   cf2='010110111111000000000'),
        vnoise='10 10 10 10 10 9 6 4 8 9 6 2 0 5 3 2 4 1 2 3 1',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10',
        response='111111111111111111111', delay='111111111111111111111',
        pulses='00000000111001001111100101111100100101001010011001'),
    'pendubot_ilqr_ilqrmpc_lqr': dict(
        model=dict(Ir='110000000000000001111',
                   m1r1='111111111111111111111',
                   I1='000011111111000000000',
                   b1='000000000111111000000',
                   cf1='000000011111111111100',
                   m2r2='000000000010000000000',
                   m2='000000000010000000000',
                   I2='000000000010100000000',
                   b2='000000011111000000000',
                   cf2='000001011110000000000'),
        vnoise='10 10 10 10 10 10 10 9 9 9 9 7 7 7 6 7 7 7 7 5 4',
        tnoise='10 10 10 10 10 10 10 10 10 9 10 10 10 10 10 10 9 9 10 10 9',
        response='111111111111111111111', delay='111111110000000000000',
        pulses='00110011100101011010111100001101000010100011000100'),
    'pendubot_ilqr_riccati_lqr': dict(
        model=dict(Ir='100000000000000000000',
                   m1r1='000000000010000000000',
                   I1='000000000110000000000',
                   b1='000000000010000000000',
                   cf1='000000000010000000000',
                   m2r2='000000000010000000000',
                   m2='000000000010000000000',
                   I2='000000000010000000000',
                   b2='000000000010000000000',
                   cf2='000000000010000000000'),
        vnoise='10 10 10 7 10 7 6 8 5 5 2 3 1 3 1 1 1 1 2 3 1',
        tnoise='10 7 3 1 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0',
        response='001111111111111111110', delay='111000000000000000000',
        pulses='00000000000000000000000000000000000000000000000000'),
    'pendubot_ilqr_tvlqr_lqr': dict(
        model=dict(Ir='111111111110000000000',
                   m1r1='111111111111111111111',
                   I1='111111111111111111111',
                   b1='111111111111111111111',
                   cf1='011111111111111000000',
                   m2r2='000000001111111111100',
                   m2='000000001111111111110',
                   I2='111111111111100000000',
                   b2='000000001111110000000',
                   cf2='000000000110000000000'),
        vnoise='10 10 10 10 10 10 9 9 10 8 7 8 6 5 7 6 7 6 7 7 4',
        tnoise='10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10 10',
        response='111111111111111111111', delay='111111110000000010000',
        pulses='10010110111111111111101010001011001110100101110011'),
    'pendubot_mcpilco': dict(
        model=dict(Ir='111111110000000000000',
                   m1r1='000000011111100000000',
                   I1='111111111111111100111',
                   b1='000000000010100000000',
                   cf1='000000000010001100000',
                   m2r2='000000000111000000000',
                   m2='000000000011000000000',
                   I2='000000101111100000000',
                   b2='000000000010100000000',
                   cf2='000000000010000000000'),
        vnoise='10 10 10 10 10 10 10 10 8 8 9 9 7 7 5 6 6 4 5 0 0',
        tnoise='10 10 10 10 9 10 10 7 6 9 9 6 5 5 4 5 6 4 3 4 5',
        response='011111111111111111111', delay='111111000000000000000',
        pulses='11101111110111011111111101101111011111011110101111'),
}
