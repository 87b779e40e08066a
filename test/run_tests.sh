#!/usr/bin/env bash
# The test command: sets up everything needed (test/setup_env.sh), then runs the test suite.
# Extra arguments go to pytest, e.g. `test/run_tests.sh -k plant -x`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck disable=SC1091
. "$here/setup_env.sh"
cd "$HYD_RIG_ROOT"
# the groups in order of scope: ROS-free first, then one node, the graph, the faults, the install
# (a path among the arguments runs just that)
groups=(test/unit test/node test/graph test/faults test/install)
for a in "$@"; do
  if [ -e "${a%%::*}" ]; then groups=(); break; fi
done
exec python -m pytest "${groups[@]}" "$@"
