"""One line per level-1 search: what it ended with and a hash of its path,
to compare two versions of the search (same seeds, same plans).

    python bench/search_signature.py > after.txt   # then diff with before

Each line: configuration, seed, found, level, stop reason, depth reached,
children simulated, and the first 12 hex digits of the SHA-1 of the
path's knots q and torques tau. The budget is an hour, so that a loaded
machine does not end a search on its clock.
"""

from __future__ import annotations

import hashlib

import numpy as np

from tspfl_core.model import Robot
from tspfl_planner.search import SearchOptions, search

HOUR = 3600.0
CONFIGS = [
    ('default', SearchOptions(max_time=HOUR)),
    ('com', SearchOptions(energy='com', max_time=HOUR)),
    ('all', SearchOptions(energy='com', evaluation='all', depth_limit=20,
                          max_time=HOUR)),
    ('n5k4', SearchOptions(energy='com', actions_per_dim=5, branching=4.0,
                           max_time=HOUR)),
]


def main():
    robot = Robot.from_pattern('PAAAA')
    z = np.zeros(robot.n)
    for name, opts in CONFIGS:
        for seed in (0, 1):
            r = search(robot, z, z, opts, seed=seed)
            digest = hashlib.sha1(np.ascontiguousarray(r.q).tobytes()
                                  + r.tau.tobytes()).hexdigest()[:12]
            print(name, seed, r.found, r.level, r.stop_reason,
                  r.stats.depth_reached, r.stats.children_simulated, digest,
                  flush=True)


if __name__ == '__main__':
    main()
