# Enter the tspfl environment (created by `make setup`):
#     source setup_env.sh
# Activates .venv and sets AMENT_PREFIX_PATH (what ament_index_python and
# `ros2 run` use to find packages and executables) and CMAKE_PREFIX_PATH.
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
unset _tspfl_root
