"""tspfl_bringup: the closed-loop swing-up in one command.

    tspfl_bringup [--robot paaaa] [--seed 0] [--mode lockstep|realtime]
                  [--duration S] [--max-planning-time S] [--param NAME:=VALUE]
                  [--overlay FILE] [--realistic] [--push JOINT:TORQUE:DURATION[:AFTER]]

Starts the simulator, the planner and the controller as separate processes,
each with ``--ros-args --params-file config/<robot>.yaml`` (what
``ros2 run <pkg> <node> --ros-args --params-file ...`` does on a full ROS 2
install), requests a swing-up plan over the /plan_swing_up action (its progress
shown while it plans) from the simulator's current state, lets the
controller execute it, stops every process (SIGINT to each process group,
then SIGKILL) and prints a summary computed from what the simulator
published on /joint_states (on /sim/true_joint_states, the true state, when
the simulated robot is imperfect).

``--overlay FILE`` adds a parameter file for every node after the robot's
(``--realistic``: the shipped ``config/realistic.yaml``, an imperfect robot
and the controller's matching estimator); ``--push`` asks /sim/push for a
torque pulse during balancing, AFTER s after the plan's end.

SIGINT (Ctrl-C) or SIGTERM at any moment (while the nodes start, while the
planner plans: the goal is cancelled, while the controller tracks, while
everything stops) takes the same path: every process stopped, the summary
of what was received until then printed, exit code 0.

Exit code: 0 when the run reached goal level 1 or was stopped by SIGINT or
SIGTERM, 1 when it did not reach it (or no plan was found), 2 on a usage or
start-up error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import yaml

from tspfl_bringup import recording      # the bag of every run
from tspfl_bringup.processes import (Child, StopSignals, Stopped,
                                     find_executable, stop_all)

NODES = (('sim', 'tspfl_sim', 'sim_node'),
         ('planner', 'tspfl_planner', 'planner_node'),
         ('controller', 'tspfl_controller', 'controller_node'))


class StartupError(RuntimeError):
    pass


#: the overlay --realistic adds (a name in config/, like the robots)
REALISTIC = 'realistic'
#: --realistic without --push: 1 N m for 0.1 s on the second joint (index
#: 1: the first actuated one of PA and PAAAA), 2 s after the plan's end
REALISTIC_PUSH = '1:1.0:0.1:2.0'
#: s after the plan's end a --push without AFTER starts
PUSH_AFTER = 2.0
#: s of sim time the run goes on at least after the last push's end
AFTER_LAST_PUSH = 5.0


def resolve_config(robot: str, option: str = '--robot') -> Path:
    """A path to a YAML file, or a robot name looked up in the installed
    share/tspfl_bringup/config (then the source tree's config/)."""
    path = Path(robot)
    if path.suffix in ('.yaml', '.yml') or os.sep in robot:
        if not path.is_file():
            raise StartupError(f'{option}: no such file {robot}')
        return path.resolve()
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory('tspfl_bringup'))
                    / 'config')
    except Exception:  # not installed: fall back to the source tree
        pass
    dirs.append(Path(__file__).resolve().parents[3] / 'config')
    for d in dirs:
        candidate = d / f'{robot.lower()}.yaml'
        if candidate.is_file():
            return candidate.resolve()
    known = sorted({p.stem for d in dirs if d.is_dir()
                    for p in d.glob('*.yaml')}
                   - ({REALISTIC} if option == '--robot' else set()))
    raise StartupError(f'{option}: no config for {robot!r}; known: {known}')


class PushSpec:
    """One --push JOINT:TORQUE:DURATION[:AFTER]: a rectangular torque pulse
    of TORQUE N m for DURATION s on JOINT (a joint name, or its index, 0 =
    the base joint), starting AFTER s (default PUSH_AFTER) after the plan's
    end."""

    def __init__(self, text: str):
        parts = text.split(':')
        if len(parts) not in (3, 4) or not parts[0]:
            raise StartupError(f'--push {text!r}: use '
                               f'JOINT:TORQUE:DURATION[:AFTER]')
        self.text = text
        self.joint = parts[0]
        try:
            self.torque = float(parts[1])
            self.duration = float(parts[2])
            self.after = float(parts[3]) if len(parts) == 4 else PUSH_AFTER
        except ValueError:
            raise StartupError(f'--push {text!r}: TORQUE, DURATION and AFTER '
                               f'are numbers (N m, s, s)') from None
        if not (self.duration > 0) or not all(
                map(math.isfinite, (self.torque, self.duration, self.after))):
            raise StartupError(f'--push {text!r}: DURATION must be > 0 and '
                               f'every number finite')

    def joint_name(self, names) -> str:
        """The joint's name among ``names`` (a name, or an index)."""
        if self.joint in names:
            return self.joint
        if self.joint.isdigit() and int(self.joint) < len(names):
            return names[int(self.joint)]
        raise StartupError(f'--push {self.text!r}: no joint {self.joint!r} '
                           f'(the joints: {list(names)}, or their index 0..'
                           f'{len(names) - 1})')


