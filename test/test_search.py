"""Algorithm 1 and 2: options, pruning, reproducibility, torque limits, goal
levels, and the verification of the plans it returns."""

import numpy as np
import pinocchio as pin
import pytest

from tspfl_core.dynamics import rk4_step
from tspfl_core.goals import GoalSpec, goal_levels
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_planner import search as search_module
from tspfl_planner.densify import densify
from tspfl_planner.planning import ERROR_NO_PLAN, ERROR_TIMEOUT, plan_swing_up
from tspfl_planner.search import SearchOptions, prune, search
from tspfl_planner.verify import verify_segments

SMALL = SearchOptions(actions_per_dim=5, depth_limit=6, nodes_per_depth=40)


@pytest.mark.parametrize('field,value', [
    ('depth_limit', 10 ** 9), ('depth_limit', 0), ('actions_per_dim', 0),
    ('nodes_per_depth', -1), ('step_duration', 0.0),
    ('step_duration', float('nan')), ('pruning_alpha', 0.0),
    ('torque_margin', 1.0), ('substep', 1.0), ('law', 'fastest'),
    ('action_grid', 'random'), ('task', 'collocated'),
    ('action_half_width', (1.0,)), ('max_time', -1.0),
    ('evaluation', 'some'),
])
def test_absurd_options_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        SearchOptions().with_overrides(**{field: value}).validate()


def test_unknown_option_is_refused():
    with pytest.raises(ValueError, match='bogus'):
        SearchOptions().with_overrides(bogus=1)


def test_paper_defaults_cost():
    """The paper's N = 11, K = 2, p = 2 give B = 242 leaves and 29,282
    children per depth (1.9 million over D = 65)."""
    o = SearchOptions.paper_literal()
    assert o.leaves_per_depth == 242
    assert o.leaves_per_depth * o.actions_per_dim ** o.task_dim == 29282
    assert 65 * 29282 == pytest.approx(1.9e6, rel=0.01)


def test_pruning_keeps_b_and_prefers_the_closest():
    rng = np.random.default_rng(0)
    cost = np.linspace(0.0, 1.0, 1000)
    kept = prune(rng.uniform(size=1000), cost, 100, alpha=1.0)
    assert kept.size == 100 and np.unique(kept).size == 100
    # alpha = 1: key = H/2 * U, biased toward low cost
    assert np.mean(cost[kept]) < 0.4
    # small alpha: nearly uniform, the kept set spans the range
    kept = prune(rng.uniform(size=1000), cost, 100, alpha=0.05)
    assert 0.35 < np.mean(cost[kept]) < 0.65


def _captured_depth(monkeypatch, robot, opts, seed):
    """The arguments of the last depth's evaluation in a search."""
    calls = []
    real = search_module._evaluate_depth

    def spy(*args):
        calls.append(args)
        return real(*args)
    monkeypatch.setattr(search_module, '_evaluate_depth', spy)
    z = np.zeros(robot.n)
    search(robot, z, z, opts, seed=seed)
    return real, calls[-1]


def _kept(kids, u, B, alpha):
    alive = kids.idx[kids.alive]
    return set(alive[prune(u[alive], kids.cost, B, alpha)])


def _best_possible(kids_all, lazy, u, B, alpha):
    """The B children of highest key among all, ranked with the lazy
    normalization (H clipped to [0, 1] for the children it did not
    simulate: that only raises their keys)."""
    lo, hi = lazy.cost.min(), lazy.cost.max()
    H = np.clip(1.0 - (kids_all.cost - lo) / (hi - lo), 0.0, 1.0)
    key = (alpha * H / 2 + 1 - alpha) * u[kids_all.idx[kids_all.alive]]
    return set(kids_all.idx[kids_all.alive][np.argsort(-key)[:B]])


