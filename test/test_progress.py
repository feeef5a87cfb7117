"""Planning progress without DDS: the hook's reports from the search and the
planner, cancel within a depth, the relay's rate, the terminal display."""

import io
import math

import numpy as np
import pytest

from tspfl_planner.progress import PHASES, PlanProgress, ProgressRelay
from tspfl_planner.progress_display import ProgressDisplay, bar, describe


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


# -- PlanProgress --------------------------------------------------------------

def test_progress_fraction_where_a_total_is_known():
    assert PlanProgress('search', depth=10, depth_limit=40).fraction == 0.25
    assert PlanProgress('refinement', iteration=50,
                        iteration_limit=100).fraction == 0.5
    assert PlanProgress('search').fraction is None
    assert PlanProgress('checks', depth=3, depth_limit=4).fraction is None
    with pytest.raises(ValueError, match='phase'):
        PlanProgress('thinking')


# -- the relay -----------------------------------------------------------------

def test_relay_sends_the_latest_report_once_per_period():
    sent, clock = [], FakeClock()
    relay = ProgressRelay(sent.append, period=0.25, clock=clock)
    assert not relay.tick()                   # nothing reported yet
    relay(PlanProgress('search', depth=1))
    assert relay.tick() and sent[-1].depth == 1
    relay(PlanProgress('search', depth=2))
    relay(PlanProgress('search', depth=3))
    clock.t += 0.1
    assert not relay.tick()                   # not due yet
    clock.t += 0.2
    assert relay.tick()
    assert [p.depth for p in sent] == [1, 3]  # the latest, not every report
    # nothing new: the same report again, its elapsed time brought up to date
    clock.t += 0.3
    assert relay.tick()
    assert sent[-1].depth == 3 and sent[-1].elapsed == pytest.approx(0.6)


def test_relay_sends_a_phase_change_at_once():
    sent, clock = [], FakeClock()
    relay = ProgressRelay(sent.append, period=10.0, clock=clock)
    relay(PlanProgress('search', depth=5))
    relay.tick()
    relay(PlanProgress('checks', depth=5))
    assert relay.tick()
    assert [p.phase for p in sent] == ['search', 'checks']


def test_relay_pump_thread_sends_and_stops():
    import threading
    sent = []
    got_two = threading.Event()

    def send(p):
        sent.append(p)
        if len(sent) >= 2:
            got_two.set()
    relay = ProgressRelay(send, period=0.01)
    with relay.running():
        relay(PlanProgress('search', depth=1))
        assert got_two.wait(timeout=30.0)
    n = len(sent)
    relay(PlanProgress('checks'))
    assert not relay._wake.wait(0) or len(sent) == n   # stopped: no sends
    assert len(sent) == n


# -- the search and the planner call the hook ----------------------------------

@pytest.fixture(scope='module')
def acrobot():
    from tspfl_core.model import Robot, make_spec
    # config/pa.yaml's Acrobot
    return Robot(make_spec('PA', mass=2.0, length=0.2, inertia=0.05,
                           torque_limit=2.0))


def _opts(**kw):
    from tspfl_core.goals import GoalSpec
    from tspfl_planner.search import SearchOptions
    base = dict(task='theta_com', action_half_width=(1.5,), depth_limit=200,
                max_time=120.0, goal=GoalSpec(level=1))
    base.update(kw)
    return SearchOptions(**base)


def test_search_reports_each_batch_and_is_unchanged_by_the_hook(acrobot):
    from tspfl_planner.search import search
    z = np.zeros(2)
    reports = []
    with_hook = search(acrobot, z, z, _opts(), seed=1,
                       progress=reports.append)
    without = search(acrobot, z, z, _opts(), seed=1)
    assert with_hook.found and without.found
    np.testing.assert_array_equal(with_hook.q, without.q)
    assert with_hook.stats.children_simulated == \
        without.stats.children_simulated
    assert {p.phase for p in reports} == {'search'}
    depths = [p.depth for p in reports]
    assert depths == sorted(depths) and depths[0] == 1
    assert depths[-1] == with_hook.stats.depth_reached
    assert len(reports) >= depths[-1]         # at least one per depth
    assert all(p.depth_limit == 200 for p in reports)
    children = [p.children_simulated for p in reports]
    assert children == sorted(children)
    assert children[-1] == with_hook.stats.children_simulated
    last = reports[-1]
    assert 0 <= last.goal_distance <= math.pi
    assert math.isfinite(reports[0].best_metric)


