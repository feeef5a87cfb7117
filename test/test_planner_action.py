"""The /plan_swing_up action of the planner node, over DDS from another
process: feedback while it plans, the same answer as the service, cancel,
refused and malformed goals, and plan_client on the action."""

import math
import re
import signal
import time

import pytest

from conftest import REPO

pytestmark = pytest.mark.ros

PA = ['--params-file', str(REPO / 'config' / 'pa.yaml')]
# a goal the search cannot reach for a long time: 10 % of the Acrobot's
# torque swings nothing up, and the search goes on to its time limit
ENDLESS = dict(torque_margin=0.9, depth_limit=20000, max_planning_time=600.0)


def start_planner(launch, *params):
    node = launch.command(['planner_node', '--ros-args', *params],
                          name='planner')
    # (numba compiles the kernels first: slow with a cold cache and busy cores)
    node.wait_for_output(r'planning swing-ups for', timeout=240.0)
    return node


class ActionProbe:
    """An in-test node with an action client and a service client."""

    def __init__(self):
        from rclpy.action import ActionClient
        from tspfl_msgs.action import PlanSwingUp as Action
        from ros_probe import Probe
        self.Action = Action
        self.probe = Probe('tspfl_test_action_probe')
        self.client = ActionClient(self.probe.node, Action, 'plan_swing_up')

    def wait_for_server(self, timeout=60.0):
        self.probe.wait_for(self.client.server_is_ready, timeout,
                            'the /plan_swing_up action server')

    def goal(self, **fields):
        g = self.Action.Goal()
        for k, v in fields.items():
            setattr(g, k, v)
        return g

    def send(self, goal, feedback=None, timeout=60.0):
        """The goal handle (accepted or not). As plan_client does, a
        request left unanswered for 2 s is sent again (new goal id): one
        sent right after discovery can be lost."""
        def on_feedback(msg):
            if feedback is not None:
                feedback.append((time.monotonic(), msg.feedback))
        sent = []

        def send_once():
            sent.append(self.client.send_goal_async(
                goal, feedback_callback=on_feedback))
        send_once()
        resend_at = time.monotonic() + 2.0

        def answer():
            nonlocal resend_at
            done = [f.result() for f in sent if f.done()]
            accepted = [h for h in done if h.accepted]
            if accepted or (done and len(done) == len(sent)):
                return (accepted or done)[0]
            if not done and time.monotonic() > resend_at and len(sent) < 5:
                send_once()
                resend_at = time.monotonic() + 2.0
            return None
        return self.probe.wait_for(answer, timeout, 'the goal response')

    def result(self, handle, timeout=300.0):
        future = handle.get_result_async()
        self.probe.wait_for(future.done, timeout, 'the goal result')
        return future.result()

    def call(self, request, timeout=300.0):
        from tspfl_msgs.srv import PlanSwingUp
        return self.probe.call(PlanSwingUp, 'plan_swing_up', request,
                               timeout=timeout)

    def close(self):
        self.client.destroy()
        self.probe.close()


@pytest.fixture
def action_probe():
    p = ActionProbe()
    yield p
    p.close()


def _same_plan(a, b):
    """Two SwingUpPlan messages equal but for their stamps and timing."""
    ja, jb = a.joint_trajectory.points, b.joint_trajectory.points
    assert len(ja) == len(jb) > 0
    for pa, pb in zip(ja, jb):
        assert list(pa.positions) == list(pb.positions)
        assert list(pa.effort) == list(pb.effort)
        assert pa.time_from_start == pb.time_from_start
    assert list(a.feedback_gains) == list(b.feedback_gains)
    assert a.seed == b.seed
    sa, sb = a.statistics, b.statistics
    for name in ('nodes_simulated', 'depth_reached', 'final_goal_error',
                 'goal_level_reached'):
        assert getattr(sa, name) == getattr(sb, name), name
    assert a.verification == b.verification


def _time_free(message: str) -> str:
    return re.sub(r'\d+\.\d+ s', 'T s', message)