@pytest.mark.parametrize('pattern,seed', [('PAAAA', 3), ('PAPAA', 1)])
def test_lazy_evaluation_keeps_what_algorithm_2_keeps_at_a_real_depth(
        monkeypatch, pattern, seed):
    """At a real depth (paper's N and K), 'lazy' simulates a fraction of the
    children, the same children bit for bit, and keeps the B children of
    highest key among all of them under its normalization; under the
    normalization over all children nearly the same ones."""
    robot = Robot.from_pattern(pattern)
    opts = SearchOptions(energy='com', depth_limit=12)
    # (the search's own call also passes its clock watch: left out here,
    # each batch in one piece)
    evaluate, (o, B, u, simulate, assess, _) = _captured_depth(
        monkeypatch, robot, opts, seed)
    lazy = evaluate(o, B, u, simulate, assess)
    full = evaluate(o.with_overrides(evaluation='all'), B, u, simulate,
                    assess)
    assert full.simulated == u.size
    assert lazy.simulated < 0.3 * u.size
    pos = {c: k for k, c in enumerate(full.idx)}
    common = np.array([pos[c] for c in lazy.idx])
    np.testing.assert_array_equal(full.q[common], lazy.q)
    np.testing.assert_array_equal(full.dq[common], lazy.dq)
    kept = _kept(lazy, u, B, o.pruning_alpha)
    assert _best_possible(full, lazy, u, B, o.pruning_alpha) == kept
    assert len(kept & _kept(full, u, B, o.pruning_alpha)) >= 0.95 * B


@pytest.mark.parametrize('B,alpha,costs', [
    (50, 0.25, 'random'), (50, 1.0, 'random'), (50, 1.0, 'adverse'),
    (50, 0.25, 'adverse'), (1, 0.25, 'random'), (1, 1.0, 'adverse')])
def test_lazy_stop_rule_is_exact_and_keeps_sampling(B, alpha, costs):
    """Synthetic children (every one alive, no goal) whose costs are random,
    or adverse: the best costs at the lowest draws, so that the B kept sit
    deep in the order of U. 'lazy' keeps exactly the B of highest key under
    its normalization, and simulates at least LAZY_MIN_SAMPLE children (one
    child alone would get H = 1 whatever its cost)."""
    rng = np.random.default_rng(B)
    C = 5000
    u = rng.uniform(size=C)
    cost_of = rng.uniform(size=C) if costs == 'random' else u ** 2

    def simulate(idx):
        k = idx.size
        return (idx[:, None].astype(float), np.zeros((k, 1)),
                np.ones(k, bool), np.zeros(k), np.ones(k, int))

    def assess(idx, q, dq, goal_time, counts):
        k = idx.size
        return search_module._Children(
            idx, q, dq, goal_time, counts, np.zeros((k, 1)),
            np.zeros((k, 2)), np.zeros(k, int), np.arange(k), cost_of[idx])
    o = SearchOptions(pruning_alpha=alpha)
    lazy = search_module._evaluate_depth(o, B, u, simulate, assess)
    full = search_module._evaluate_depth(o.with_overrides(evaluation='all'),
                                         B, u, simulate, assess)
    assert search_module.LAZY_MIN_SAMPLE <= lazy.simulated < C
    assert _best_possible(full, lazy, u, B, alpha) == _kept(lazy, u, B,
                                                             alpha)


def test_lazy_and_full_evaluation_both_reach_the_acrobot_goal():
    robot = Robot.from_pattern('PA')
    z = np.zeros(robot.n)
    opts = SearchOptions(task='theta_com', action_half_width=(1.5,),
                         depth_limit=200)
    lazy = search(robot, z, z, opts, seed=0)
    full = search(robot, z, z, opts.with_overrides(evaluation='all'), seed=0)
    assert lazy.found and full.found
    assert lazy.stats.children_simulated <= lazy.stats.children_feasible
    assert full.stats.children_simulated == full.stats.children_feasible


def test_same_seed_same_plan_other_seed_other_plan():
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    a = search(robot, z, z, SMALL, seed=7)
    b = search(robot, z, z, SMALL, seed=7)
    c = search(robot, z, z, SMALL, seed=8)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert not np.array_equal(a.q, c.q)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP'])
