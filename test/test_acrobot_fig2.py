"""The Acrobot experiment of Fig. 2, briefly (no plotting)."""

from __future__ import annotations

import numpy as np
import pytest

from tspfl_core.experiments.acrobot_fig2 import REFERENCES, acrobot, run


@pytest.mark.parametrize('reference, de0', [('constant', 0.0),
                                            ('sine', 2.0)])
def test_theta_end_tracks_with_exact_pd_error_dynamics(reference, de0):
    """With y'' = v exactly (Theorem 1), the tracking error e = y_d - y obeys
    e'' + Kd e' + Kp e = 0; from hanging at rest e(0) = 1 and
    e'(0) = y_d'(0), so with Kp = 100, Kd = 20 (double root -10):
    e(t) = (1 + (e'(0) + 10) t) exp(-10 t). The simulated run must follow
    it (to RK4 accuracy), and its RMS error after the start-up transient
    (t >= 0.6 s, where the ideal error is below 0.018 rad) is the ideal
    curve's. (0.8 s runs here; the full 10 s runs are the script's.)"""
    r = run('theta_end', reference, duration=0.8, settle=0.6)
    e_ideal = (1.0 + (de0 + 10.0) * r.t) * np.exp(-10.0 * r.t)
    e = r.y_d - r.y
    assert np.abs(e - e_ideal).max() < 1e-7
    settled = r.t >= 0.6
    rms_ideal = np.sqrt(np.mean(e_ideal[settled] ** 2))
    assert r.rms_settled == pytest.approx(rms_ideal, abs=1e-7)
    assert r.rms_settled < 0.02
    assert r.rank_failures == 0
    assert r.y_d[0] == REFERENCES[reference](0.0)[0]


def test_digital_controller_tracks_less_well():
    """Holding the torque over 1 ms steps breaks y'' = v between samples:
    the same run then departs from the ideal error curve by ~1e-3 rad."""
    r = run('theta_end', 'constant', duration=0.8, hold=True)
    e_ideal = (1.0 + 10.0 * r.t) * np.exp(-10.0 * r.t)
    dev = np.abs((r.y_d - r.y) - e_ideal).max()
    assert 1e-4 < dev < 1e-2


def test_acrobot_has_the_long_second_link():
    robot = acrobot()
    assert robot.pattern == 'PA'
    assert robot.spec.lengths[1] >= 2 * robot.spec.lengths[0]