def test_search_stops_within_a_depth(acrobot):
    """should_stop is polled between the pieces a depth's children are
    simulated in: a search asked to stop after the first piece of a depth
    simulates no more of it."""
    from tspfl_planner.search import search
    z = np.zeros(2)
    reports = []

    def stop():
        return bool(reports) and reports[-1].depth >= 3
    # lazy evaluation with many leaves: 21 children at depth 1, 441 at
    # depth 2, 9261 at depth 3
    opts = _opts(nodes_per_depth=2000, actions_per_dim=21)
    res = search(acrobot, z, z, opts, seed=1, should_stop=stop,
                 progress=reports.append)
    assert res.stop_reason == 'cancelled' and res.message == 'cancelled'
    assert res.stats.depth_reached == 2 and not res.found
    depths = [p.depth for p in reports]
    assert depths.count(3) == 1                     # one piece of depth 3
    # what the last report said is what was simulated: part of depth 3
    # (its pieces are sized on the simulation rate, so how large a part
    # depends on the machine), not all of its 9261 children
    assert res.stats.children_simulated == reports[-1].children_simulated
    assert 21 + 441 < res.stats.children_simulated < 21 + 441 + 9261
    assert res.stats.children_feasible > res.stats.children_simulated
    assert res.q.shape == (3, 2)       # the path to the best leaf so far


def test_search_ends_within_a_depth_when_its_time_is_up(acrobot):
    """max_time is checked between the pieces of a depth: with N = 101,
    steps of 5 s and every child kept, depth 1 holds 101 children (well
    under a second) and depth 2 10^4 (a minute and more): a 5 s search
    ends within depth 2, and the answer says so."""
    from tspfl_planner.search import search
    z = np.zeros(2)
    reports = []
    opts = _opts(nodes_per_depth=90000, actions_per_dim=101,
                 step_duration=5.0, evaluation='all', max_time=5.0)
    res = search(acrobot, z, z, opts, seed=1, progress=reports.append)
    assert res.stop_reason == 'timeout' and not res.found
    assert 'timed out' in res.message and 'within depth' in res.message
    last = res.stats.depth_reached + 1         # the depth cut short
    assert reports[-1].depth == last
    assert res.stats.children_simulated < res.stats.children_feasible
    assert res.q.shape == (last, 2)


def test_planner_reports_every_phase_and_attempts(acrobot):
    from tspfl_planner.planning import VerifyOptions, plan_swing_up
    z = np.zeros(2)
    reports = []
    # (a budget no machine needs: the budget bounds the checks too)
    out = plan_swing_up(acrobot, z, z, _opts(max_time=3600.0), seed=1,
                        verify=VerifyOptions(), progress=reports.append)
    assert out.success, out.message
    phases = [p.phase for p in reports]
    # the search, then the segment check, the feedback design and the
    # closed-loop check
    firsts = [ph for i, ph in enumerate(phases) if i == 0
              or phases[i - 1] != ph]
    assert firsts == ['search', 'checks', 'feedback_design', 'checks']
    elapsed = [p.elapsed for p in reports]
    assert elapsed == sorted(elapsed)
    assert all(p.attempt == 1 for p in reports)
    after = reports[-1]
    assert after.depth == out.plan.result.stats.depth_reached


