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
    echo "demo: the paper's PAAAA robot (config/paaaa.yaml; about 5 s of planning on 2 quiet cores, then the swing-up); make demo ARGS='--robot pa' runs the Acrobot"
fi
exec tspfl_bringup "$@"