def test_goal_gets_feedback_then_the_service_answer(launch, action_probe):
    from action_msgs.msg import GoalStatus
    from tspfl_msgs.srv import PlanSwingUp
    planner = start_planner(launch, *PA)
    p = action_probe
    p.wait_for_server()
    # many leaves per depth: a search of seconds, so that several feedback
    # messages come during it
    fields = dict(seed=1, nodes_per_depth=1500)
    feedback = []
    handle = p.send(p.goal(**fields), feedback)
    assert handle.accepted
    answer = p.result(handle)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, \
        answer.result.message + planner.describe()
    result = answer.result
    assert result.success and result.error_code == 0
    F = p.Action.Feedback
    search = [fb for _, fb in feedback if fb.phase == F.PHASE_SEARCH]
    assert len(search) >= 2, (len(feedback), planner.describe())
    depths = [fb.depth for fb in search]
    assert depths == sorted(depths) and depths[-1] > depths[0]
    assert all(fb.depth_limit == 200 for fb in search)   # pa.yaml's
    assert all(fb.attempt == 1 for fb in search)
    children = [fb.children_simulated for fb in search]
    assert children == sorted(children) and children[-1] > 0
    assert all(0.0 <= fb.goal_distance <= math.pi for fb in search[1:])
    elapsed = [fb.elapsed for _, fb in feedback]
    assert elapsed == sorted(elapsed)
    # the phases after the search came in order
    phases = [fb.phase for _, fb in feedback]
    assert phases.index(F.PHASE_SEARCH) < phases.index(F.PHASE_CHECKS)
    assert F.PHASE_FEEDBACK_DESIGN in phases
    # the service, asked the same, answers the same: from the plan library
    req = PlanSwingUp.Request(**fields)
    resp = p.call(req)
    assert resp.success == result.success
    assert resp.error_code == result.error_code
    assert resp.goal_level_reached == result.goal_level_reached
    head, _, kept = resp.message.partition(' when first asked): ')
    assert head.startswith('from the plan library (planned in '), resp.message
    assert _time_free(kept) == _time_free(result.message)
    _same_plan(resp.plan, result.plan)
    assert planner.is_running()


def test_cancel_mid_search_then_the_next_goal_succeeds(launch, action_probe):
    from action_msgs.msg import GoalStatus
    planner = start_planner(launch, *PA)
    p = action_probe
    p.wait_for_server()
    feedback = []
    handle = p.send(p.goal(seed=2, **ENDLESS), feedback)
    assert handle.accepted
    F = p.Action.Feedback
    # feedback at depth 3 or more: the search is well under way
    p.probe.wait_for(lambda: any(fb.phase == F.PHASE_SEARCH and fb.depth >= 3
                                 for _, fb in feedback), 120.0,
                     'search feedback at depth 3', on_timeout=planner.describe)
    t_cancel = time.monotonic()
    cancel = handle.cancel_goal_async()
    p.probe.wait_for(cancel.done, 60.0, 'the cancel response')
    assert len(cancel.result().goals_canceling) == 1
    answer = p.result(handle, timeout=60.0)
    latency = time.monotonic() - t_cancel
    # (printed for the record, not asserted: wall time on a shared machine)
    print(f'cancel answered {latency:.3f} s after the request')
    assert answer.status == GoalStatus.STATUS_CANCELED
    result = answer.result
    assert not result.success
    assert result.error_code == p.Action.Result.ERROR_CANCELED
    # where it stopped: 'cancelled after 1.84 s, in the search at depth 12'
    assert re.match(r'cancelled after [\d.]+ s, in the search', result.message), \
        result.message
    # long before the search's own limit (600 s): it stopped on the cancel
    last = feedback[-1][1]
    assert last.elapsed < ENDLESS['max_planning_time'] / 2
    # the node is free at once: the next goal is accepted and succeeds
    handle = p.send(p.goal(seed=1))
    assert handle.accepted
    answer = p.result(handle)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, \
        answer.result.message
    assert answer.result.success
    assert planner.is_running()


def test_busy_planner_rejects_a_second_goal_and_request(launch,
                                                         action_probe):
    from action_msgs.msg import GoalStatus
    from tspfl_msgs.srv import PlanSwingUp
    planner = start_planner(launch, *PA)
    p = action_probe
    p.wait_for_server()
    feedback = []
    first = p.send(p.goal(seed=2, **ENDLESS), feedback)
    assert first.accepted
    p.probe.wait_for(lambda: feedback, 120.0, 'feedback of the first goal')
    second = p.send(p.goal(seed=3))
    assert not second.accepted
    resp = p.call(PlanSwingUp.Request(seed=3), timeout=60.0)
    assert resp.error_code == PlanSwingUp.Response.ERROR_BUSY
    assert 'busy' in resp.message
    first.cancel_goal_async()
    assert p.result(first, timeout=60.0).status == GoalStatus.STATUS_CANCELED
    assert planner.is_running()


BAD_GOALS = [
    (dict(start_position=[1.0, 2.0, 3.0]), 'start_position'),
    (dict(start_position=[0.0, math.nan]), 'start_position'),
    (dict(start_velocity=[0.0, math.inf]), 'start_velocity'),
    (dict(max_planning_time=-1.0), 'max_planning_time'),
    (dict(max_planning_time=math.nan), 'max_planning_time'),
    (dict(depth_limit=10 ** 9), 'depth_limit'),
    (dict(actions_per_dim=-3), 'actions_per_dim'),
    (dict(goal_level=7), 'goal_level'),
    (dict(pruning_alpha=1.5), 'pruning_alpha'),
    (dict(torque_margin=1.0), 'torque_margin'),
]


