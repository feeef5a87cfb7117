#!/usr/bin/env bash
# The test command behind `make test` (run after tools/setup.sh).
# Extra arguments go to pytest, e.g. tools/test.sh -k dds -x
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source .venv/bin/activate
export MPLBACKEND=Agg
set +e
python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "ERROR: pytest collected no tests (exit 5): that is a failure here." >&2
    exit 1
fi
exit "$rc"
