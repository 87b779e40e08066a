#!/usr/bin/env bash
# The test command: sets up everything needed (test/setup_env.sh), then runs the test suite.
# Extra arguments go to pytest, e.g. `test/run_tests.sh -k plant -x`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck disable=SC1091
. "$here/setup_env.sh"
cd "$HYD_RIG_ROOT"
exec python -m pytest test "$@"
