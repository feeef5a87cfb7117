# Enter the tspfl environment (created by `make setup`). The usual way is
#     source .venv/bin/activate
# which `make setup` extends to set AMENT_PREFIX_PATH, CMAKE_PREFIX_PATH
# and NUMBA_CACHE_DIR as well (the block at the end of that file, written
# by tools/setup_helpers.py). This script does the same for scripts and
# habits that source setup_env.sh:
#     source setup_env.sh

if [ -n "${BASH_SOURCE[0]:-}" ]; then
    _tspfl_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
elif [ -n "${ZSH_VERSION:-}" ]; then
    _tspfl_root="$(cd "$(dirname "${(%):-%x}")" && pwd)"
else
    _tspfl_root="$(pwd)"
fi

if [ ! -f "$_tspfl_root/.venv/bin/activate" ]; then
    echo "setup_env.sh: $_tspfl_root/.venv is missing: run 'make setup' first" >&2
    unset _tspfl_root
    return 1 2>/dev/null || exit 1
fi

# shellcheck disable=SC1091
. "$_tspfl_root/.venv/bin/activate"
unset _tspfl_root
if [ -z "${TSPFL_ROOT:-}" ]; then
    echo "setup_env.sh: .venv/bin/activate does not set up tspfl yet: run 'make setup'" >&2
    return 1 2>/dev/null || exit 1
fi
