"""Plans read off the control loop (no rclpy).

A plan of a few thousand points takes tens of milliseconds to turn into
Python message objects (rclpy's deserializer holds the interpreter for all
of it) and as long again to check and convert: longer than a control
period. So the controller takes /plan serialized, and :class:`PlanIntake`
reads the bytes (:func:`read_plan`: little-endian CDR, every count checked
against the bytes left before anything of its size is made), checks them
(``tspfl_ros.messages.tracked_from_arrays``) and builds the laws
(``ControllerCore.prepare``) in a worker thread, in small steps: the
interpreter switches threads every ``SWITCH_INTERVAL`` s, so the loop's
callback waits at most about that long for its turn. The node takes the
results (:meth:`PlanIntake.take`) in its own thread, between two control
steps, and switches the plan in there: the loop never sees half a plan.
"""

from __future__ import annotations

import struct
import sys
import threading
from collections import deque
from typing import Callable, List, Optional, Tuple

import numpy as np

from tspfl_ros.messages import (MAX_FEEDBACK_GAINS, MAX_PLAN_POINTS,
                                MAX_PLAN_WIDTH, PlanArrays, PlanError, Ragged,
                                tracked_from_arrays)

#: s: the interpreter's thread switch interval while the controller runs
SWITCH_INTERVAL = 2e-4
#: bytes: the longest string field of a plan (names, units, the pattern)
MAX_STRING = 4096

_I32, _U32, _I64, _F64 = (struct.Struct(f) for f in ('<i', '<I', '<q', '<d'))


class _Cdr:
    """A cursor over little-endian CDR; alignment counts from the end of
    the 4-byte encapsulation header. Raises PlanError naming the field for
    anything out of bounds."""

    def __init__(self, raw):
        self.raw = memoryview(raw)
        self.size = len(raw)
        if self.size < 4 or bytes(self.raw[:2]) != b'\x00\x01':
            raise PlanError('the serialized plan is not CDR little endian')
        self.o = 4

    def _take(self, n: int, align: int, what: str) -> int:
        o = self.o + (-(self.o - 4) % align)
        if o + n > self.size:
            raise PlanError(f'{what}: the serialized plan is truncated '
                            f'({self.size} bytes)')
        self.o = o + n
        return o

    def u8(self, what):
        return self.raw[self._take(1, 1, what)]

    def i32(self, what):
        return _I32.unpack_from(self.raw, self._take(4, 4, what))[0]

    def u32(self, what):
        return _U32.unpack_from(self.raw, self._take(4, 4, what))[0]

    def i64(self, what):
        return _I64.unpack_from(self.raw, self._take(8, 8, what))[0]

    def f64(self, what):
        return _F64.unpack_from(self.raw, self._take(8, 8, what))[0]

    def count(self, what: str, item: int, most: int) -> int:
        k = self.u32(what)
        if k > most:
            raise PlanError(f'{what}: {k} elements, more than the {most} a '
                            f'plan may have')
        if k * item > self.size - self.o:
            raise PlanError(f'{what}: a count of {k} in a {self.size}-byte '
                            f'plan')
        return k

    def string(self, what: str) -> str:
        k = self.count(what, 1, MAX_STRING + 1)
        o = self._take(k, 1, what)
        try:
            return bytes(self.raw[o:o + max(k - 1, 0)]).decode()
        except UnicodeDecodeError:
            raise PlanError(f'{what}: not UTF-8') from None

    def strings(self, what: str, most: int = MAX_PLAN_WIDTH) -> list:
        return [self.string(f'{what}[{i}]')
                for i in range(self.count(what, 4, most))]

    def doubles(self, what: str, most: int) -> np.ndarray:
        k = self.count(what, 8, most)
        if not k:
            return np.empty(0)
        o = self._take(8 * k, 8, what)
        return np.frombuffer(self.raw, '<f8', k, o).astype(float)

    def skip_doubles(self, what: str) -> None:
        k = self.count(what, 8, self.size)
        if k:
            self._take(8 * k, 8, what)

    def header(self, what: str) -> Tuple[int, int]:
        sec, nanosec = self.i32(f'{what}.stamp'), self.u32(f'{what}.stamp')
        self.string(f'{what}.frame_id')
        return sec, nanosec


#: points read per numpy step on the fast path (bounds each step's hold
#: of the interpreter)
CHUNK = 2048


