#!/usr/bin/env bash
# The long soak (issue "Reliability"): 10 min at 30 Hz and 2 min at 1 kHz in
# real-time mode, two controllers in hot standby (lqr, gains) and a switch of
# active_controller every few seconds; plus the multi-host outage longer than
# the DDS participant lease (needs root for ip netns). Prints the numbers
# (overruns, stale/fallback ticks, lost events, command latency, RSS at start
# and end) and writes them to $STACK_LOG_DIR/soak-*.json.
#
#   launch_scripts/soak.sh            # ~15 minutes
#   launch_scripts/soak.sh -k 30hz    # extra pytest arguments
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
"$repo/launch_scripts/setup.sh"
py="$repo/.venv/bin/python"
[ -x "$py" ] || py="${PYTHON:-python3}"
export STACK_BIN_DIR="$repo/target/release" STACK_REQUIRE_BINS=1 ROS_DISTRO=kilted STACK_LONG_TESTS=1
export STACK_LOG_DIR="${STACK_LOG_DIR:-$repo/target/test-logs}"
mkdir -p "$STACK_LOG_DIR"
cd tests
set +e
"$py" -m pytest -m soak -s -q -p no:cacheprovider test_reliability_soak.py test_reliability_netns.py "$@" 2>&1 \
    | tee "$STACK_LOG_DIR/soak.log" | grep --line-buffered -E '^SOAK|passed|failed|skipped|Error'
status=${PIPESTATUS[0]}
set -e
echo "soak reports: $STACK_LOG_DIR/soak-*.json"
exit "$status"
