#!/usr/bin/env bash
# Set up the tspfl workspace in .venv/ (the target of `make setup`).
#
# Steps, each skipped when its inputs have not changed since it last succeeded
# (stamps in .venv/.tspfl/):
#   1. tools     check python3.11 (with headers), cmake, a C/C++ compiler, make
#   2. venv      create .venv with python3.11 -m venv, pip pinned
#   3. pip       pip install -r requirements.txt -c constraints.txt
#   4. cmake     rewrite the ROS wheels' build-machine paths in .venv/share/**/*.cmake
#   5. colcon    colcon build of the packages in src/ whose build inputs changed
#   6. link      .pth for the symlink-installed Python packages; executables in .venv/bin;
#                .venv/bin/activate also sets AMENT_PREFIX_PATH, CMAKE_PREFIX_PATH, NUMBA_CACHE_DIR
#   7. smoke     after a build: every package found in the ament index, imports, interfaces load
#   8. numba     compile every numba kernel into the on-disk cache (tools/warm_numba.py), so
#                that no node compiles at start-up or on its first request; keyed by the
#                cache directory .venv/bin/activate names (a hash of the numba sources)
#
# Any failure stops the script with a message naming the step.
# Environment: PYTHON (default python3.11, else python3), TSPFL_VENV (default <repo>/.venv).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="${TSPFL_VENV:-$ROOT/.venv}"
STAMPS="$VENV/.tspfl"
PIP_VERSION="26.3"
STEP="start"

on_exit() {
    local rc=$?
    if [ "$rc" -ne 0 ]; then
        echo "" >&2
        echo "tspfl setup FAILED in step '$STEP' (exit code $rc)." >&2
        echo "Fix the error shown above and run 'make setup' again." >&2
    fi
}
trap on_exit EXIT

STEP_START=$SECONDS
step() {
    if [ "$STEP" != "start" ] && [ $((SECONDS - STEP_START)) -ge 2 ]; then
        echo "    ($STEP: $((SECONDS - STEP_START)) s)"
    fi
    STEP="$1"
    STEP_START=$SECONDS
    echo "==> [$1] $2"
}

fail() {
    echo "ERROR: $*" >&2
    exit 1
}

sha_of() {
    # sha256 of the given strings and files, in order
    { for x in "$@"; do if [ -f "$x" ]; then cat "$x"; else printf '%s\n' "$x"; fi; done; } \
        | sha256sum | cut -d' ' -f1
}

# --------------------------------------------------------------------------
step tools "checking build tools"
if [ -z "${PYTHON:-}" ]; then
    if command -v python3.11 >/dev/null 2>&1; then PYTHON=python3.11; else PYTHON=python3; fi
fi
command -v "$PYTHON" >/dev/null 2>&1 || fail "$PYTHON not found: install Python 3.11 (Debian 12: apt-get install python3 python3-venv python3-dev)"
PYVER="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
[ "$PYVER" = "3.11" ] || fail "$PYTHON is Python $PYVER; the ROS 2 Jazzy wheels need CPython 3.11 (set PYTHON=/path/to/python3.11)"
PYINC="$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
[ -f "$PYINC/Python.h" ] || fail "Python headers missing ($PYINC/Python.h): apt-get install python3-dev"
"$PYTHON" -c 'import venv, ensurepip' 2>/dev/null || fail "the venv module is incomplete: apt-get install python3-venv"
for tool in cmake make gcc g++; do
    command -v "$tool" >/dev/null 2>&1 || fail "$tool not found: apt-get install cmake build-essential"
done

# --------------------------------------------------------------------------
step venv "virtual environment $VENV"
if [ -x "$VENV/bin/python" ] && ! "$VENV/bin/python" -c '' 2>/dev/null; then
    fail "$VENV exists but its python does not run (was the base interpreter moved?): remove $VENV and run make setup again"
