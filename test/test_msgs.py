"""tspfl_msgs: every interface imports, carries units, and survives serialization."""

import importlib
import re
from pathlib import Path

import pytest

from msg_samples import (make_controller_state, make_plan, make_request, make_response,
                         unpopulated_fields)

MSGS_DIR = Path(__file__).resolve().parents[1] / 'src' / 'tspfl_msgs'
INTERFACE_FILES = (sorted(MSGS_DIR.glob('msg/*.msg')) + sorted(MSGS_DIR.glob('srv/*.srv'))
                   + sorted(MSGS_DIR.glob('action/*.action')))


def test_interfaces_exist():
    names = {f.name for f in INTERFACE_FILES}
    assert {'PlanSwingUp.srv', 'PlanSwingUp.action', 'SwingUpPlan.msg',
            'ControllerState.msg'} <= names


def _field_names(lines):
    """Field names of one section of a definition (constants left out)."""
    names = []
    for line in lines:
        definition = line.partition('#')[0].strip()
        if definition and '=' not in definition:
            names.append(definition.split()[1])
    return names


def _sections(path):
    sections, current = [], []
    for line in path.read_text().splitlines():
        if line.strip() == '---':
            sections.append(current)
            current = []
        else:
            current.append(line)
    return sections + [current]


@pytest.mark.parametrize('path', INTERFACE_FILES, ids=lambda p: f'{p.parent.name}/{p.stem}')
def test_the_generated_classes_have_the_fields_of_the_definitions(path):
    module = importlib.import_module(f'tspfl_msgs.{path.parent.name}')
    cls = getattr(module, path.stem)
    parts = {'.srv': ('Request', 'Response'),
             '.action': ('Goal', 'Result', 'Feedback')}.get(path.suffix)
    classes = [getattr(cls, part) for part in parts] if parts else [cls]
    sections = _sections(path)
    assert len(sections) == len(classes)
    for part, lines in zip(classes, sections):
        assert list(part.get_fields_and_field_types()) == _field_names(lines), part
        part()          # and it can be built with every field at its default


def test_core_constants_are_the_message_constants():
    """The core names goal levels and feedback kinds without importing the
    messages (it has no ROS); these are the values the messages carry."""
    from tspfl_core import goals, tracked_plan
    from tspfl_msgs.msg import SwingUpPlan
    assert (goals.LEVEL_COM_UPRIGHT, goals.LEVEL_NO_WHIRL, goals.LEVEL_STRAIGHT,
            goals.LEVEL_BALANCED) == (
        SwingUpPlan.GOAL_LEVEL_COM_UPRIGHT, SwingUpPlan.GOAL_LEVEL_NO_WHIRL,
        SwingUpPlan.GOAL_LEVEL_STRAIGHT, SwingUpPlan.GOAL_LEVEL_BALANCED)
    assert (tracked_plan.FEEDBACK_TASK_ACCELERATION, tracked_plan.FEEDBACK_JOINT_TORQUE) == (
        SwingUpPlan.FEEDBACK_TASK_ACCELERATION, SwingUpPlan.FEEDBACK_JOINT_TORQUE)


def _definition_lines(path):
    for number, line in enumerate(path.read_text().splitlines(), 1):
        stripped = line.strip()
        if stripped and not stripped.startswith('#') and stripped != '---':
            yield number, stripped


@pytest.mark.parametrize('path', INTERFACE_FILES, ids=lambda p: f'{p.parent.name}/{p.stem}')
def test_every_field_has_units_and_every_constant_a_comment(path):
    """Fields: a trailing '# [unit] ...' comment ([-] non-physical, [1] dimensionless)."""
    problems = []
    for number, line in _definition_lines(path):
        definition, _, comment = line.partition('#')
        comment = comment.strip()
        is_constant = '=' in definition
        if is_constant and not comment:
            problems.append(f'{path.name}:{number}: constant without a comment: {line}')
        if not is_constant and not re.match(r'\[[^\]]+\]\s+\S', comment):
            problems.append(f'{path.name}:{number}: field without "# [unit] description": {line}')
    assert not problems, '\n'.join(problems)