def test_torques_within_margin_and_zero_on_passive(pattern):
    robot = Robot.from_pattern(pattern)
    z = np.zeros(robot.n)
    task = 'com_polar' if robot.actuated.size >= 2 else 'theta_com'
    opts = SMALL.with_overrides(task=task, torque_margin=0.25,
                                action_half_width=(1.5, 1.0)[:1 if task ==
                                                            'theta_com' else 2])
    res = search(robot, z, z, opts, seed=1)
    assert res.tau.shape == (opts.depth_limit, robot.n)
    assert np.all(res.tau[:, robot.passive] == 0.0)
    lim = 0.75 * robot.torque_limits[robot.actuated]
    assert np.all(np.abs(res.tau[:, robot.actuated]) <= lim + 1e-12)
    # the chain moved: the centred grid does not sit at rest
    assert np.abs(res.q[-1]).max() > 1e-3


def test_fixed_grid_from_rest_cannot_move():
    """From exact rest, a fixed grid leaves almost nothing
    within the torque limit, and what passes barely moves the chain."""
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    lit = SearchOptions.paper_literal(depth_limit=3)
    res = search(robot, z, z, lit, seed=0)
    ok = res.stats.children_feasible / max(res.stats.candidates, 1)
    assert ok < 0.2


def test_segments_reproduce_knots_with_pinocchio():
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    res = search(robot, z, z, SMALL.with_overrides(depth_limit=10), seed=3)
    plan = densify(robot, res)
    report = verify_segments(robot, plan, fine_step=1e-3, tolerance=1e-4)
    assert report.ok, report.message
    # and a corrupted knot is caught
    res.q[5, 2] += 1e-2
    bad = verify_segments(robot, densify(robot, res), tolerance=1e-4)
    assert not bad.ok and bad.worst_segment in (4, 5)


def test_dense_plan_is_consistent():
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    res = search(robot, z, z, SMALL, seed=2)
    plan = densify(robot, res)
    tr = plan.trajectory
    np.testing.assert_allclose(tr.q[plan.knots], res.q, rtol=0, atol=1e-12)
    # y, y', y'' at the samples are those of the reference task space, with
    # q'' from Pinocchio's forward dynamics under the held torque
    task = make_task_space('com_polar')
    for k in (0, 7, 29, 30, 100, tr.t.size - 2):
        ts = task.evaluate(robot, tr.q[k], tr.dq[k])
        ddq = pin.aba(robot.model, robot.data, tr.q[k], tr.dq[k], tr.tau[k])
        np.testing.assert_allclose(tr.y[k], ts.y, atol=1e-12)
        np.testing.assert_allclose(tr.dy[k], ts.dy, atol=1e-11)
        np.testing.assert_allclose(tr.ddq[k], ddq, atol=1e-9)
        np.testing.assert_allclose(tr.ddy[k], ts.J @ ddq + ts.drift,
                                   atol=1e-9)
    dt = np.diff(tr.t)
    # the held torque reproduces the next dense sample (Pinocchio RK4)
    k = 17
    q1, dq1 = rk4_step(robot, tr.q[k], tr.dq[k], tr.tau[k], dt[k])
    np.testing.assert_allclose(q1, tr.q[k + 1], atol=1e-9)