def test_malformed_goals_answer_what_the_service_answers(launch,
                                                          action_probe):
    from action_msgs.msg import GoalStatus
    from tspfl_msgs.srv import PlanSwingUp
    planner = start_planner(launch, *PA)
    p = action_probe
    p.wait_for_server()
    for fields, name in BAD_GOALS:
        handle = p.send(p.goal(**fields))
        assert handle.accepted
        answer = p.result(handle, timeout=60.0)
        assert answer.status == GoalStatus.STATUS_ABORTED, fields
        res = answer.result
        resp = p.call(PlanSwingUp.Request(**fields), timeout=60.0)
        assert res.error_code == resp.error_code == \
            PlanSwingUp.Response.ERROR_INVALID_REQUEST, fields
        assert res.message == resp.message, fields
        assert res.message.startswith('invalid request: ' + name), \
            res.message
        assert not res.plan.joint_trajectory.points
    assert planner.is_running()


def test_plan_client_in_a_pipe_prints_progress_and_summary(launch):
    planner = start_planner(launch, *PA)
    c = launch.command(['plan_client', '--timeout', '240', '--seed', '1',
                        '--nodes-per-depth', '1500'], name='client')
    assert c.wait(timeout=300.0) == 0, c.describe() + planner.describe()
    text = c.output()
    progress = re.findall(r'^progress: search  depth (\d+)/200  [\d.]+ s  '
                          r'.* children$', text, re.M)
    assert progress, text
    assert re.search(r'^progress: checks ', text, re.M), text
    assert '\r' not in text and '\x1b' not in text   # no terminal codes
    assert re.search(r'^goal succeeded \(\d+ feedback messages\)$', text,
                     re.M), text
    assert 'success: True (ERROR_NONE)' in text
    assert re.search(r'^verified: segments True', text, re.M), text
    # the summary comes after the last progress line
    assert text.rindex('progress: ') < text.index('success: True')


def test_plan_client_ctrl_c_cancels_the_goal(launch):
    planner = start_planner(launch, *PA)
    c = launch.command(['plan_client', '--timeout', '240', '--seed', '2',
                        '--torque-margin', '0.9', '--depth-limit', '20000',
                        '--max-planning-time', '600'], name='client')
    c.wait_for_output(r'^progress: search .*depth \d+', timeout=120.0)
    c.send_signal(signal.SIGINT)
    assert c.wait(timeout=60.0) == 130, c.describe()
    text = c.output()
    assert 'cancelling the goal' in text
    assert 'goal canceled' in text, text
    assert 'success: False (ERROR_CANCELED)' in text, text
    assert re.search(r'message: cancelled after [\d.]+ s', text), text
    # and the planner serves the next request at once
    c = launch.command(['plan_client', '--timeout', '240', '--seed', '1',
                        '--quiet'], name='next')
    assert c.wait(timeout=300.0) == 0, c.describe() + planner.describe()
    assert 'progress:' not in c.output()


def test_balanced_goal_reports_and_cancels_its_refinement(launch,
                                                           action_probe):
    """Goal level 4 with the search's warm start first: feedback from the
    search, then from the refinement (its iterations), and a cancel during
    the refinement answers CANCELED."""
    from action_msgs.msg import GoalStatus
    planner = start_planner(launch, *PA, '-p',
                            'planner:refine.guesses:=[search, linear]')
    p = action_probe
    p.wait_for_server()
    F = p.Action.Feedback
    feedback = []
    handle = p.send(p.goal(seed=1, goal_level=4), feedback)
    assert handle.accepted
    p.probe.wait_for(
        lambda: len([fb for _, fb in feedback
                     if fb.phase == F.PHASE_REFINEMENT]) >= 3, 240.0,
        'three refinement feedback messages', on_timeout=planner.describe)
    handle.cancel_goal_async()
    answer = p.result(handle, timeout=120.0)
    assert answer.status == GoalStatus.STATUS_CANCELED, \
        answer.result.message + planner.describe()
    assert answer.result.error_code == p.Action.Result.ERROR_CANCELED
    refining = [fb for _, fb in feedback if fb.phase == F.PHASE_REFINEMENT]
    iterations = [fb.iteration for fb in refining]
    assert iterations == sorted(iterations)
    # the search came first, and the depth it reached stays in the
    # refinement's feedback (the last search feedback may be older)
    first = next(i for i, (_, fb) in enumerate(feedback)
                 if fb.phase == F.PHASE_REFINEMENT)
    assert feedback[0][1].phase == F.PHASE_SEARCH and first > 0
    assert refining[0].depth >= feedback[first - 1][1].depth > 0
    assert all(fb.depth == refining[0].depth for fb in refining)
    assert planner.is_running()
