"""Robot models: N-link planar pendula with passive (P) and actuated (A) joints.

One model is shared by the simulator, the controller and the planner. A robot
is described by a :class:`RobotSpec` (joint pattern and link parameters) and
built as a Pinocchio model by :class:`Robot`.

Conventions (docs/design.md, "Model"):
- joint angles are relative: ``q[0]`` is link 1's angle from hanging straight
  down, ``q[i]`` (i >= 1) is link i+1 relative to link i; ``q = 0`` hangs at
  rest, ``q = (pi, 0, ..., 0)`` is upright and straight;
- every joint is revolute about the world x axis, so the chain moves in the
  y-z plane; at ``q = 0`` each link points along -z from its joint;
- gravity points along -z.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np
import pinocchio as pin

Scalars = Union[float, Sequence[float]]

#: The paper robot (Shkolnik and Tedrake, Section IV): every link 2 kg, 0.2 m,
#: 0.05 kg m^2 about its own centre of mass (at its midpoint), 2 N m limits.
PAPER_ROBOT = dict(pattern='PAAAA', mass=2.0, length=0.2, inertia=0.05,
                   torque_limit=2.0)

GRAVITY = 9.81  # m/s^2


class ModelSpecError(ValueError):
    """A robot description that cannot be built; the message names the field."""


def _per_link(name: str, value, n: int, *, positive: bool,
              allow_zero: bool = False) -> tuple:
    """Broadcast a scalar to n values and validate each one."""
    if (value is None or np.isscalar(value)
            or (isinstance(value, np.ndarray) and value.ndim == 0)):
        values = [value] * n
    else:
        try:
            values = list(value)
        except TypeError:
            raise ModelSpecError(f'{name}: expected a number or {n} numbers, '
                                 f'got {value!r}') from None
        if len(values) != n:
            raise ModelSpecError(
                f'{name}: expected 1 or {n} values, got {len(values)}')
    out = []
    for i, x in enumerate(values):
        try:
            x = float(x)
        except (TypeError, ValueError):
            raise ModelSpecError(f'{name}[{i}]: not a number: {x!r}') from None
        if not math.isfinite(x):
            raise ModelSpecError(f'{name}[{i}]: must be finite, got {x}')
        if positive and (x < 0 or (x == 0 and not allow_zero)):
            need = 'non-negative' if allow_zero else 'positive'
            raise ModelSpecError(f'{name}[{i}]: must be {need}, got {x}')
        out.append(x)
    return tuple(out)


@dataclass(frozen=True)
class RobotSpec:
    """A validated N-link planar pendulum. Use :func:`make_spec` to build one.

    All tuples have one entry per link (base first), except ``torque_limits``
    which has one per actuated joint (in joint order).
    """
    pattern: str                      # over {P, A}, base joint first
    masses: tuple                     # kg
    lengths: tuple                    # m, joint to next joint (or tip)
    inertias: tuple                   # kg m^2, about the link's own COM
    com_distances: tuple              # m, joint to link COM along the link
    torque_limits: tuple              # N m, per actuated joint
    position_limits: Optional[tuple] = None  # rad, |q_i| <= limit, per joint
    gravity: float = GRAVITY          # m/s^2
    joint_names: tuple = field(default=())

    @property
    def n(self) -> int:
        return len(self.pattern)


def make_spec(pattern: str = PAPER_ROBOT['pattern'], *,
              mass: Scalars = PAPER_ROBOT['mass'],
              length: Scalars = PAPER_ROBOT['length'],
              inertia: Scalars = PAPER_ROBOT['inertia'],
              com_distance: Optional[Scalars] = None,
              torque_limit: Scalars = PAPER_ROBOT['torque_limit'],
              position_limit: Optional[Scalars] = None,
              gravity: float = GRAVITY,
              joint_names: Optional[Sequence[str]] = None) -> RobotSpec:
    """Validate link parameters and return a :class:`RobotSpec`.

    Each link parameter is one value for all links or one per link.
    ``com_distance`` defaults to half of each link's length;
    ``torque_limit`` is one value or one per actuated joint;
    ``position_limit`` (rad) is None for unlimited joints.
    Raises :class:`ModelSpecError` naming the bad field.
    """
    if not isinstance(pattern, str) or not pattern:
        raise ModelSpecError(f'pattern: must be a non-empty string over '
                             f'{{P, A}}, got {pattern!r}')
    pattern = pattern.upper()
    bad = sorted(set(pattern) - set('PA'))
    if bad:
        raise ModelSpecError(f'pattern: unknown joint letter(s) {bad} in '
                             f'{pattern!r}; use P (passive) and A (actuated)')
    if 'A' not in pattern:
        raise ModelSpecError(f'pattern: {pattern!r} has no actuated joint')
    n = len(pattern)
    n_act = pattern.count('A')
    masses = _per_link('mass', mass, n, positive=True)
    lengths = _per_link('length', length, n, positive=True)
    inertias = _per_link('inertia', inertia, n, positive=True, allow_zero=True)
    if com_distance is None:
        com = tuple(0.5 * l for l in lengths)
    else:
        com = _per_link('com_distance', com_distance, n, positive=True,
                        allow_zero=True)
    limits = _per_link('torque_limit', torque_limit, n_act, positive=True)
    plim = None
    if position_limit is not None:
        plim = _per_link('position_limit', position_limit, n, positive=True)
    try:
        gravity = float(gravity)
    except (TypeError, ValueError):
        raise ModelSpecError(f'gravity: not a number: {gravity!r}') from None
    if not math.isfinite(gravity) or gravity < 0:
        raise ModelSpecError(f'gravity: must be finite and >= 0, got {gravity}')
    if joint_names is None:
        names = tuple(f'joint{i + 1}' for i in range(n))
    else:
        names = tuple(str(s) for s in joint_names)
        if len(names) != n or len(set(names)) != n or not all(names):
            raise ModelSpecError(f'joint_names: need {n} distinct non-empty '
                                 f'names, got {list(names)}')
    return RobotSpec(pattern, masses, lengths, inertias, com, limits, plim,
                     gravity, names)


class Robot:
    """A :class:`RobotSpec` built as a Pinocchio model, with actuation split.

    Attributes:
        spec: the description.
        model: ``pinocchio.Model`` (structure; share it freely).
        data: a ``pinocchio.Data`` scratch for this instance (one per thread:
            use :meth:`copy` for another consumer).
        passive, actuated: index arrays of the P and A joints (any pattern);
            passive_first: both, concatenated; passive_leading: whether
            the passive joints are the first ones (passive_first = 0..n-1).
        torque_limits: (n,) N m, 0 on passive joints.
        tip_frame: Pinocchio frame id of the end effector (last link's end).
    """

    def __init__(self, spec: RobotSpec):
        self.spec = spec
        self.n = spec.n
        self.passive = np.array([i for i, c in enumerate(spec.pattern)
                                 if c == 'P'], dtype=int)
        self.actuated = np.array([i for i, c in enumerate(spec.pattern)
                                  if c == 'A'], dtype=int)
        #: joint indices, passive first then actuated (each in joint order)
        self.passive_first = np.concatenate([self.passive, self.actuated])
        #: the passive joints are the first m (pattern P..PA..A, or no
        #: passive joint): passive_first is the identity and the actuated
        #: joints are the slice m: (hot paths then slice instead of gather)
        self.passive_leading = bool(np.array_equal(
            self.passive, np.arange(self.passive.size)))
        self.torque_limits = np.zeros(self.n)
        self.torque_limits[self.actuated] = spec.torque_limits
        self.model = _build_pinocchio(spec)
        self.tip_frame = self.model.getFrameId('tip')
        self.data = self.model.createData()
        self.total_mass = float(sum(spec.masses))
        self.reach = float(sum(spec.lengths))   # m, pivot to tip, straight

    @classmethod
    def from_pattern(cls, pattern: str = PAPER_ROBOT['pattern'], **kw):
        return cls(make_spec(pattern, **kw))

    def copy(self) -> 'Robot':
        """Same model, fresh scratch data (for another thread or consumer)."""
        other = object.__new__(Robot)
        other.__dict__.update(self.__dict__)
        other.data = self.model.createData()
        return other

    @property
    def pattern(self) -> str:
        return self.spec.pattern

    @property
    def joint_names(self) -> tuple:
        return self.spec.joint_names

    def full_torque(self, tau_actuated) -> np.ndarray:
        """(l,) actuated torques -> (n,) joint torques, exactly 0 on passive."""
        tau = np.zeros(self.n)
        tau[self.actuated] = tau_actuated
        return tau

    def straight_com_radius(self) -> float:
        """Distance from the pivot to the chain's COM when straight (m)."""
        s = self.spec
        moment, offset = 0.0, 0.0
        for m, l, c in zip(s.masses, s.lengths, s.com_distances):
            moment += m * (offset + c)
            offset += l
        return moment / self.total_mass

    def upright_state(self):
        q = np.zeros(self.n)
        q[0] = math.pi
        return q, np.zeros(self.n)


# --- Pinocchio model -------------------------------------------------------

def _link_inertia(mass: float, com: float, inertia: float) -> pin.Inertia:
    # Only Ixx (about the joint axis) enters planar motion; the other two
    # axes get the same value so that the inertia is physically valid.
    return pin.Inertia(mass, np.array([0.0, 0.0, -com]),
                       np.diag([inertia, inertia, inertia]))


def _build_pinocchio(spec: RobotSpec) -> pin.Model:
    model = pin.Model()
    model.name = f'tspfl_{spec.pattern.lower()}'
    model.gravity.linear = np.array([0.0, 0.0, -spec.gravity])
    parent = 0
    placement = pin.SE3.Identity()
    for i in range(spec.n):
        jid = model.addJoint(parent, pin.JointModelRX(), placement,
                             spec.joint_names[i])
        model.appendBodyToJoint(
            jid, _link_inertia(spec.masses[i], spec.com_distances[i],
                               spec.inertias[i]), pin.SE3.Identity())
        parent = jid
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, -spec.lengths[i]]))
    model.addFrame(pin.Frame('tip', parent, placement, pin.FrameType.OP_FRAME))
    effort = np.zeros(spec.n)
    act = [i for i, c in enumerate(spec.pattern) if c == 'A']
    effort[act] = spec.torque_limits
    model.effortLimit = effort
    if spec.position_limits is not None:
        lim = np.array(spec.position_limits)
        model.lowerPositionLimit = -lim
        model.upperPositionLimit = lim
    return model


