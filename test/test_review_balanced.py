"""A balanced run end to end, judged on its recorded /joint_states.

``tspfl_bringup --robot pa --goal-level 4 --hold 10 --bag DIR``: the
Acrobot's plan ends upright at rest (about 15-70 s of planning on 2 cores;
the compiled interval functions come from $TSPFL_CACHE_DIR, which the venv
points into .venv), the controller tracks it and then balances 10 s. Then
``tspfl_review`` on the bag, through its summary.json: every link within
0.02 rad of upright at the end, at least 10 s upright after arriving, the
passive effort exactly 0 on every sample, every |effort| within its limit,
and each recorded interval reproduced by Pinocchio's RK4 at 1 ms from the
recorded state and effort. The bringup's own summary computes the same
arrival from the same samples. One test: it is slow.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from conftest import REPO, VENV
from ros_process import Launcher
from test_review import _figure_ok

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BRINGUP = VENV / 'lib' / 'tspfl_bringup' / 'tspfl_bringup'


def test_balanced_acrobot_run_holds_upright_and_its_joint_states_check_out(
        ros_env, tmp_path):
    bag, run_json = tmp_path / 'pa_balanced', tmp_path / 'run.json'
    launcher = Launcher(dict(ros_env, TSPFL_PLAN_LIBRARY=str(tmp_path / 'plans')),
                        log_dir=tmp_path / 'logs', cwd=REPO)
    try:
        proc = launcher.command(
            [BRINGUP, '--robot', 'pa', '--goal-level', '4', '--hold', '10',
             '--bag', bag, '--summary-json', run_json,
             '--log-dir', tmp_path / 'nodes', '--timeout', '1200'],
            name='bringup')
        code = proc.wait(timeout=1500.0)
        out = proc.output()
    finally:
        launcher.stop_all()
    assert code == 0, out
    assert 'plan reaches level 4 (requested 4)' in out, out
    run = json.loads(run_json.read_text())
    assert run['plan_goal_level'] == 4

    review = tmp_path / 'review'
    proc = subprocess.run([VENV / 'bin' / 'tspfl_review', bag, '-o', review,
                           '--no-gif'], capture_output=True, text=True,
                          timeout=900, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'WARNING' not in proc.stdout, proc.stdout
    s = json.loads((review / 'summary.json').read_text())
    b, checks = s['balance'], s['checks']
    print(f"arrived at t = {b['time_arrived']:.3f} s, {b['time_upright']:.1f} s "
          f"upright, final deviation {b['final_deviation']:.2g} rad, COM range "
          f"{b['com_angle_range']:.2f} rad; dynamics mismatch "
          f"{checks['dynamics']['max_position_error']:.2g} rad, "
          f"{checks['dynamics']['max_velocity_error']:.2g} rad/s over "
          f"{checks['dynamics']['intervals']} intervals")
    # balanced: upright at the end, and for 10 s after arriving
    assert b['arrived'] and b['final_deviation'] < 0.02
    assert b['time_upright'] >= 10.0 and b['upright_after_arrival']
    assert b['final_max_rate'] < 0.05
    # it arrived by the plan's end, and the controller balanced from there
    plan = s['plans'][-1]
    assert b['plan_end'] == pytest.approx(plan['duration'], abs=0.01)
    assert b['time_arrived'] <= b['plan_end'] + 1e-9
    assert b['balancing_start'] == pytest.approx(b['plan_end'], abs=0.05)
    # the recorded joint states on their own
    e, d = checks['effort'], checks['dynamics']
    assert e['passive_zero'] and e['passive_max'] == 0.0
    assert e['within_limits'] and e['nonfinite'] == 0
    assert d['intervals'] == s['joint_samples'] - 1 and d['other_periods'] == 0
    assert d['consistent'] and d['failing_intervals'] == 0
    assert max(d['max_position_error'], d['max_velocity_error']) < d['tolerance']
    # the bringup's summary: the same metric on the same samples
    rb = run['balance']
    assert rb['arrived'] and rb['time_upright'] >= 10.0
    assert rb['time_arrived'] == pytest.approx(b['time_arrived'], abs=1e-9)
    assert rb['final_deviation'] < 0.02
    assert 'upright 10 s after arrival' in out
    for text in (proc.stdout, (review / 'summary.txt').read_text()):
        assert 'upright 10 s after arrival' in text
        assert 'check dynamics: consistent' in text
        assert 'passive effort exactly 0 on every sample' in text
    assert _figure_ok(review / 'upright_deviation.png') == 1
