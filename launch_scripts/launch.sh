#!/usr/bin/env bash
# Start the sim and several controllers with one command, on $ROS_DOMAIN_ID
# (default 0). Ctrl-C (or SIGTERM) stops them all; if any of them dies, the
# rest are stopped too.
#
#   launch_scripts/launch.sh [--active NAME] [--controllers "lqr gains open_loop"]
#                            [--robots N] [-- SIM_ARGS...]
#
# Each controller is "law" or "law:name" (e.g. "gains:stiff"); extra
# controller flags go in CONTROLLER_ARGS_<name> (e.g. CONTROLLER_ARGS_stiff="--k 500,40").
# --robots N starts N robots side by side on the one domain, robot K in the
# namespace /robotK (a sim and all the controllers each, every node started
# with `--ros-args -r __ns:=/robotK`; each sim's clock goes to /robotK/clock, as
# N sims have N time bases); without it, one robot in the root namespace.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${STACK_BIN_DIR:-$repo/target/release}"
active="lqr"
controllers="lqr gains open_loop"
robots=""
while [ $# -gt 0 ]; do
  case "$1" in
    --active) active="$2"; shift 2 ;;
    --controllers) controllers="$2"; shift 2 ;;
    --robots) robots="$2"; shift 2 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "launch.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [ -n "$robots" ] && { [[ "$robots" == *[!0-9]* ]] || [ "$robots" -lt 1 ]; }; then
  echo "launch.sh: --robots needs a positive integer, got '$robots'" >&2; exit 2
fi
export ROS_DISTRO="${ROS_DISTRO:-kilted}"
pids=()
cleanup() {
  trap - EXIT INT TERM
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for _ in 1 2 3 4 5 6 7 8 9 10; do
    alive=0; for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null && alive=1; done
    [ $alive -eq 0 ] && break; sleep 0.2
  done
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
trap 'exit 130' INT TERM
# start_robot NS: one sim and its controllers; NS empty = the root namespace
# (no ROS arguments at all), else "/robotK".
start_robot() {
  local ros=()
  local clock=()
  if [ -n "$1" ]; then ros=(--ros-args -r "__ns:=$1"); clock=(-r "/clock:=$1/clock"); fi
  for c in $controllers; do
    law="${c%%:*}"; name="${c#*:}"
    var="CONTROLLER_ARGS_${name}"
    # shellcheck disable=SC2086
    "$bin/controller_node" --law "$law" --name "$name" ${!var:-} ${ros[@]+"${ros[@]}"} & pids+=($!)
  done
  "$bin/sim_node" --active "$active" ${sim_args[@]+"${sim_args[@]}"} ${ros[@]+"${ros[@]}"} ${clock[@]+"${clock[@]}"} & pids+=($!)
}
sim_args=("$@")
if [ -z "$robots" ]; then
  start_robot ""
else
  for k in $(seq 1 "$robots"); do start_robot "/robot$k"; done
fi
# Stop everything when any child exits (wait -n returns on the first one).
set +e
wait -n "${pids[@]}"
rc=$?
set -e
exit $rc