# --- URDF ------------------------------------------------------------------

def to_urdf(spec: RobotSpec, name: Optional[str] = None) -> str:
    """The robot as URDF text. Passive joints carry effort limit 0."""
    name = name or f'tspfl_{spec.pattern.lower()}'
    robot = ET.Element('robot', name=name)
    ET.SubElement(robot, 'link', name='base_link')
    parent, offset = 'base_link', 0.0
    act = iter(spec.torque_limits)
    for i in range(spec.n):
        link = f'link{i + 1}'
        el = ET.SubElement(robot, 'link', name=link)
        inertial = ET.SubElement(el, 'inertial')
        ET.SubElement(inertial, 'origin',
                      xyz=f'0 0 {-spec.com_distances[i]!r}', rpy='0 0 0')
        ET.SubElement(inertial, 'mass', value=repr(spec.masses[i]))
        I = repr(spec.inertias[i])
        ET.SubElement(inertial, 'inertia', ixx=I, iyy=I, izz=I,
                      ixy='0', ixz='0', iyz='0')
        visual = ET.SubElement(el, 'visual')
        ET.SubElement(visual, 'origin',
                      xyz=f'0 0 {-spec.lengths[i] / 2!r}', rpy='0 0 0')
        geom = ET.SubElement(visual, 'geometry')
        ET.SubElement(geom, 'cylinder', radius='0.01',
                      length=repr(spec.lengths[i]))
        limited = spec.position_limits is not None
        joint = ET.SubElement(robot, 'joint', name=spec.joint_names[i],
                              type='revolute' if limited else 'continuous')
        ET.SubElement(joint, 'parent', link=parent)
        ET.SubElement(joint, 'child', link=link)
        ET.SubElement(joint, 'origin', xyz=f'0 0 {-offset!r}', rpy='0 0 0')
        ET.SubElement(joint, 'axis', xyz='1 0 0')
        effort = next(act) if spec.pattern[i] == 'A' else 0.0
        lim = dict(effort=repr(effort), velocity='100.0')
        if limited:
            lim.update(lower=repr(-spec.position_limits[i]),
                       upper=repr(spec.position_limits[i]))
        ET.SubElement(joint, 'limit', **lim)
        parent, offset = link, spec.lengths[i]
    ET.SubElement(robot, 'link', name='tip')
    tip = ET.SubElement(robot, 'joint', name='tip_joint', type='fixed')
    ET.SubElement(tip, 'parent', link=parent)
    ET.SubElement(tip, 'child', link='tip')
    ET.SubElement(tip, 'origin', xyz=f'0 0 {-offset!r}', rpy='0 0 0')
    ET.indent(robot)
    return ET.tostring(robot, encoding='unicode') + '\n'