def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog='tspfl_bringup', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument('--robot', default='paaaa',
                    help='robot config: a name in config/ (pa, paaaa, papaa, '
                         'papap, aaaaa) or a path to a YAML file')
    ap.add_argument('--seed', type=int, default=0,
                    help="seed of the plan request (0: the planner's seed "
                         "parameter, from the config)")
    ap.add_argument('--mode', choices=('lockstep', 'realtime'),
                    default='lockstep', help='simulator timing')
    ap.add_argument('--duration', type=float, default=0.0,
                    help='s of sim time to run from the start of tracking '
                         '(0: the plan duration plus --hold, extended by '
                         're-plans)')
    ap.add_argument('--hold', type=float, default=1.0,
                    help='s of sim time after the (last) plan ends')
    ap.add_argument('--max-sim-time', type=float, default=60.0,
                    help='s of sim time at most, re-plans included')
    ap.add_argument('--max-planning-time', type=float, default=0.0,
                    help='s of wall time for the plan (0: planner parameter)')
    ap.add_argument('--goal-level', type=int, default=0,
                    help='goal level to plan for (0: planner parameter)')
    ap.add_argument('--param', action='append', default=[],
                    metavar='NAME:=VALUE',
                    help='extra ROS parameter for all three nodes, e.g. '
                         "'robot.torque_limit:=[5.0]' (repeatable); a "
                         "parameter set in a node's own section of the YAML "
                         "needs the node name: 'controller:replan.enabled:="
                         "false'")
    ap.add_argument('--log-dir', default='',
                    help='where the nodes write their output (default: a new '
                         'temporary directory)')
    ap.add_argument('--verbose', action='store_true',
                    help="show the nodes' output here instead of in log files")
    ap.add_argument('--record', default='',
                    help='save what the simulator published (.npz)')
    ap.add_argument('--summary-json', default='',
                    help='also write the summary as JSON here')
    ap.add_argument('--timeout', type=float, default=900.0,
                    help='s of wall time for the whole run')
    ap.add_argument('--startup-timeout', type=float, default=180.0,
                    help='s of wall time for the nodes to come up')
    imperfect = ap.add_argument_group(
        'an imperfect robot (docs/getting_started.md: An imperfect robot)')
    imperfect.add_argument(
        '--overlay', action='append', default=[], metavar='FILE',
        help='extra parameter file for every node, after the robot\'s (a '
             'name in config/ or a path; repeatable, later files win)')
    imperfect.add_argument(
        '--realistic', action='store_true',
        help='--overlay realistic: a 12-bit encoder differentiated at '
             '500 Hz, 4 ms sensing and 2 ms actuation delay, torque noise, '
             'friction, and the controller\'s matching estimator; without '
             f'--push also a push {REALISTIC_PUSH} (1 N m for 0.1 s on '
             'joint index 1, 2 s after the plan\'s end)')
    imperfect.add_argument(
        '--push', action='append', default=[],
        metavar='JOINT:TORQUE:DURATION[:AFTER]',
        help='push the robot through /sim/push: TORQUE N m on JOINT (name '
             f'or index) for DURATION s, AFTER s (default {PUSH_AFTER:g}) '
             'after the plan\'s end (repeatable); the run goes on at least '
             f'{AFTER_LAST_PUSH:g} s of sim time after the last push')
    recording.add_recording_arguments(ap)    # --bag DIR, --no-bag
    return ap.parse_args(argv)


def main(argv=None) -> int:
    # A stop signal from here on is recorded, never raised: every wait
    # below looks at it, and the clean-up runs whatever the moment.
    with StopSignals() as stop:
        return _main(argv, stop)


def exit_code(summary, stopped: bool) -> int:
    """0 when the run reached goal level 1 or a stop signal ended it, else 1
    (no plan, or level 1 not reached)."""
    if stopped:
        return 0
    return 0 if summary is not None and summary.level_reached >= 1 else 1