def test_goal_level_constants_agree():
    from tspfl_msgs.msg import SwingUpPlan
    from tspfl_msgs.srv import PlanSwingUp
    for name in ('GOAL_LEVEL_COM_UPRIGHT', 'GOAL_LEVEL_NO_WHIRL', 'GOAL_LEVEL_STRAIGHT'):
        assert getattr(PlanSwingUp.Request, name) == getattr(SwingUpPlan, name)
    assert (SwingUpPlan.GOAL_LEVEL_COM_UPRIGHT, SwingUpPlan.GOAL_LEVEL_NO_WHIRL,
            SwingUpPlan.GOAL_LEVEL_STRAIGHT) == (1, 2, 3)
    assert PlanSwingUp.Request.GOAL_LEVEL_DEFAULT == 0


def test_action_goal_and_result_are_the_service_request_and_response():
    """The action's goal has the service request's fields and constants,
    its result the response's (and ERROR_CANCELED more)."""
    from tspfl_msgs.action import PlanSwingUp as Action
    from tspfl_msgs.srv import PlanSwingUp

    def constants(cls):
        return {k: v for k, v in vars(cls).items() if k.startswith(('GOAL_LEVEL_', 'ERROR_'))}
    assert Action.Goal.get_fields_and_field_types() == \
        PlanSwingUp.Request.get_fields_and_field_types()
    assert Action.Result.get_fields_and_field_types() == \
        PlanSwingUp.Response.get_fields_and_field_types()
    goal, request = constants(Action.Goal), constants(PlanSwingUp.Request)
    assert {k: v for k, v in goal.items() if k in request} == request
    assert goal.get('GOAL_LEVEL_BALANCED') == 4
    result, response = constants(Action.Result), constants(PlanSwingUp.Response)
    assert {k: v for k, v in result.items() if k in response} == response
    assert set(result) - set(response) == {'ERROR_CANCELED'}
    assert len(set(result.values())) == len(result)
    phases = {k: v for k, v in vars(Action.Feedback).items() if k.startswith('PHASE_')}
    assert sorted(phases.values()) == [1, 2, 3, 4]


def test_feedback_round_trip_through_plan_progress():
    from tspfl_planner.progress import PHASES, PlanProgress
    from tspfl_planner.progress_msgs import feedback_to_progress, progress_to_feedback
    for phase in PHASES:
        p = PlanProgress(phase, depth=7, depth_limit=65, best_metric=0.5, goal_distance=1.25,
                         children_simulated=1234, iteration=3, iteration_limit=300,
                         constraint_violation=1e-4, cost=2.5, elapsed=3.75, attempt=2)
        assert feedback_to_progress(progress_to_feedback(p)) == p


def test_error_codes_are_distinct():
    from tspfl_msgs.srv import PlanSwingUp
    codes = {k: v for k, v in vars(PlanSwingUp.Response).items() if k.startswith('ERROR_')}
    assert codes['ERROR_NONE'] == 0
    assert len(set(codes.values())) == len(codes) >= 8


SAMPLES = {
    'PlanSwingUp.Request': (lambda: make_request(seed=3), frozenset()),
    # a failure answer with the plan attached; success is false there
    'PlanSwingUp.Response': (lambda: make_response(make_request(seed=3), balanced=True),
                             frozenset({'success'})),
    'SwingUpPlan': (lambda: make_plan(seed=4, balanced=True), frozenset()),
    'ControllerState': (lambda: make_controller_state(seed=2), frozenset()),
}


@pytest.mark.parametrize('name', sorted(SAMPLES))
def test_samples_are_fully_populated(name):
    make, allowed = SAMPLES[name]
    assert unpopulated_fields(make(), allowed=allowed) == []


@pytest.mark.parametrize('name', sorted(SAMPLES))
def test_serialization_round_trip(name):
    from rclpy.serialization import deserialize_message, serialize_message
    make, _ = SAMPLES[name]
    original = make()
    data = serialize_message(original)
    assert isinstance(data, bytes) and len(data) > 100
    copy = deserialize_message(data, type(original))
    assert copy == original
    assert copy is not original
    # (CDR alignment padding is not specified, so compare messages, not bytes)
    assert deserialize_message(serialize_message(copy), type(original)) == original


def test_successful_response_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from tspfl_msgs.srv import PlanSwingUp
    response = make_response(make_request(seed=9))
    response.success = True
    response.error_code = PlanSwingUp.Response.ERROR_NONE
    copy = deserialize_message(serialize_message(response), PlanSwingUp.Response)
    assert copy == response and copy.success
    assert list(copy.plan.joint_trajectory.points[0].positions) == list(
        make_request(seed=9).start_position)
