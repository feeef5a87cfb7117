#!/usr/bin/env bash
# The demo behind `make demo` (run after tools/setup.sh): the closed-loop
# swing-up, simulator, planner and controller as separate ROS 2 processes
# (tspfl_bringup). Arguments are passed on, e.g.
#     make demo ARGS='--robot aaaaa --seed 2'
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source .venv/bin/activate
export MPLBACKEND=Agg
if [ "$#" -eq 0 ]; then
    echo "demo: the paper's PAAAA robot (config/paaaa.yaml) swung up to the upright at rest and balanced there for 10 s: trajectory optimization from a straight line to the upright (about 10 s on 2 cores; the first run also compiles the optimizer's functions), then the motion; make demo ARGS='--robot pa' runs the Acrobot (about a minute)"
fi
# goal level 4: the plan ends at the upright at rest and the controller
# balances the chain there; ARGS come last, so they override these
exec tspfl_bringup --goal-level 4 --hold 10 --max-planning-time 1500 \
    --timeout 2400 "$@"
