"""The client side of the /plan_swing_up action (plan_client, the bringup):
send a goal, pass its feedback on, wait for the result, cancel on request.
Every wait is bounded; the caller spins its own executor (``spin_once``).

Imports no numba and no kernels: clients start in a fraction of a second.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Optional

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from tspfl_msgs.action import PlanSwingUp as PlanSwingUpAction

from tspfl_planner.progress_msgs import feedback_to_progress

ACTION_NAME = 'plan_swing_up'
Result = PlanSwingUpAction.Result
Goal = PlanSwingUpAction.Goal

ERROR_NAMES = {getattr(Result, k): k for k in dir(Result)
               if k.startswith('ERROR_')}
STATUS_NAMES = {getattr(GoalStatus, k): k[len('STATUS_'):].lower()
                for k in dir(GoalStatus) if k.startswith('STATUS_')}

#: s without an answer to a goal request before it is sent again (with a
#: new goal id), and how many times at most: a request sent right after the
#: server was discovered can be lost while the server has not yet matched
#: the client (DDS discovery runs both ways)
RESEND_AFTER = 2.0
MAX_SENDS = 5
#: s the action server may be missing from the graph while a goal runs
#: before the client stops waiting for its result (a planner that died
#: leaves the graph once DDS notices: at once on a clean exit, within the
#: participant's lease after a SIGKILL)
SERVER_GONE_AFTER = 3.0


class ServerGone(ConnectionError):
    """The action server left the graph while a goal was running."""

#: what a rejected goal is answered with here: the node rejects a goal only
#: while it plans another request
BUSY_MESSAGE = ('busy: the planner rejected the goal, another swing-up is '
                'being planned; try again when it is answered')


def goal_from_request(req) -> Goal:
    """A PlanSwingUp service request as an action goal (the same fields)."""
    goal = Goal()
    for name in Goal.get_fields_and_field_types():
        setattr(goal, name, getattr(req, name))
    return goal


@dataclass
class GoalOutcome:
    accepted: bool
    status: int              # action_msgs/GoalStatus STATUS_*
    result: Result

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status, str(self.status))


def spin_until(spin_once: Callable[[], None], done: Callable[[], bool],
               timeout: float) -> bool:
    """Call ``spin_once()`` until ``done()``; False when ``timeout`` s ran
    out first."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            return False
        spin_once()
    return True


class PlanGoal:
    """One goal at a time on the action ``name`` of ``node``."""

    def __init__(self, node, name: str = ACTION_NAME, callback_group=None):
        self.client = ActionClient(node, PlanSwingUpAction, name,
                                   callback_group=callback_group)
        self.name = name
        self._sends = []
        self.handle = None
        self.feedback_count = 0

    def server_is_ready(self) -> bool:
        return self.client.server_is_ready()

    def run(self, goal: Goal, spin_once, *, timeout: float,
            on_progress: Optional[Callable] = None) -> GoalOutcome:
        """Send ``goal``, call ``on_progress(PlanProgress)`` on each
        feedback, return the outcome. Raises TimeoutError after ``timeout``
        s without an answer (the goal is then still running: cancel it).
        A goal request without an answer is sent again (``RESEND_AFTER``)."""
        deadline = time.monotonic() + timeout

        def on_feedback(msg):
            self.feedback_count += 1
            if on_progress is not None:
                on_progress(feedback_to_progress(msg.feedback))

        def send():
            self._sends.append(self.client.send_goal_async(
                goal, feedback_callback=on_feedback))
        send()
        resend_at = time.monotonic() + RESEND_AFTER
        while True:
            answered = [f.result() for f in self._sends if f.done()]
            accepted = [h for h in answered if h.accepted]
            if accepted:
                self.handle = accepted[0]
                break
            if answered and len(answered) == len(self._sends):
                return GoalOutcome(False, GoalStatus.STATUS_UNKNOWN, Result(
                    success=False, error_code=Result.ERROR_BUSY,
                    message=BUSY_MESSAGE))
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f'{self.name}: the goal was not answered '
                                   f'within {timeout:.0f} s')
            if not answered and now > resend_at and \
                    len(self._sends) < MAX_SENDS:
                send()
                resend_at = now + RESEND_AFTER
            spin_once()
        return self._result(spin_once, deadline - time.monotonic())

    @property
    def resends(self) -> int:
        """Goal requests sent again for want of an answer."""
        return max(0, len(self._sends) - 1)

    def _result(self, spin_once, timeout: float) -> GoalOutcome:
        future = self.handle.get_result_async()
        deadline = time.monotonic() + timeout
        missing_since = None
        while not future.done():
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f'{self.name}: no result within '
                                   f'{timeout:.0f} s')
            if self.client.server_is_ready():
                missing_since = None
            elif missing_since is None:
                missing_since = now
            elif now - missing_since > SERVER_GONE_AFTER:
                self.handle, self._sends = None, []
                raise ServerGone(f'{self.name}: the planner left the graph '
                                 f'before answering (it stopped or died)')
            spin_once()
        answer = future.result()
        self.handle, self._sends = None, []
        return GoalOutcome(True, answer.status, answer.result)

    def cancel(self, spin_once, *, timeout: float = 10.0
               ) -> Optional[GoalOutcome]:
        """Cancel the goal being run (also one whose acceptance is still on
        its way) and wait for its result; None if there was none, or no
        answer within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        if self.handle is None and self._sends:
            def accepted():
                return next((f.result() for f in self._sends if f.done()
                             and f.result().accepted), None)
            spin_until(spin_once, lambda: accepted() is not None or all(
                f.done() for f in self._sends), timeout)
            self.handle = accepted()
        if self.handle is None:
            return None
        self.handle.cancel_goal_async()
        try:
            return self._result(spin_once, deadline - time.monotonic())
        except TimeoutError:
            return None

    def destroy(self) -> None:
        self.client.destroy()