@pytest.mark.parametrize('phase,polls,where', [
    ('checks', 1, 'before the segment check'),
    ('checks', 2, 'during the segment check'),
    ('feedback_design', 2, 'during the feedback design'),
    ('closed_loop', 2, 'during the closed-loop check'),
])
def test_planner_cancelled_after_the_search(acrobot, phase, polls, where):
    """should_stop() true at the ``polls``-th poll after ``phase`` began:
    the request ends there, with no plan and no further attempt."""
    from tspfl_planner.planning import ERROR_NO_PLAN, plan_swing_up
    z = np.zeros(2)
    state = {'reports': [], 'polls': None}

    def hook(p):
        state['reports'].append(p.phase)
        checks = state['reports'].count('checks')
        began = (p.phase == phase if phase != 'closed_loop'
                 else p.phase == 'checks' and 'feedback_design' in
                 state['reports'])
        if began and state['polls'] is None and (phase != 'checks'
                                                  or checks == 1):
            state['polls'] = 0

    def stop():
        if state['polls'] is None:
            return False
        state['polls'] += 1
        return state['polls'] >= polls
    out = plan_swing_up(acrobot, z, z, _opts(), seed=1, progress=hook,
                        should_stop=stop, attempts=3)
    assert not out.success and out.code == ERROR_NO_PLAN
    assert out.message == f'cancelled {where}', out.message
    assert out.plan is None and out.seed == 1   # no second attempt


# -- the display ---------------------------------------------------------------

def test_describe_and_bar():
    assert bar(0.5, width=10) == '[#####.....]'
    assert bar(2.0, width=4) == '[####]'
    line = describe(PlanProgress('search', depth=12, depth_limit=48,
                                 best_metric=0.25, goal_distance=1.5,
                                 children_simulated=3000, elapsed=2.5,
                                 attempt=2), with_bar=True)
    assert line.startswith('search (attempt 2)  [#####')
    assert 'depth 12/48  2.5 s  off upright 1.50 rad  metric 0.250  3000 ' \
        'children' in line
    line = describe(PlanProgress('refinement', iteration=3,
                                 iteration_limit=300, cost=12.5,
                                 constraint_violation=1e-3))
    assert 'iteration 3/300' in line and 'violation 1.0e-03' in line
    assert 'metric -' in describe(PlanProgress('search'))
    assert 'plan of depth 7' in describe(PlanProgress('checks', depth=7))
    # a refined plan that needed no search: no depth to name
    assert describe(PlanProgress('checks', elapsed=1.0)) == \
        'checks  the plan  1.0 s'
    assert 'LQR along the plan  ' in describe(
        PlanProgress('feedback_design'))
    # cut to the width on a terminal
    out = io.StringIO()
    ProgressDisplay(out, tty=True, width=30).update(PlanProgress('search'))
    assert len(out.getvalue()) == len('\r') + 30 + len('\x1b[K')
    for phase in PHASES:
        describe(PlanProgress(phase))


def test_display_on_a_terminal_rewrites_one_line():
    out = io.StringIO()
    d = ProgressDisplay(out, tty=True, prefix='> ', width=200)
    for k in range(1, 4):
        d.update(PlanProgress('search', depth=k, depth_limit=10))
    d.finish()
    text = out.getvalue()
    assert text.count('\r') == 3 and text.count('\n') == 1
    assert text.endswith('depth 3/10  0.0 s  off upright - rad  metric -'
                         '  0 children\x1b[K\n')
    assert '[######..............]' in text


def test_display_in_a_pipe_prints_plain_lines_now_and_then():
    out, clock = io.StringIO(), FakeClock()
    d = ProgressDisplay(out, plain_period=1.0, clock=clock)
    assert not d.tty                       # a StringIO is no terminal
    for k in range(1, 11):                 # 10 reports within 0.9 s
        d.update(PlanProgress('search', depth=k))
        clock.t += 0.09
    clock.t = 101.0
    d.update(PlanProgress('search', depth=11))   # 1 s after the first
    d.update(PlanProgress('checks', depth=11))   # a new phase: at once
    d.finish()
    lines = out.getvalue().splitlines()
    assert [line.split()[0] for line in lines] == ['search', 'search',
                                                   'checks']
    assert 'depth 1' in lines[0] and 'depth 11' in lines[1]
    assert '\r' not in out.getvalue()


# -- one request at a time -----------------------------------------------------