fi
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
    { "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "pip==$PIP_VERSION" 2>&1 1>&3 \
          | { grep -v "is ignored: it is neither a file nor a directory" || true; } >&2; } 3>&1
    echo "    created with $("$VENV/bin/python" --version), pip $PIP_VERSION"
else
    echo "    exists"
fi
mkdir -p "$STAMPS"
PY="$VENV/bin/python"

# --------------------------------------------------------------------------
step pip "pinned packages (requirements.txt, locked by constraints.txt)"
PIP_KEY="$(sha_of "python $PYVER" "pip $PIP_VERSION" requirements.txt constraints.txt)"
if [ "$(cat "$STAMPS/pip" 2>/dev/null || true)" = "$PIP_KEY" ]; then
    echo "    up to date (requirements.txt and constraints.txt unchanged)"
else
    # This machine's pip config names local index directories that hold only some
    # projects; pip warns once per project it does not find there. Drop that noise.
    { "$PY" -m pip install --quiet --disable-pip-version-check \
          -r requirements.txt -c constraints.txt 2>&1 1>&3 \
          | { grep -v "is ignored: it is neither a file nor a directory" || true; } >&2; } 3>&1
    # Everything installed must be in the lock, so a new machine gets what was tested.
    "$PY" -m pip freeze --exclude-editable | "$PY" tools/setup_helpers.py check-lock constraints.txt
    echo "$PIP_KEY" > "$STAMPS/pip"
    echo "    installed"
fi

# --------------------------------------------------------------------------
step cmake "repairing the wheels' CMake paths"
"$PY" tools/setup_helpers.py fix-cmake "$VENV"

# --------------------------------------------------------------------------
step colcon "building src/ into $VENV"
# --symlink-install: Python sources of the ament_python packages are used in
# place, so editing them needs no rebuild; only build inputs (package.xml,
# setup.py, setup.cfg, resource/, data files, interfaces, CMake) are hashed.
COLCON_ARGS=(--base-paths src --merge-install --symlink-install
             --install-base "$VENV" --build-base "$VENV/colcon/build"
             --event-handlers desktop_notification- status-
             --cmake-args -DBUILD_TESTING=OFF "-DPython3_EXECUTABLE=$PY")
CHANGED="$("$PY" tools/setup_helpers.py changed-packages "$VENV" "$STAMPS/colcon" "${COLCON_ARGS[*]}")"
if [ -z "$CHANGED" ]; then
    echo "    nothing to rebuild (no build input changed)"
else
    echo "    building: $CHANGED"
    # shellcheck disable=SC2086
    env VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" \
        AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" \
        COLCON_LOG_PATH="$VENV/colcon/log" COLCON_HOME="$VENV/colcon/home" \
        "$VENV/bin/colcon" build "${COLCON_ARGS[@]}" --packages-select $CHANGED
fi

# --------------------------------------------------------------------------
step link "Python path and executables"
"$PY" tools/setup_helpers.py link "$VENV"
"$PY" tools/setup_helpers.py activate "$VENV" "$ROOT"
if [ -n "$CHANGED" ]; then
    step smoke "checking the rebuilt workspace"
    env AMENT_PREFIX_PATH="$VENV" "$PY" tools/setup_helpers.py smoke "$VENV"
    # Only now are the packages recorded as built: a failed check rebuilds them next time.
    # shellcheck disable=SC2086
    "$PY" tools/setup_helpers.py record-packages "$VENV" "$STAMPS/colcon" "${COLCON_ARGS[*]}" $CHANGED
fi

# --------------------------------------------------------------------------
step numba "numba kernels in the on-disk cache"
# (the cache directory the venv's activate names: a hash of the numba sources)
NUMBA_DIR="$(env -u NUMBA_CACHE_DIR bash -c 'source "$1/bin/activate" >/dev/null && echo "${NUMBA_CACHE_DIR:-}"' _ "$VENV")"
[ -n "$NUMBA_DIR" ] || fail "$VENV/bin/activate does not set NUMBA_CACHE_DIR"
# (numba also checks each cached function against its source file's time
# stamp and size: a checkout that only touches the files recompiles too)
NUMBA_STAMPS="$(grep -rl --include='*.py' 'import numba' src | LC_ALL=C sort | xargs stat -c '%n %Y %s')"
NUMBA_KEY="$(sha_of "$NUMBA_DIR" "$NUMBA_STAMPS" constraints.txt tools/warm_numba.py)"
if [ "$(cat "$STAMPS/numba" 2>/dev/null || true)" = "$NUMBA_KEY" ] && [ -d "$NUMBA_DIR" ]; then
    echo "    up to date (numba sources unchanged)"
else
    env -u NUMBA_CACHE_DIR bash -c 'source "$1/bin/activate" >/dev/null && exec python tools/warm_numba.py' _ "$VENV"
    echo "$NUMBA_KEY" > "$STAMPS/numba"
fi

if [ "$VENV" = "$ROOT/.venv" ]; then ACTIVATE=".venv/bin/activate"; else ACTIVATE="$VENV/bin/activate"; fi
step done "setup complete in $SECONDS s. Enter the environment with:  source $ACTIVATE"
