#!/usr/bin/env bash
# The demo behind `make demo` (run after tools/setup.sh).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source setup_env.sh
export MPLBACKEND=Agg
if python -c 'import importlib.util, sys; sys.exit(0 if importlib.util.find_spec("tspfl_planner.demo") else 1)' 2>/dev/null; then
    exec python -m tspfl_planner.demo "$@"
fi
cat <<'MSG'
tspfl demo: NOT AVAILABLE YET.

The closed-loop swing-up demo (simulator, planner and controller as separate
ROS 2 processes) comes with later issues; this workspace has none of those
nodes yet, and no planner demo (tspfl_planner.demo) either.

What exists and works now: the environment (.venv), the tspfl_msgs
interfaces, and the package scaffolding. `make test` shows it working,
including processes talking tspfl_msgs over DDS.
MSG