def _point(c: _Cdr, what: str, i: int, fields) -> Tuple[list, list, int]:
    """One point read generically: (the offsets of each field's count,
    each field's values, the offset of its time_from_start)."""
    counts, values = [], []
    for f in fields:
        counts.append(c.o + (-(c.o - 4) % 4))
        values.append(c.doubles(f'{what}.points[{i}].{f}', MAX_PLAN_WIDTH))
    at = c.o + (-(c.o - 4) % 4)
    c.i32(f'{what}.points[{i}].time_from_start')
    c.u32(f'{what}.points[{i}].time_from_start')
    return counts, values, at


def _points_fast(c: _Cdr, what: str, fields, k: int):
    """Points that all have the widths of the first three: their layout
    repeats, every point once the alignment settles or every two points,
    so they are read with strided numpy gathers, in chunks. None when they
    do not (the caller reads them one by one)."""
    first = [c.o]
    p = []
    for i in range(3):
        p.append(_point(c, what, i, fields))
        first.append(c.o)
    widths = [v.size for v in p[0][1]]
    if any([v.size for v in q[1]] != widths for q in p) or 0 in widths:
        return None
    align = [(o - 4) % 8 for o in first]
    if align[1] == align[2]:        # from point 1 on, one point repeats
        i0, period = 1, 1
    elif align[0] == align[2]:      # two points repeat
        i0, period = 0, 2
    else:
        return None
    stride = first[i0 + period] - first[i0]
    n_rest = k - i0
    end = first[i0] + (n_rest // period) * stride
    if n_rest % period:
        end += first[i0 + 1] - first[i0]
    if end > c.size:
        raise PlanError(f'{what}.points: the serialized plan is truncated '
                        f'({c.size} bytes)')
    u32 = np.frombuffer(c.raw, '<u4', (c.size - 4) // 4, 4)
    i32 = u32.view('<i4')
    f64 = np.frombuffer(c.raw, '<f8', (c.size - 4) // 8, 4)
    t = np.empty(k)
    rows = {f: np.empty((k, w)) for f, w in zip(fields, widths)}
    if i0:                          # point 0 as read
        for f, v in zip(fields, p[0][1]):
            rows[f][0] = v
        t[0] = i32[(p[0][2] - 4) // 4] + 1e-9 * u32[(p[0][2] - 4) // 4 + 1]
    for lo in range(i0, k, CHUNK):
        hi = min(k, lo + CHUNK)
        for phase in range(period):
            counts, _, at = p[i0 + phase]
            idx = np.arange(lo + (phase - lo + i0) % period, hi, period)
            if not idx.size:
                continue
            base = (idx - i0 - phase) // period * stride
            for f, w, o in zip(fields, widths, counts):
                if np.any(u32[(base + o - 4) // 4] != w):
                    return None
                d = o + 4 + (-o % 8)        # the values, aligned to 8
                rows[f][idx] = f64[((base + d - 4) // 8)[:, None]
                                   + np.arange(w)]
            j = (base + at - 4) // 4
            t[idx] = i32[j] + 1e-9 * u32[j + 1]
    c.o = end
    return t, rows


def _points(c: _Cdr, what: str, fields) -> Tuple[np.ndarray, dict]:
    """The points of a trajectory: times (s) and each field as a (k,
    width) array (or Ragged)."""
    k = c.count(f'{what}.points', 8 * len(fields) + 8, MAX_PLAN_POINTS)
    if k >= 4:
        o = c.o
        fast = _points_fast(c, what, fields, k)
        if fast is not None:
            return fast
        c.o = o                     # read them one by one instead
    t = np.empty(k)
    rows = {f: None for f in fields}
    for i in range(k):
        for f in fields:
            v = c.doubles(f'{what}.points[{i}].{f}', MAX_PLAN_WIDTH)
            r = rows[f]
            if r is None:
                rows[f] = r = np.empty((k, v.size))
            if isinstance(r, Ragged):
                continue
            if v.size != r.shape[1]:
                rows[f] = Ragged(i, v.size)
            else:
                r[i] = v
        sec = c.i32(f'{what}.points[{i}].time_from_start')
        t[i] = sec + 1e-9 * c.u32(f'{what}.points[{i}].time_from_start')
    return t, {f: (np.empty((0, 0)) if r is None else r)
               for f, r in rows.items()}


def read_plan(raw) -> PlanArrays:
    """The fields of a serialized tspfl_msgs/SwingUpPlan the controller
    reads; raises PlanError naming the field that cannot be read."""
    c = _Cdr(raw)
    sec, nanosec = c.header('header')
    pattern = c.string('joint_pattern')
    joint_names = c.strings('joint_names')
    c.doubles('torque_limits', MAX_PLAN_WIDTH)
    c.f64('torque_margin')
    seed = c.i64('seed')
    goal_level = c.i32('goal_level_requested')
    c.header('joint_trajectory.header')
    jt_names = c.strings('joint_trajectory.joint_names')
    t, joint = _points(c, 'joint_trajectory', ('positions', 'velocities',
                                               'accelerations', 'effort'))
    task_space = c.string('task_space_trajectory.task_space')
    coordinate_names = c.strings('task_space_trajectory.coordinate_names')
    coordinate_units = c.strings('task_space_trajectory.coordinate_units')
    t_task, task = _points(c, 'task_space_trajectory',
                           ('y', 'y_dot', 'y_ddot'))
    feedback_period = c.f64('feedback_period')
    feedback_kind = c.u8('feedback_kind')
    most = MAX_FEEDBACK_GAINS * MAX_PLAN_WIDTH * 2 * MAX_PLAN_WIDTH
    feedback_gains = c.doubles('feedback_gains', most)
    hold_position = c.doubles('hold_position', MAX_PLAN_WIDTH)
    hold_gain = c.doubles('hold_gain', 2 * MAX_PLAN_WIDTH ** 2)
    hold_period, hold_region = c.f64('hold_period'), c.f64('hold_region')
    c.i64('statistics.nodes_simulated')
    c.skip_doubles('statistics.nodes_kept_per_depth')
    c.i64('statistics.depth_reached')
    c.f64('statistics.step_duration')
    planning_time = c.f64('statistics.planning_time')
    return PlanArrays(
        joint_pattern=pattern, joint_names=jt_names or joint_names,
        task_space=task_space, coordinate_names=tuple(coordinate_names),
        coordinate_units=tuple(coordinate_units), t=t, t_task=t_task,
        joint=joint, task=task, feedback_kind=feedback_kind,
        feedback_gains=feedback_gains, feedback_period=feedback_period,
        hold_position=hold_position, hold_gain=hold_gain,
        hold_period=hold_period, hold_region=hold_region, seed=seed,
        goal_level=goal_level,
        key=(sec, nanosec, seed, planning_time, t.size))


class PlanIntake:
    """Serialized plans in (:meth:`submit`, any thread), prepared plans out
    (:meth:`take`): read, checked and prepared by one worker thread, in
    arrival order. ``prepare(tracked)`` builds what the controller tracks
    (``ControllerCore.prepare``); ``on_ready()`` is called from the worker
    when a result is waiting (the node triggers a guard condition)."""

    def __init__(self, robot, prepare: Callable, on_ready: Callable = None):
        self.robot, self.prepare = robot, prepare
        self.on_ready = on_ready
        self._jobs: deque = deque()
        self._done: deque = deque()
        self._wake = threading.Condition()
        self._closed = False
        self.busy = False
        if sys.getswitchinterval() > SWITCH_INTERVAL:
            sys.setswitchinterval(SWITCH_INTERVAL)
        self._thread = threading.Thread(target=self._work, daemon=True,
                                        name='plan intake')
        self._thread.start()

    def submit(self, raw) -> None:
        with self._wake:
            self._jobs.append(raw if isinstance(raw, bytes) else bytes(raw))
            self._wake.notify()

    def refuse(self, why: str) -> None:
        """A plan refused before it was read (``why``)."""
        self._done.append((None, None, why))
        if self.on_ready is not None:
            self.on_ready()

    def take(self) -> List[Tuple[Optional[tuple], object, Optional[str]]]:
        """The results so far: (plan key or None, prepared plan or None,
        why it was refused or None)."""
        out = []
        while self._done:
            out.append(self._done.popleft())
        return out

    def process(self, raw) -> Tuple[Optional[tuple], object, Optional[str]]:
        """One plan, in the calling thread."""
        key = None
        try:
            arrays = read_plan(raw)
            key = arrays.key
            return key, self.prepare(tracked_from_arrays(self.robot,
                                                         arrays)), None
        except ValueError as exc:       # PlanError, PlanRefused among them
            return key, None, str(exc)
        except Exception as exc:        # noqa: BLE001 (refused, not fatal)
            return key, None, f'could not be read: {exc!r}'

    def _work(self) -> None:
        while True:
            with self._wake:
                while not self._jobs and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                raw = self._jobs.popleft()
                self.busy = True
            result = self.process(raw)
            self.busy = False
            self._done.append(result)
            if self.on_ready is not None:
                try:
                    self.on_ready()
                except Exception:   # noqa: BLE001 (the node is closing)
                    pass

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify()
        self._thread.join(timeout=1.0)