def from_urdf(text: str, *, gravity: float = GRAVITY) -> RobotSpec:
    """Read a planar serial chain from URDF text into a :class:`RobotSpec`.

    The chain must be a line of revolute/continuous joints about parallel x
    axes whose links hang along -z at zero angle (the convention of
    :func:`to_urdf`). Joints with effort limit 0 are passive. The last link's
    length is taken from a fixed child frame (e.g. ``tip``) if there is one,
    else as twice its COM distance.
    """
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError
        raise ModelSpecError(f'urdf: cannot parse: {exc}') from None
    n = model.njoints - 1
    if n < 1:
        raise ModelSpecError('urdf: no joints')
    masses, inertias, coms, lengths, names = [], [], [], [], []
    efforts, plims, limited = [], [], True
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        jname = model.names[jid]
        if model.parents[jid] != jid - 1:
            raise ModelSpecError(f'urdf: joint {jname!r} is not in a serial '
                                 f'chain')
        if joint.shortname() not in ('JointModelRX', 'JointModelRUBX'):
            raise ModelSpecError(f'urdf: joint {jname!r} is '
                                 f'{joint.shortname()}; need revolute about x')
        inertia = model.inertias[jid]
        lever = np.array(inertia.lever)
        if abs(lever[0]) > 1e-12 or abs(lever[1]) > 1e-12 or lever[2] > 1e-12:
            raise ModelSpecError(f'urdf: the COM of the link after {jname!r} '
                                 f'is not on the -z axis of its joint')
        masses.append(inertia.mass)
        coms.append(-lever[2])
        inertias.append(float(inertia.inertia[0, 0]))
        names.append(jname)
        idx_v = joint.idx_v
        efforts.append(float(model.effortLimit[idx_v]))
        if joint.shortname() == 'JointModelRX':
            lo = float(model.lowerPositionLimit[joint.idx_q])
            hi = float(model.upperPositionLimit[joint.idx_q])
            plims.append(min(-lo, hi))
        else:
            limited = False
        if jid > 1:
            t = np.array(model.jointPlacements[jid].translation)
            lengths.append(_hanging_length(t, jname))
    tip = [f for f in model.frames
           if f.parentJoint == n and f.type in (pin.FrameType.OP_FRAME,
                                                 pin.FrameType.BODY,
                                                 pin.FrameType.FIXED_JOINT)
           and np.linalg.norm(f.placement.translation) > 0]
    if tip:
        lengths.append(_hanging_length(np.array(tip[0].placement.translation),
                                       'tip'))
    else:
        lengths.append(2.0 * coms[-1])
    pattern = ''.join('A' if e > 0 else 'P' for e in efforts)
    return make_spec(pattern, mass=masses, length=lengths, inertia=inertias,
                     com_distance=coms,
                     torque_limit=[e for e in efforts if e > 0],
                     position_limit=plims if limited else None,
                     gravity=gravity, joint_names=names)


def _hanging_length(t: np.ndarray, name: str) -> float:
    if abs(t[0]) > 1e-12 or abs(t[1]) > 1e-12 or t[2] >= 0:
        raise ModelSpecError(f'urdf: {name!r} is not placed along -z of its '
                             f'parent joint')
    return float(-t[2])
