# Enter the tspfl environment (created by `make setup`):
#     source setup_env.sh
# Activates .venv and sets AMENT_PREFIX_PATH (what ament_index_python and
# `ros2 run` use to find packages and executables), CMAKE_PREFIX_PATH and
# NUMBA_CACHE_DIR (below).
# rclpy needs nothing else: the ROS wheels set LD_LIBRARY_PATH themselves.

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

_tspfl_prepend() {
    # _tspfl_prepend VAR DIR: put DIR first in the colon list VAR, once
    local current
    eval "current=\${$1:-}"
    case ":$current:" in
        *":$2:"*) ;;
        *) eval "export $1=\"$2\${current:+:\$current}\"" ;;
    esac
}
_tspfl_prepend AMENT_PREFIX_PATH "$VIRTUAL_ENV"
_tspfl_prepend CMAKE_PREFIX_PATH "$VIRTUAL_ENV"
export AMENT_PREFIX_PATH CMAKE_PREFIX_PATH
unset -f _tspfl_prepend

# numba checks a cached compiled function against its own file only, not
# against the files it calls into (tspfl_sim/chain.py is called by the
# planner's kernels and the compiled tracking law): a change there would
# leave stale machine code in the cache. So the cache lives in a
# directory named by a hash of every source file that uses numba; older
# ones are removed.
_tspfl_cache="$_tspfl_root/.venv/numba_cache"
_tspfl_key="$(grep -rl --include='*.py' 'import numba' "$_tspfl_root/src" \
    | LC_ALL=C sort | xargs cat | sha1sum | cut -c1-12)"
export NUMBA_CACHE_DIR="$_tspfl_cache/$_tspfl_key"
if [ -d "$_tspfl_cache" ]; then
    find "$_tspfl_cache" -mindepth 1 -maxdepth 1 -type d \
        ! -name "$_tspfl_key" -exec rm -rf {} +
fi
unset _tspfl_root _tspfl_cache _tspfl_key
