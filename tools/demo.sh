#!/usr/bin/env bash
# The demo behind `make demo` (run after tools/setup.sh): the closed-loop
# swing-up, simulator, planner and controller as separate ROS 2 processes
# (tspfl_bringup). Arguments are passed on, e.g.
#     make demo ARGS='--robot aaaaa --seed 2'
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source setup_env.sh
export MPLBACKEND=Agg
if [ "$#" -eq 0 ]; then
    # The paper's PAAAA robot plans too slowly and too rarely survives the
    # closed-loop check for a demo yet (README, planner results); the
    # Acrobot swings up in about half a minute. `make demo ARGS='--robot
    # paaaa'` runs the paper's robot.
    echo "demo: the Acrobot (config/pa.yaml); make demo ARGS='--robot paaaa' swings up the paper's 5-link robot (2-3 min of planning here)"
    set -- --robot pa
fi
exec tspfl_bringup "$@"
