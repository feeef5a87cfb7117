"""PlanProgress <-> the PlanSwingUp action's feedback message.

Light on purpose (tspfl_msgs and ``progress`` only: no numba, no kernels),
so that clients import it in a fraction of a second.
"""

from __future__ import annotations

from tspfl_msgs.action import PlanSwingUp as PlanSwingUpAction

from tspfl_planner.progress import PlanProgress

Feedback = PlanSwingUpAction.Feedback

#: PlanProgress.phase -> the feedback's PHASE_*, and back
PHASE_CODES = {'search': Feedback.PHASE_SEARCH,
               'refinement': Feedback.PHASE_REFINEMENT,
               'checks': Feedback.PHASE_CHECKS,
               'feedback_design': Feedback.PHASE_FEEDBACK_DESIGN}
PHASE_NAMES = {v: k for k, v in PHASE_CODES.items()}


def progress_to_feedback(p: PlanProgress) -> Feedback:
    return Feedback(
        phase=PHASE_CODES[p.phase], attempt=int(p.attempt),
        depth=int(p.depth), depth_limit=int(p.depth_limit),
        best_metric=float(p.best_metric),
        goal_distance=float(p.goal_distance),
        children_simulated=int(p.children_simulated),
        iteration=int(p.iteration), iteration_limit=int(p.iteration_limit),
        constraint_violation=float(p.constraint_violation),
        cost=float(p.cost), elapsed=float(p.elapsed))


def feedback_to_progress(fb: Feedback) -> PlanProgress:
    """The feedback as a PlanProgress (a phase this code does not know is
    shown as 'search')."""
    return PlanProgress(
        phase=PHASE_NAMES.get(fb.phase, 'search'), attempt=fb.attempt,
        depth=fb.depth, depth_limit=fb.depth_limit,
        best_metric=fb.best_metric, goal_distance=fb.goal_distance,
        children_simulated=fb.children_simulated, iteration=fb.iteration,
        iteration_limit=fb.iteration_limit,
        constraint_violation=fb.constraint_violation, cost=fb.cost,
        elapsed=fb.elapsed)