def _pattern(cfg, config: Path) -> str:
    shared = _section(cfg, '**')
    return str(shared.get('robot.pattern') or config.stem.upper())


def _section(cfg, name):
    for key in (name, '/' + name):
        if key in (cfg or {}):
            return (cfg[key] or {}).get('ros__parameters', {}) or {}
    return {}


def _main(argv, stop: StopSignals) -> int:
    args = parse_args(argv)
    try:
        if args.robot.lower() == REALISTIC:
            raise StartupError(f'--robot {args.robot}: an overlay, not a '
                               f'robot: give it with --realistic')
        config = resolve_config(args.robot)
    except StartupError as exc:
        print(f'tspfl_bringup: {exc}', file=sys.stderr)
        return 2
    for p in args.param:
        if ':=' not in p:
            print(f'tspfl_bringup: --param {p!r}: use NAME:=VALUE',
                  file=sys.stderr)
            return 2
    try:
        overlays = [resolve_config(o, '--overlay') for o in args.overlay]
        if args.realistic:
            overlays.append(resolve_config(REALISTIC, '--realistic'))
        pushes = [PushSpec(p) for p in args.push]
        if args.realistic and not pushes:
            pushes = [PushSpec(REALISTIC_PUSH)]
    except StartupError as exc:
        print(f'tspfl_bringup: {exc}', file=sys.stderr)
        return 2
    args.overlay_files = overlays
    args.pushes = pushes
    cfg = yaml.safe_load(config.read_text())
    log_dir = Path(args.log_dir) if args.log_dir else Path(
        tempfile.mkdtemp(prefix='tspfl_bringup_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    extra = {
        'sim': [f'sim:mode:={args.mode}'],
        'planner': [],
        'controller': [f'controller:replan.hold_simulation:='
                       f'{"true" if args.mode == "lockstep" else "false"}'],
    }
    children = []
    rec = None     # the recorder, started first and stopped last
    run = None
    code = 1
    summary = None
    try:
        rec = recording.begin(args, config.stem, log_dir, stop=stop)
        for name, package, exe in NODES:
            stop.check()
            argv_ = [find_executable(package, exe), '--ros-args',
                     '--params-file', str(config)]
            for o in overlays:
                argv_ += ['--params-file', str(o)]
            for p in extra[name] + args.param:
                argv_ += ['-p', p]
            log = None if args.verbose else log_dir / f'{name}.log'
            children.append(Child(name, argv_, log))
        if overlays:
            print('tspfl_bringup: overlays: '
                  + ', '.join(str(o) for o in overlays), flush=True)
        print(f'tspfl_bringup: {config.stem} ({args.mode}): started '
              + ', '.join(f'{c.name} (pid {c.pid})' for c in children)
              + ('' if args.verbose else f'; node logs in {log_dir}'),
              flush=True)
        stop.check()
        from tspfl_bringup.run import ClosedLoopRun
        run = ClosedLoopRun(config, args, children, cfg, recorder=rec,
                            stop=stop)
        summary = run.execute()
        code = exit_code(summary, False)
    except Stopped:
        pass
    except (StartupError, FileNotFoundError) as exc:
        print(f'tspfl_bringup: {exc}', file=sys.stderr, flush=True)
        for c in children:
            if c.log_path is not None:
                print(f'--- {c.name} (exit {c.popen.poll()}):\n{c.tail()}',
                      file=sys.stderr)
        code = 2
    finally:
        if stop:
            print(f'\ntspfl_bringup: {stop.received}: stopping the nodes',
                  flush=True)
        killed = stop_all(list(reversed(children)))
        if killed:
            print(f'tspfl_bringup: had to SIGKILL {killed}', flush=True)
        recording.end(rec)     # after the nodes: their last messages
        if run is not None:
            if summary is None:
                summary = run.summary()      # what was received so far
            run.close()
    if stop:
        code = exit_code(summary, True)
        if summary is None:
            from tspfl_bringup.summary import RunSummary
            summary = RunSummary(pattern=_pattern(cfg, config), planned=False,
                                 plan_message=f'stopped by {stop.received} '
                                              f'before the plan was requested')
    if summary is not None:
        from tspfl_bringup.summary import format_summary
        print(format_summary(summary), flush=True)
        if args.summary_json:
            Path(args.summary_json).write_text(
                json.dumps(summary.to_dict(), indent=1))
    print('tspfl_bringup: all nodes stopped', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
