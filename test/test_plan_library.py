"""The planner's plan library (tspfl_planner.library, no rclpy): its key,
what it keeps, and that a kept plan answers a repeated request with the
first answer, from memory and from its files."""

from dataclasses import replace

import numpy as np
import pytest

from tspfl_core.goals import GoalSpec
from tspfl_core.model import Robot, make_spec
from tspfl_planner.balanced import BalanceOptions
from tspfl_planner.library import PlanLibrary, plan_key
from tspfl_planner.planning import VerifyOptions, plan_swing_up
from tspfl_planner.search import SearchOptions

#: config/pa.yaml's Acrobot and its search, to goal level 1
ROBOT = Robot(make_spec('PA', mass=2.0, length=0.2, inertia=0.05,
                        torque_limit=2.0))
SEARCH = SearchOptions(task='theta_com', action_half_width=(1.5,),
                       depth_limit=200, max_time=120.0,
                       goal=GoalSpec(level=1))
Z = np.zeros(2)


def key(q0=Z, dq0=Z, search=SEARCH, seed=1, robot=ROBOT,
        verify=VerifyOptions(), balance=BalanceOptions(), attempts=3):
    return plan_key(robot, q0, dq0, search, seed, verify, balance, attempts)


@pytest.fixture(scope='module')
def outcome():
    out = plan_swing_up(ROBOT, Z, Z, SEARCH, seed=1)
    assert out.success, out.message
    return out


def test_the_key_names_the_whole_question():
    base = key()
    assert key() == base
    others = [key(q0=np.array([0.0, 1e-9])), key(dq0=np.array([0.1, 0.0])),
              key(seed=2), key(attempts=1),
              key(search=replace(SEARCH, depth_limit=100)),
              key(verify=replace(VerifyOptions(), hold=2.0)),
              key(balance=replace(BalanceOptions(), q_weight=1.0)),
              key(robot=Robot(make_spec('PA', mass=2.1, length=0.2,
                                        inertia=0.05, torque_limit=2.0)))]
    assert base not in others
    assert len(set(others)) == len(others)
    # the wall-clock budget is not part of the question
    assert key(search=replace(SEARCH, max_time=5.0)) == base


def assert_same_plan(a, b):
    assert (a.success, a.code, a.level, a.seed) == \
        (b.success, b.code, b.level, b.seed)
    ta, tb = a.plan.trajectory, b.plan.trajectory
    for name in ('t', 'q', 'dq', 'tau'):
        np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name))


def test_a_kept_plan_answers_again_from_memory_and_files(outcome, tmp_path):
    lib = PlanLibrary(tmp_path / 'plans')
    k = key()
    assert lib.answer(k) is None
    lib.put(k, outcome)
    again = lib.answer(k)
    assert_same_plan(again, outcome)
    assert again.message.startswith('from the plan library (planned in ')
    assert outcome.message in again.message
    assert again.planning_time < outcome.planning_time
    # a copy: changing the answer does not change what is kept
    again.plan.trajectory.q[:] = 7.0
    assert_same_plan(lib.answer(k), outcome)
    # a planner started again reads the file
    fresh = PlanLibrary(tmp_path / 'plans')
    assert_same_plan(fresh.answer(k), outcome)
    assert fresh.hits == 1


def test_failures_are_not_kept_and_bad_files_are_misses(outcome, tmp_path):
    lib = PlanLibrary(tmp_path)
    lib.put('failed', replace(outcome, success=False))
    assert lib.answer('failed') is None
    (tmp_path / 'damaged.pkl').write_bytes(b'\x80\x05not a pickle')
    assert PlanLibrary(tmp_path).answer('damaged') is None
    # a file renamed to another key does not answer it
    lib.put('a' * 32, outcome)
    (tmp_path / ('a' * 32 + '.pkl')).rename(tmp_path / ('b' * 32 + '.pkl'))
    assert PlanLibrary(tmp_path).answer('b' * 32) is None


def test_capacity_keeps_the_newest(outcome, tmp_path):
    lib = PlanLibrary(tmp_path, capacity=2)
    for name in ('k1', 'k2', 'k3'):
        lib.put(name, outcome)
    assert sorted(p.stem for p in tmp_path.glob('*.pkl')) == ['k2', 'k3']
    assert lib.answer('k1') is None
    assert lib.answer('k3') is not None
    with pytest.raises(ValueError, match='library.capacity'):
        PlanLibrary(tmp_path, capacity=0)


def test_memory_only_library(outcome):
    lib = PlanLibrary(None)
    lib.put('k', outcome)
    assert_same_plan(lib.answer('k'), outcome)
