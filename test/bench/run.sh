#!/usr/bin/env bash
# Run a benchmark script of test/bench/ in the project's environment (sets it up if needed):
#   test/bench/run.sh bench_plant_sim.py [args]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck disable=SC1091
. "$here/../setup_env.sh"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((150 + $$ % 50))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d)}"
script="$1"; shift
exec python "$here/$script" "$@"
