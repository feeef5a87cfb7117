"""Robot specs, the Pinocchio builder and URDF export/import."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from math_helpers import PATTERNS, random_state
from tspfl_core.dynamics import split_dynamics
from tspfl_core.model import (ModelSpecError, Robot, from_urdf, make_spec,
                              to_urdf)


def test_default_is_the_paper_robot():
    s = make_spec()
    assert s.pattern == 'PAAAA'
    assert s.masses == (2.0,) * 5 and s.lengths == (0.2,) * 5
    assert s.inertias == (0.05,) * 5 and s.com_distances == (0.1,) * 5
    assert s.torque_limits == (2.0,) * 4 and s.gravity == 9.81
    r = Robot(s)
    np.testing.assert_array_equal(r.torque_limits, [0, 2, 2, 2, 2])
    np.testing.assert_array_equal(r.model.effortLimit, [0, 2, 2, 2, 2])
    assert r.model.nq == r.model.nv == 5


def test_actuation_index_sets_and_full_torque():
    r = Robot.from_pattern('PAPAA', torque_limit=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(r.passive, [0, 2])
    np.testing.assert_array_equal(r.actuated, [1, 3, 4])
    np.testing.assert_array_equal(r.passive_first, [0, 2, 1, 3, 4])
    np.testing.assert_array_equal(r.torque_limits, [0, 1, 0, 2, 3])
    tau = r.full_torque([0.5, -0.5, 0.25])
    np.testing.assert_array_equal(tau, [0, 0.5, 0, -0.5, 0.25])
    assert r.copy().data is not r.data and r.copy().model is r.model
    one = Robot.from_pattern('A')
    assert one.n == 1 and one.passive.size == 0
    leading = {pat: Robot.from_pattern(pat).passive_leading
               for pat in ('PAPAA', 'AP', 'PAAAA', 'PPA', 'AAAAA', 'A')}
    assert leading == {'PAPAA': False, 'AP': False, 'PAAAA': True,
                       'PPA': True, 'AAAAA': True, 'A': True}


def test_per_link_parameters_reach_pinocchio():
    r = Robot.from_pattern('AP', mass=[1.0, 3.0], length=[0.5, 1.5],
                           inertia=[0.1, 0.2], com_distance=[0.2, 0.9])
    for i, (m, c, I) in enumerate([(1.0, 0.2, 0.1), (3.0, 0.9, 0.2)]):
        Y = r.model.inertias[i + 1]
        assert Y.mass == m
        np.testing.assert_allclose(Y.lever, [0, 0, -c])
        assert Y.inertia[0, 0] == pytest.approx(I)
    np.testing.assert_allclose(
        r.model.jointPlacements[2].translation, [0, 0, -0.5])
    assert r.straight_com_radius() == pytest.approx((0.2 + 3 * 1.4) / 4)


# --- invalid specs -----------------------------------------------------

VALID = dict(mass=1.0, length=0.5, inertia=0.01, com_distance=0.25,
             torque_limit=2.0, position_limit=None, gravity=9.81)
BAD_NUMBERS = [math.nan, math.inf, -math.inf, None, 'abc', [1.0, [2.0]]]


@settings(max_examples=100, deadline=None)
@given(pattern=st.text(alphabet='PA', min_size=1, max_size=8),
       field=st.sampled_from(['mass', 'length', 'inertia', 'com_distance',
                              'torque_limit', 'position_limit', 'gravity']),
       data=st.data())
def test_invalid_link_parameters_name_the_field(pattern, field, data):
    assume('A' in pattern)
    n = len(pattern)
    count = pattern.count('A') if field == 'torque_limit' else n
    kind = data.draw(st.sampled_from(['value', 'one_of_list', 'length']))
    if field == 'gravity':
        kind = 'value'
    strictly_positive = field in ('mass', 'length', 'torque_limit',
                                  'position_limit')
    bad_value = data.draw(st.one_of(
        st.sampled_from(BAD_NUMBERS),
        st.floats(max_value=0.0, exclude_max=not strictly_positive,
                  allow_nan=False) if field != 'gravity'
        else st.floats(max_value=-1e-9, allow_nan=False)))
    if kind == 'value':
        # None is valid for these two: unlimited, and half the length
        assume(not (field in ('position_limit', 'com_distance')
                    and bad_value is None))
        value = bad_value
    elif kind == 'one_of_list':
        value = [0.3] * count
        value[data.draw(st.integers(0, count - 1))] = bad_value
    else:
        wrong = data.draw(st.integers(0, 12).filter(
            lambda k: k not in (1, count)))
        value = [0.3] * wrong
    kwargs = dict(VALID, **{field: value})
    with pytest.raises(ModelSpecError, match=field):
        make_spec(pattern, **kwargs)


@settings(max_examples=100, deadline=None)
@given(st.one_of(st.just(''), st.text(min_size=1, max_size=8).filter(
    lambda s: set(s.upper()) - set('PA')), st.text(alphabet='Pp', min_size=1,
                                                    max_size=8),
    st.none(), st.integers()))
def test_invalid_patterns_are_refused(pattern):
    with pytest.raises(ModelSpecError, match='pattern'):
        make_spec(pattern)


@pytest.mark.parametrize('names', [['a'], ['a', 'a'], ['a', '']])
def test_invalid_joint_names(names):
    with pytest.raises(ModelSpecError, match='joint_names'):
        make_spec('PA', joint_names=names)


@settings(max_examples=80, deadline=None)
@given(pattern=st.text(alphabet='PA', min_size=1, max_size=10),
       mass=st.floats(0.01, 10.0), length=st.floats(0.01, 3.0),
       inertia=st.floats(0.0, 1.0))
def test_valid_specs_build(pattern, mass, length, inertia):
    assume('A' in pattern)
    r = Robot.from_pattern(pattern, mass=mass, length=length,
                           inertia=inertia)
    assert r.n == len(pattern)
    assert r.passive.size + r.actuated.size == r.n


# --- URDF ------------------------------------------------------------------

SPECS = [
    make_spec('PAAAA'),
    make_spec('PAPAA', mass=[1.0, 1.5, 2.0, 2.5, 3.0],
              length=[0.3, 0.25, 0.2, 0.15, 0.1],
              inertia=[0.01, 0.02, 0.0, 0.04, 0.05],
              com_distance=[0.1, 0.2, 0.05, 0.15, 0.02],
              torque_limit=[1.0, 2.0, 3.0], position_limit=[3.0, 2.0, 2.5,
                                                            1.5, 1.0]),
    make_spec('AP', mass=[1.0, 0.5], length=[1.0, 2.0],
              joint_names=['shoulder', 'elbow']),
    make_spec('PAPAAPAAPA', mass=0.7, length=0.1, inertia=0.002),
]


def _urdf_model_terms(model, q):
    """M(q), phi(q) from a Pinocchio model built directly from URDF text:
    continuous joints are unbounded revolutes there, configured by
    (cos q, sin q)."""
    data = model.createData()
    if model.nq == 2 * model.nv:
        x = np.column_stack([np.cos(q), np.sin(q)]).ravel()
    else:
        x = q
    M = pin.crba(model, data, x)
    phi = pin.computeGeneralizedGravity(model, data, x)
    return M, phi


@pytest.mark.parametrize('spec', SPECS, ids=lambda s: s.pattern)
def test_urdf_round_trip(spec):
    """to_urdf then from_urdf gives the same spec; the URDF as Pinocchio
    parses it, and the robot rebuilt from the imported spec, give the same
    M(q) and phi(q) as the original robot; passive joints carry effort 0."""
    text = to_urdf(spec)
    back = from_urdf(text)
    assert back == spec
    root = ET.fromstring(text)
    efforts = [float(j.find('limit').get('effort'))
               for j in root.iter('joint') if j.get('type') != 'fixed']
    assert efforts == [0.0 if c == 'P' else spec.torque_limits[
        spec.pattern[:i].count('A')] for i, c in enumerate(spec.pattern)]
    robot, again = Robot(spec), Robot(back)
    parsed = pin.buildModelFromXML(text)
    parsed.gravity.linear = np.array([0.0, 0.0, -spec.gravity])
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, dq = random_state(rng, spec.n)
        d0 = split_dynamics(robot, q, dq)
        d1 = split_dynamics(again, q, dq)
        np.testing.assert_array_equal(d0.M, d1.M)
        np.testing.assert_array_equal(d0.phi, d1.phi)
        M, phi = _urdf_model_terms(parsed, q)
        np.testing.assert_allclose(M, d0.M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(phi, d0.phi, rtol=1e-12, atol=1e-13)


def test_from_urdf_refuses_what_it_cannot_represent():
    with pytest.raises(ModelSpecError, match='urdf'):
        from_urdf('<robot name="x"><link name=')
    text = to_urdf(make_spec('PA')).replace('axis xyz="1 0 0"',
                                            'axis xyz="0 1 0"', 1)
    with pytest.raises(ModelSpecError, match='urdf'):
        from_urdf(text)
    passive = to_urdf(make_spec('PA')).replace('effort="2.0"', 'effort="0.0"')
    with pytest.raises(ModelSpecError, match='no actuated'):
        from_urdf(passive)


@pytest.mark.parametrize('pattern', PATTERNS)
def test_patterns_of_issue_3_build(pattern):
    r = Robot.from_pattern(pattern)
    assert ''.join('P' if i in r.passive else 'A'
                   for i in range(r.n)) == pattern