def test_goal_levels():
    g = GoalSpec()
    n = 5
    up = np.zeros((1, n))
    up[0, 0] = np.pi
    zero = np.zeros((1, n))
    r = 0.5
    # the upright straight pose at rest: balanced (level 4)
    assert goal_levels(g, [np.pi], [r], r, up, zero, np.abs(up))[0] == 4
    # straight and slow but 0.02 rad off the upright, or turning at
    # 0.1 rad/s: level 3, not 4
    off = up.copy()
    off[0, 2] = 0.02
    assert goal_levels(g, [np.pi], [r], r, off, zero, np.abs(off))[0] == 3
    slow = np.zeros((1, n))
    slow[0, 0] = 0.1
    assert goal_levels(g, [np.pi], [r], r, up, slow, np.abs(up))[0] == 3
    # crumpled: COM above the pivot but r_com small
    assert goal_levels(g, [np.pi], [0.2], r, up, zero, np.abs(up))[0] == 0
    # wound: a joint went round once along the way
    wind = np.abs(up).copy()
    wind[0, 3] = 2 * np.pi
    assert goal_levels(g, [np.pi], [r], r, up, zero, wind)[0] == 1
    # bent or fast: level 2, not 3
    bent = up.copy()
    bent[0, 2] = 0.5
    assert goal_levels(g, [np.pi], [r], r, bent, zero, np.abs(bent))[0] == 2
    fast = np.full((1, n), 2.0)
    assert goal_levels(g, [np.pi], [r], r, up, fast, np.abs(up))[0] == 2
    # angle wrap: -pi is upright too
    assert goal_levels(g, [-np.pi + 0.01], [r], r, up, zero, np.abs(up))[0] == 4


def test_outcome_codes_for_no_plan_and_timeout():
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    out = plan_swing_up(robot, z, z, SMALL, seed=0)
    assert not out.success and out.code == ERROR_NO_PLAN
    assert out.plan is not None and out.level == 0
    slow = SearchOptions(max_time=0.05, depth_limit=1000)
    out = plan_swing_up(robot, z, z, slow, seed=0)
    assert not out.success and out.code == ERROR_TIMEOUT
    assert 'timed out' in out.message
    # answered at once: no partial plan densified, no check run
    assert out.plan is None and out.segments is None
    assert out.closed_loop is None


def test_start_state_validation():
    robot = Robot.from_pattern('PAAAA')
    with pytest.raises(ValueError, match='start_position'):
        plan_swing_up(robot, [0.0] * 3, [], SMALL, seed=0)
    with pytest.raises(ValueError, match='start_velocity'):
        plan_swing_up(robot, [], [0, 0, float('nan'), 0, 0], SMALL, seed=0)


def test_com_energy_is_the_energy_of_the_com_motion():
    """search.com_energy from (theta_com, r_com) and their rates equals
    M (|v_com|^2 / 2 + g z_com) from Pinocchio's COM, never exceeds the total
    energy (Koenig: the rest is the links' motion about the COM), and equals
    the goal energy for the straight chain at rest upright."""
    from tspfl_core import kernels
    from tspfl_planner.search import com_energy
    from tspfl_core.dynamics import center_of_mass, total_energy
    robot = Robot.from_pattern('PAPAA')
    p = kernels.chain_params(robot)
    rng = np.random.default_rng(8)
    q = rng.uniform(-3, 3, (20, robot.n))
    dq = rng.normal(0, 3, (20, robot.n))
    y, dy, _, _ = kernels.point_polar_batch(p, q, dq, 'com',
                                            ('angle', 'radius'))
    own = com_energy(p, y, dy)
    mass = sum(robot.spec.masses)
    for b in range(len(q)):
        c, v = center_of_mass(robot, q[b], dq[b])
        expected = mass * (0.5 * v @ v + robot.spec.gravity * c[2])
        assert own[b] == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert own[b] <= total_energy(robot, q[b], dq[b]) + 1e-9
    qu, dqu = robot.upright_state()
    y, dy, _, _ = kernels.point_polar_batch(p, qu[None], dqu[None], 'com',
                                            ('angle', 'radius'))
    assert com_energy(p, y, dy)[0] == pytest.approx(
        kernels.upright_energy(p), rel=1e-12)


@pytest.mark.parametrize('bad', [dict(energy='kinetic'),
                                 dict(internal_weight=-1.0),
                                 dict(integrator='euler'),
                                 dict(tolerance=0.0)])
def test_metric_and_integrator_options_are_validated(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SearchOptions(**bad).validate()
