"""Soak: a long realtime bringup run with re-planning; memory per process.

    python bench/soak_bench.py [--minutes 10] [--warmup 2] [--robot pa]
                               [--period 5] [--no-bag] [--out soak.json]
                               [--domain ID]

Starts ``tspfl_bringup --mode realtime`` (the simulator paced by the wall
clock, so --minutes of sim time take about as long) with re-planning left
on and its attempt limit raised (``controller:replan.max_attempts``), and
the recorder unless --no-bag. Every --period s it reads the resident set
size (VmRSS, /proc/<pid>/status) of the bringup, the simulator, the
planner, the controller and the recorder. At the end it stops the bringup
with SIGINT and prints, per process, the RSS after the warm-up and at the
end and the least-squares slope of RSS over time after the warm-up
(MB/min), and the run's rates from the bringup's summary (joint states per
s of wall time, real-time factor, re-plans). The target is a slope under
0.1 MB/min for every process after the warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def rss_mb(pid: int):
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    m = re.search(r'^VmRSS:\s+(\d+) kB', text, re.M)
    return int(m.group(1)) / 1024.0 if m else None


def slope_mb_per_min(t, y) -> float:
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.size < 3:
        return float('nan')
    return float(np.polyfit(t / 60.0, y, 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--minutes', type=float, default=10.0,
                    help='minutes of wall time (and about as much sim time)')
    ap.add_argument('--warmup', type=float, default=2.0,
                    help='minutes left out of the slopes')
    ap.add_argument('--robot', default='pa')
    ap.add_argument('--period', type=float, default=5.0,
                    help='s between RSS readings')
    ap.add_argument('--no-bag', action='store_true')
    ap.add_argument('--out', default='', help='also write the table as JSON')
    ap.add_argument('--domain', type=int, default=0,
                    help='ROS_DOMAIN_ID for the run (0: as in the '
                         'environment); take one no one else uses')
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix='tspfl_soak_'))
    seconds = 60.0 * args.minutes
    cmd = ['tspfl_bringup', '--robot', args.robot, '--mode', 'realtime',
           '--duration', f'{seconds:.0f}', '--max-sim-time', f'{seconds:.0f}',
           '--timeout', f'{seconds + 900:.0f}',
           '--param', 'controller:replan.max_attempts:=100000',
           '--summary-json', str(work / 'summary.json'),
           '--log-dir', str(work / 'nodes')]
    cmd += ['--no-bag'] if args.no_bag else ['--bag', str(work / 'bag')]
    print('soak: ' + ' '.join(cmd), flush=True)
    out_path = work / 'bringup.out'
    env = dict(os.environ)
    if args.domain:
        env['ROS_DOMAIN_ID'] = str(args.domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # an empty plan library: every request is planned, not looked up
    env['TSPFL_PLAN_LIBRARY'] = tempfile.mkdtemp(prefix='tspfl_soak_library_')
    with open(out_path, 'wb') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                cwd=REPO, start_new_session=True, env=env)
    pids = {'bringup': proc.pid}
    samples = {}                 # name -> [(t, MB)]
    t0 = time.monotonic()
    tracking_at = None
    try:
        while proc.poll() is None:
            text = out_path.read_text(errors='replace')
            m = re.search(r'started sim \(pid (\d+)\), planner \(pid (\d+)\), '
                          r'controller \(pid (\d+)\)', text)
            if m:
                pids.update(sim=int(m.group(1)), planner=int(m.group(2)),
                            controller=int(m.group(3)))
            m = re.search(r'recorder pid (\d+)', text)
            if m:
                pids['recorder'] = int(m.group(1))
            if tracking_at is None and 'tracking from t =' in text:
                tracking_at = time.monotonic() - t0
            now = time.monotonic() - t0
            for name, pid in pids.items():
                mb = rss_mb(pid)
                if mb is not None:
                    samples.setdefault(name, []).append((now, mb))
            if now > seconds + 900:
                break
            time.sleep(args.period)     # the sampling period of a benchmark
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=120)
    text = out_path.read_text(errors='replace')
    summary = {}
    if (work / 'summary.json').exists():
        summary = json.loads((work / 'summary.json').read_text())
    start = (tracking_at or 0.0) + 60.0 * args.warmup
    rows = []
    for name in ('bringup', 'sim', 'planner', 'controller', 'recorder'):
        pts = [(t, mb) for t, mb in samples.get(name, []) if t >= start]
        if not pts:
            continue
        t, mb = zip(*pts)
        rows.append({'process': name, 'rss_after_warmup_mb': mb[0],
                     'rss_end_mb': mb[-1], 'rss_max_mb': max(mb),
                     'slope_mb_per_min': slope_mb_per_min(t, mb),
                     'readings': len(pts), 'minutes': (t[-1] - t[0]) / 60})
    print(f'\nsoak: {args.robot}, realtime, {args.minutes:g} min, warm-up '
          f'{args.warmup:g} min after the start of tracking; exit code '
          f'{proc.returncode}; logs in {work}')
    print(f'{"process":<11} {"RSS after warm-up MB":>21} {"RSS end MB":>11} '
          f'{"RSS max MB":>11} {"slope MB/min":>13} {"readings":>9}')
    for r in rows:
        print(f'{r["process"]:<11} {r["rss_after_warmup_mb"]:>21.1f} '
              f'{r["rss_end_mb"]:>11.1f} {r["rss_max_mb"]:>11.1f} '
              f'{r["slope_mb_per_min"]:>13.3f} {r["readings"]:>9d}')
    if summary:
        wall = summary.get('wall_time') or float('nan')
        print(f'rates: {summary.get("samples", 0)} joint states over '
              f'{summary.get("duration", 0.0):.1f} s of sim time in '
              f'{wall:.1f} s of wall time ({summary.get("samples", 0) / wall:.0f}'
              f' per s; {summary.get("real_time_factor", 0.0):.3f} x real time); '
              f're-plans {summary.get("replans")} received of '
              f'{summary.get("replan_attempts")} requested')
    m = re.search(r'^  /joint_states: .*$', text, re.M)
    if m:
        print('recorder: ' + m.group(0).strip())
    if args.out:
        Path(args.out).write_text(json.dumps({'rows': rows,
                                              'summary': summary}, indent=1))
    return 0 if rows and all(r['slope_mb_per_min'] < 0.1 for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
