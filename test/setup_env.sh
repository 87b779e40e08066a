#!/usr/bin/env bash
# Set up hyd-rig on a fresh machine, or bring an existing set-up up to date. Idempotent.
#   1. a Python venv (.venv, or $HYD_RIG_VENV) with config/requirements.txt (re-installed when it changes),
#   2. `colcon build` of src/ into build/ and install/ (the layout `ros2 run` uses),
#   3. a check that colcon sees all four packages as ament_python.
# Source it (`. test/setup_env.sh`) to get the environment; run it to just set up.
set -euo pipefail
HYD_RIG_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${HYD_RIG_VENV:-$HYD_RIG_ROOT/.venv}"
PY="${HYD_RIG_PYTHON:-$(command -v python3.11 || command -v python3)}"
REQ="$HYD_RIG_ROOT/config/requirements.txt"

say() { printf '[setup] %s\n' "$*"; }

if [ ! -x "$VENV/bin/python" ]; then
  say "creating venv $VENV with $("$PY" --version 2>&1)"
  "$PY" -m venv "$VENV"
fi
want="$(sha256sum "$REQ" | cut -d' ' -f1)"
have="$(cat "$VENV/.hyd-rig-requirements" 2>/dev/null || true)"
if [ "$want" != "$have" ]; then
  say "installing config/requirements.txt into $VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQ"
  echo "$want" > "$VENV/.hyd-rig-requirements"
fi

# the control desk's plotting library (npm, src/hyd_io_bridge/package.json) before the build
# copies it into the package; and Debian's chromium + chromium-driver for the desk's browser tests
DESK="$HYD_RIG_ROOT/src/hyd_io_bridge"
want_js="$(sha256sum "$DESK/package-lock.json" | cut -d' ' -f1)"
# (neither stops the set-up if it fails: everything but the desk works without them, and the
# desk and its tests say what is missing)
if [ "$want_js" != "$(cat "$DESK/node_modules/.hyd-rig-lock" 2>/dev/null || true)" ]; then
  if ! command -v npm >/dev/null; then
    say "npm missing: the control desk will not start (apt-get install -y npm, then run this again)"
  else
    say "installing the desk's plotting library (npm ci in src/hyd_io_bridge)"
    if (cd "$DESK" && npm ci --no-audit --no-fund --loglevel=error >/dev/null); then
      echo "$want_js" > "$DESK/node_modules/.hyd-rig-lock"
    else
      say "npm ci in src/hyd_io_bridge FAILED: the control desk will not start"
    fi
  fi
fi
# Debian packages the tests use: Chromium and its driver (the desk's browser tests), nftables
# and iproute2 (the multi-host tests' lossy link and network namespaces)
need_deb=()
[ -x /usr/bin/chromium ] || need_deb+=(chromium)
[ -x /usr/bin/chromedriver ] || need_deb+=(chromium-driver)
command -v nft >/dev/null || need_deb+=(nftables)
command -v ip >/dev/null || need_deb+=(iproute2)
if [ ${#need_deb[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing ${need_deb[*]} (Debian packages the tests use)"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_deb[@]}"; } >/dev/null 2>&1 \
      || say "apt-get could not install ${need_deb[*]}: the tests that need them will fail or skip"
  else
    say "${need_deb[*]} missing and not installable here: the desk's browser tests will fail, the multi-host tests skip (apt-get install -y ${need_deb[*]})"
  fi
fi

# shellcheck disable=SC1091
set +u; . "$VENV/bin/activate"; set -u
cd "$HYD_RIG_ROOT"
mkdir -p log
say "colcon build (src/ -> install/)"
# from scratch: a module removed or moved in src/ must not linger in install/ and still import
# (a fresh clone has none; 7 s for the four packages)
rm -rf build install
if ! colcon build --base-paths src --event-handlers console_cohesion- summary- > log/colcon-build.txt 2>&1; then
  cat log/colcon-build.txt; say "colcon build FAILED"; exit 1
fi
types="$(colcon list --base-paths src)"
if [ "$(printf '%s\n' "$types" | grep -c '(ros.ament_python)')" -ne 4 ]; then
  printf '%s\n' "$types"; say "colcon does not see four ament_python packages (check package.xml)"; exit 1
fi
set +u; . "$HYD_RIG_ROOT/install/setup.bash"; set -u
say "ready: $(python --version), $(printf '%s\n' "$types" | wc -l) packages built"