def test_busy_slot_one_owner_and_lapsing_pending_claims():
    from tspfl_planner.busy import BusySlot
    clock = FakeClock()
    slot = BusySlot(grace=10.0, clock=clock)
    a, b, c = object(), object(), object()
    assert slot.claim(a) and slot.busy
    assert not slot.claim(b) and not slot.claim(b, pending=True)
    slot.release(b)                       # not the owner: nothing happens
    assert slot.busy
    slot.release(a)
    assert not slot.busy
    # an accepted goal that never starts executing frees the slot after
    # the grace period; one that starts holds it
    assert slot.claim(b, pending=True)
    clock.t += 5.0
    assert not slot.claim(c)
    clock.t += 6.0
    assert slot.claim(c)                  # b's claim lapsed
    assert not slot.start(b)              # too late: b is refused
    slot.release(b)
    assert slot.busy                      # c still holds it
    slot.release(c)
    assert slot.claim(a, pending=True) and slot.start(a)
    clock.t += 100.0
    assert not slot.claim(b)              # running claims never lapse
    slot.release(a)


def test_cancel_messages_say_where():
    from tspfl_planner.progress import cancel_message
    search = PlanProgress('search', depth=12)
    assert cancel_message(1.844, search, 'cancelled') == \
        'cancelled after 1.84 s, in the search at depth 12'
    assert cancel_message(3.1, PlanProgress('checks'),
                           'cancelled during the closed-loop check') == \
        'cancelled after 3.10 s, during the closed-loop check'
    assert cancel_message(0.2, None, 'invalid request: x') == \
        'cancelled after 0.20 s, (invalid request: x)'
    assert cancel_message(0.5, None, 'cancelled') == 'cancelled after 0.50 s'


def test_balanced_request_reports_its_refinement(acrobot):
    """Goal level 4 from the straight line, the search listed after it:
    the refinement's iterations (phase 'refinement': iteration, violation,
    cost), then the checks; the search, not needed, never runs."""
    from tspfl_planner.balanced import BalanceOptions
    from tspfl_core.goals import LEVEL_BALANCED
    from tspfl_planner.planning import plan_swing_up
    from tspfl_planner.refine import RefineOptions
    reports = []
    out = plan_swing_up(
        acrobot, np.zeros(2), np.zeros(2),
        _opts(goal=_opts().goal.__class__(level=LEVEL_BALANCED)), seed=1,
        balance=BalanceOptions(refine=RefineOptions(
            guesses=('linear', 'search'))),
        progress=reports.append)
    assert out.success, out.message
    assert 'search not needed' in out.message
    assert 'from the linear guess' in out.message
    phases = [p.phase for p in reports]
    firsts = [ph for i, ph in enumerate(phases) if i == 0
              or phases[i - 1] != ph]
    assert firsts == ['refinement', 'checks', 'feedback_design', 'checks']
    refining = [p for p in reports if p.phase == 'refinement']
    iterations = [p.iteration for p in refining]
    assert iterations[0] == 0 and iterations == sorted(iterations)
    assert iterations[-1] > 1
    last = refining[-1]
    assert math.isfinite(last.constraint_violation) and \
        math.isfinite(last.cost)
    assert last.depth == 0 and last.children_simulated == 0


def test_balanced_request_runs_the_search_when_the_line_fails(acrobot):
    """Goal level 4 with the straight line first and IPOPT cut at 2
    iterations: the line fails, then the search runs (phase 'search' after
    the first refinement) and its plan is the next warm start."""
    from tspfl_planner.balanced import BalanceOptions
    from tspfl_core.goals import LEVEL_BALANCED
    from tspfl_planner.planning import plan_swing_up
    from tspfl_planner.refine import RefineOptions
    from tspfl_planner.shooting import ShootingOptions
    reports = []
    out = plan_swing_up(
        acrobot, np.zeros(2), np.zeros(2),
        _opts(goal=_opts().goal.__class__(level=LEVEL_BALANCED)), seed=1,
        balance=BalanceOptions(refine=RefineOptions(
            guesses=('linear', 'search'), continuation=False,
            shooting=ShootingOptions(max_iterations=2))),
        progress=reports.append)
    assert not out.success
    assert out.message.startswith('search: '), out.message
    assert 'from the search guess' in out.message, out.message
    phases = [p.phase for p in reports]
    firsts = [ph for i, ph in enumerate(phases) if i == 0
              or phases[i - 1] != ph]
    assert firsts[:3] == ['refinement', 'search', 'refinement'], firsts
    assert reports[-1].children_simulated > 0
