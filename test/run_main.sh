#!/usr/bin/env bash
# The main job: sets up everything needed (test/setup_env.sh), then runs the graph on the
# simulated rig (hyd_msgs_util main_job). Extra arguments go to the main job (see --help).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck disable=SC1091
. "$here/setup_env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$HYD_RIG_ROOT/install/hyd_backstepping/lib/hyd_backstepping/main_job" "$@"
