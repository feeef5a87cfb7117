"""The paper's Acrobot experiment (Shkolnik & Tedrake, Section IV, Fig. 2).

An Acrobot (PA) whose second link is much longer than its first tracks a
task-space output with the task-space PFL law (Theorem 1) and PD on y,
torque unconstrained:

    y = theta_end (pivot to end effector)  or  y = theta_com (pivot to COM)
    theta_d(t) = 1                          or  theta_d(t) = 1 + 0.5 sin(4 t)
    v = y_d'' + Kd (y_d' - y') + Kp (y_d - y)

The paper reports that both outputs are tracked, but with y = theta_com the
actuated link spins, while with y = theta_end and a long second link the
arm only oscillates along the commanded line. Run::

    python -m tspfl_core.experiments.acrobot_fig2 [--out docs/figures]

which prints the RMS tracking errors and writes PNGs of y_d and y over time
(and q2, the actuated joint, unwrapped) to ``--out``.

Robot (the paper gives no Acrobot parameters): uniform rods, link 1 of
1 m and 1 kg, link 2 of 2 m and 1 kg, COM at mid-link, inertia m l^2 / 12
about the COM, g = 9.81 m/s^2, starting hanging at rest (q = 0). Gains
Kp = 100 1/s^2, Kd = 20 1/s (critically damped, 10 rad/s).

Integration: RK4 at dt = 1 ms with the law evaluated at every RK4 stage,
i.e. the continuous-time closed loop the paper's Theorem 1 is about. With
``--hold`` the law runs instead as a 1 kHz digital controller whose torque
is held over each step (tspfl_core.dynamics.simulate); y'' = v then holds
only at the sampling instants, and the tracking error grows with the joint
speeds (O(dt): halving dt halves it), which matters once a link spins at
100 rad/s.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from typing import Callable, Dict, Tuple

import numpy as np
import pinocchio as pin

from tspfl_core.dynamics import simulate
from tspfl_core.model import Robot
from tspfl_core.pfl import pd_task_acceleration, task_space_pfl
from tspfl_core.task_space import make_task_space, wrap_angle

#: Link 1 and link 2: lengths (m) and masses (kg) of the Acrobot.
LENGTHS = (1.0, 2.0)
MASSES = (1.0, 1.0)
KP = 100.0   # 1/s^2
KD = 20.0    # 1/s
DT = 1e-3    # s
SETTLE = 1.0  # s: the RMS error after the start-up transient is over t >= SETTLE

Reference = Callable[[float], Tuple[float, float, float]]

#: The two desired outputs of Fig. 2: theta_d(t), its rate and acceleration.
REFERENCES: Dict[str, Reference] = {
    'constant': lambda t: (1.0, 0.0, 0.0),
    'sine': lambda t: (1.0 + 0.5 * math.sin(4 * t), 2.0 * math.cos(4 * t),
                       -8.0 * math.sin(4 * t)),
}
REFERENCE_LABELS = {'constant': 'theta_d(t) = 1',
                    'sine': 'theta_d(t) = 1 + 0.5 sin(4t)'}


def acrobot() -> Robot:
    """The PA arm of this experiment (uniform rods, see the module doc)."""
    inertia = [m * l * l / 12.0 for m, l in zip(MASSES, LENGTHS)]
    # 'unconstrained torque': a limit no run comes near, so that the
    # saturation flags stay quiet; the law's torque is never clipped here.
    return Robot.from_pattern('PA', mass=list(MASSES), length=list(LENGTHS),
                              inertia=inertia, torque_limit=1e9)


@dataclass(frozen=True)
class Fig2Run:
    """One simulated run: time (k,), y and y_d (k,), q and q' (k, 2),
    tau (k,) on the actuated joint, and the summary figures."""
    task: str
    reference: str
    t: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    rms: float             # rad, RMS of wrap(y_d - y) over the whole run
    rms_settled: float     # rad, the same over t >= settle (1 s)
    max_abs_tau: float     # N m
    q2_turns: float        # full turns of the actuated joint (unwrapped)
    rank_failures: int     # steps where the rank condition (5) failed


def _closed_loop_rk4(robot, control, duration, dt):
    """RK4 with the controller evaluated at every stage (continuous-time
    closed loop). Returns t (k,), q, dq (k, n) and the torque at each step's
    start (k, n), from hanging at rest."""
    model, data = robot.model, robot.data
    steps = int(round(duration / dt))
    t = np.arange(steps + 1) * dt
    Q = np.zeros((steps + 1, robot.n))
    V = np.zeros_like(Q)
    T = np.zeros_like(Q)

    def f(tk, q, dq):
        tau = robot.full_torque(control(tk, q, dq))
        return dq, pin.aba(model, data, q, dq, tau), tau

    q, dq = Q[0].copy(), V[0].copy()
    for k in range(steps):
        h = dt
        k1q, k1v, T[k] = f(t[k], q, dq)
        k2q, k2v, _ = f(t[k] + h / 2, q + h / 2 * k1q, dq + h / 2 * k1v)
        k3q, k3v, _ = f(t[k] + h / 2, q + h / 2 * k2q, dq + h / 2 * k2v)
        k4q, k4v, _ = f(t[k] + h, q + h * k3q, dq + h * k3v)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        Q[k + 1], V[k + 1] = q, dq
    T[-1] = T[-2] if steps else 0.0
    return t, Q, V, T


def run(task: str = 'theta_end', reference: str = 'constant', *,
        duration: float = 10.0, dt: float = DT, kp: float = KP,
        kd: float = KD, hold: bool = False, settle: float = SETTLE,
        robot: Robot = None) -> Fig2Run:
    """Simulate one case of Fig. 2 (no plotting). ``hold``: torque held
    over each step (a digital controller) instead of the law at every RK4
    stage; ``settle`` (s): start of the window of ``rms_settled``."""
    robot = robot or acrobot()
    space = make_task_space(task)
    ref = REFERENCES[reference]
    rank_failures = 0

    def control(t, q, dq):
        nonlocal rank_failures
        y_d, dy_d, ddy_d = ref(t)
        ts = space.evaluate(robot, q, dq)
        v = pd_task_acceleration(space, ts.y, ts.dy, [y_d], [dy_d], [ddy_d],
                                 kp=kp, kd=kd)
        sol = task_space_pfl(robot, q, dq, space, v)
        rank_failures += not sol.rank_ok
        return sol.tau[robot.actuated]

    if hold:
        tape = simulate(robot, np.zeros(2), np.zeros(2), duration=duration,
                        dt=dt, torque=control)
        t, Q, V, T = tape.t, tape.q, tape.dq, tape.tau
    else:
        t, Q, V, T = _closed_loop_rk4(robot, control, duration, dt)
    y = np.array([space.evaluate(robot, q, dq).y[0] for q, dq in zip(Q, V)])
    y_d = np.array([ref(tk)[0] for tk in t])
    err = wrap_angle(y_d - y)
    settled = t >= settle
    q2 = Q[:, 1]
    return Fig2Run(
        task=task, reference=reference, t=t, y=y, y_d=y_d, q=Q, dq=V,
        tau=T[:, 1], rms=float(np.sqrt(np.mean(err ** 2))),
        rms_settled=float(np.sqrt(np.mean(err[settled] ** 2)))
        if settled.any() else float('nan'),
        max_abs_tau=float(np.abs(T[:, 1]).max()),
        q2_turns=float((q2.max() - q2.min()) / (2 * math.pi)),
        rank_failures=rank_failures)


def plot(runs, path: str, title: str) -> None:
    """y_d and y over time (one row per reference), and q2 unwrapped."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 2, figsize=(10, 2.6 * len(runs)),
                             squeeze=False, constrained_layout=True)
    for (ax_y, ax_q), r in zip(axes, runs):
        ax_y.plot(r.t, r.y_d, color='tab:blue', lw=1.5, label='desired')
        ax_y.plot(r.t, r.y, color='tab:red', lw=1.0, label='actual')
        ax_y.set_ylabel(f'{r.task} (rad)')
        ax_y.set_title(f'{REFERENCE_LABELS[r.reference]}: RMS error '
                       f'{r.rms_settled:.1e} rad (t >= {SETTLE:g} s)',
                       fontsize=9)
        ax_y.legend(loc='lower right', fontsize=8)
        ax_q.plot(r.t, r.q[:, 1], color='tab:purple', lw=1.0,
                  label='q2 (actuated)')
        ax_q.plot(r.t, r.q[:, 0], color='tab:gray', lw=1.0,
                  label='q1 (passive)')
        ax_q.set_ylabel('joint angle (rad)')
        ax_q.set_title(f'q2 spans {r.q2_turns:.2f} turns; max |tau| '
                       f'{r.max_abs_tau:.0f} N m', fontsize=9)
        ax_q.legend(loc='upper left', fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description='Acrobot task-space PFL '
                                 '(Fig. 2 of Shkolnik & Tedrake)')
    ap.add_argument('--out', default=os.path.join('docs', 'figures'),
                    help='directory for the PNGs')
    ap.add_argument('--duration', type=float, default=10.0, help='s')
    ap.add_argument('--hold', action='store_true',
                    help='1 kHz digital controller (torque held over each '
                    'step) instead of the continuous-time closed loop')
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    print(f'Acrobot PA: links {LENGTHS[0]:g} m / {LENGTHS[1]:g} m, '
          f'{MASSES[0]:g} kg / {MASSES[1]:g} kg, uniform rods; '
          f'Kp = {KP:g}, Kd = {KD:g}; dt = {DT * 1e3:g} ms RK4, law '
          f'{"held over each step" if args.hold else "at every RK4 stage"}; '
          f'{args.duration:g} s from hanging at rest; torque unconstrained')
    print(f'{"task":10s} {"reference":28s} {"RMS err":>9s} '
          f'{"RMS t>=1s":>10s} {"max|tau|":>9s} {"q2 turns":>9s} '
          f'{"rank fails":>10s}')
    for task in ('theta_end', 'theta_com'):
        runs = [run(task, ref, duration=args.duration, hold=args.hold)
                for ref in ('constant', 'sine')]
        for r in runs:
            print(f'{r.task:10s} {REFERENCE_LABELS[r.reference]:28s} '
                  f'{r.rms:9.2e} {r.rms_settled:10.2e} '
                  f'{r.max_abs_tau:9.1f} {r.q2_turns:9.2f} '
                  f'{r.rank_failures:10d}')
        suffix = '_hold' if args.hold else ''
        path = os.path.join(args.out, f'acrobot_fig2_{task}{suffix}.png')
        plot(runs, path, f'Acrobot (PA, links {LENGTHS[0]:g} m and '
             f'{LENGTHS[1]:g} m), y = {task}, task-space PFL with PD '
             f'(Kp {KP:g}, Kd {KD:g})')
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
