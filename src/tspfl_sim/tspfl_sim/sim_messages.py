"""The simulator's messages built from the core's figures: the marker array
(built once, its points moved per message) and /sim/status."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from tspfl_msgs.msg import SimulatorStatus
from visualization_msgs.msg import Marker, MarkerArray

from tspfl_ros.stamps import set_stamp, stamp_of

#: the SimulatorStatus fields named as in sim_core.StatusFigures
STATUS_FIELDS = ('steps', 'physics_step', 'publish_period',
                 'waiting_for_command', 'waiting_time', 'real_time_factor',
                 'step_compute_time', 'cycle_compute_time',
                 'commands_accepted', 'commands_stale', 'commands_refused',
                 'commands_clipped', 'last_refusal', 'effort_requested',
                 'effort', 'clipped', 'resets', 'command_age_max',
                 'command_timeouts', 'perturbation_seed', 'perturbations',
                 'pushes_applied', 'push_impulse', 'push_torque')


class Markers:
    """Links (a line strip), joints (red actuated, blue passive), the COM
    and the controller's task target, in ``frame_id``."""

    def __init__(self, pattern: str, frame_id: str):
        self.array = MarkerArray()

        def marker(ns, kind, scale, color):
            m = Marker()
            m.header.frame_id = frame_id
            m.ns, m.id, m.type, m.action = ns, 0, kind, Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
            self.array.markers.append(m)
            return m
        self.links = marker('links', Marker.LINE_STRIP, 0.02, (0.8, 0.8, 0.8))
        self.links.points = [Point() for _ in range(len(pattern) + 1)]
        self.joints = marker('joints', Marker.SPHERE_LIST, 0.035,
                             (1.0, 1.0, 1.0))
        self.joints.points = self.links.points[:-1]
        self.joints.colors = [ColorRGBA(r=1.0, g=0.3, b=0.2, a=1.0)
                              if c == 'A' else
                              ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
                              for c in pattern]
        self.com = marker('com', Marker.SPHERE, 0.05, (1.0, 0.85, 0.0))
        self.target = marker('task_target', Marker.SPHERE, 0.05,
                             (0.1, 0.9, 0.3))

    def update(self, time_ns: int, points, com, target) -> MarkerArray:
        """The array at ``time_ns``: ``points`` (n + 1, 3) joints and tip,
        ``com`` (3,), ``target`` a geometry_msgs Point or None (deleted)."""
        for point, (x, y, z) in zip(self.links.points, points):
            point.x, point.y, point.z = x, y, z
        pos = self.com.pose.position
        pos.x, pos.y, pos.z = com
        self.target.action = Marker.DELETE if target is None else Marker.ADD
        if target is not None:
            self.target.pose.position = target
        for m in self.array.markers:
            set_stamp(m.header.stamp, time_ns)
        return self.array


def status_message(f, frame_id: str, names, torque_limits) -> SimulatorStatus:
    """/sim/status from sim_core.StatusFigures ``f``."""
    s = SimulatorStatus()
    s.header.stamp = stamp_of(f.time_ns)
    s.header.frame_id = frame_id
    s.mode = (SimulatorStatus.MODE_LOCKSTEP if f.lockstep
              else SimulatorStatus.MODE_REALTIME)
    for name in STATUS_FIELDS:
        setattr(s, name, getattr(f, name))
    s.joint_names = list(names)
    s.torque_limits = list(torque_limits)
    return s


def clipped_text(names, cmd) -> str:
    """The warning for an effort command clipped to the torque limits."""
    return 'clipped effort command to the torque limits: ' + ', '.join(
        f'{names[j]} {cmd.requested[j]:.3f} -> {cmd.tau[j]:.3f} N m'
        for j in np.nonzero(cmd.clipped)[0])


def push_text(names, p) -> str:
    """The answer to a /sim/push request that was scheduled."""
    when = ('from' if p.shape == 'rectangle' else 'peaking at')
    return (f'push of {p.amplitude:g} N m on {names[p.joint]} ({p.shape}, '
            f'{p.duration:g} s) {when} t = {p.start:.6f} s, impulse '
            f'{p.impulse:.6g} N m s')


def state_text(sim) -> str:
    """The simulator's state in a log line or a service answer."""
    return (f'q = {np.round(sim.q, 4).tolist()}, '
            f'dq = {np.round(sim.dq, 4).tolist()} at t = {sim.time:.3f} s')
