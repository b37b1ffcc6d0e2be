#!/usr/bin/env bash
# The main job, on a fresh Debian machine: build, then run the paper's ankle
# (ODE, 30 Hz real time) with three controllers in hot standby -- lqr, gains
# (the paper's K = [320, 25]) and open_loop -- record everything as a rosbag2
# MCAP bag, inject impulses over /impulse, swap the active controller at run
# time over the parameter service, and finish with a plot and a summary.
#
#   launch_scripts/demo.sh            # writes out/demo/{bag/, demo.png, demo.svg}
#
# Everything goes over DDS on ROS_DOMAIN_ID (default: a random one in 10..99,
# so it does not meet other runs); run `ROS_DOMAIN_ID=N launch_scripts/ros2 topic echo /joint_states`
# (or the real `ros2`) in another terminal to watch it.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
"$repo/launch_scripts/setup.sh"
bin="${CARGO_TARGET_DIR:-$repo/target}/release"
ros2="$repo/launch_scripts/ros2"
out="${DEMO_OUT:-$repo/out/demo}"
rm -rf "$out"; mkdir -p "$out"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((10 + RANDOM % 90))}"
export ROS_DISTRO=kilted RUST_LOG="${RUST_LOG:-info,rustdds=error,ros2_client=error}"
t0=$(date +%s%N)
say() {
  local ms=$((($(date +%s%N) - t0) / 1000000))
  printf '\033[1m[demo %3d.%01ds]\033[0m %s\n' $((ms / 1000)) $((ms % 1000 / 100)) "$*"
}

pids=()
cleanup() {
  trap - EXIT INT TERM
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
trap 'exit 130' INT TERM

say "ROS_DOMAIN_ID=$ROS_DOMAIN_ID; logs in $out/*.log"
for law in lqr gains open_loop; do
  "$bin/controller_node" --law "$law" 2>"$out/$law.log" & pids+=($!)
done
"$bin/record" -o "$out/bag" >"$out/record.log" 2>&1 & rec=$!; pids+=($rec)
# The sim waits for its 4 subscribers (3 controllers + the recorder), so the
# bag holds the run from t = 0. It runs until we stop it at the end.
"$bin/sim_node" --active lqr --wait-subscribers 4 2>"$out/sim.log" & sim=$!; pids+=($sim)
say "sim_node (ankle, 30 Hz) + controllers lqr, gains, open_loop + recorder started; lqr in charge"

# `ros2 impulse` waits for the sim to acknowledge (Fast DDS acks ride on its
# heartbeat, ~2.5 s), so it runs in the background and the timeline stays put.
impulse() { "$ros2" impulse "$1" >>"$out/impulses.log" 2>&1 & jobs_bg+=($!); }
jobs_bg=()
sleep 3
say "impulse: 3 N·m about the hinge for one tick (0.1 N·m·s) -> lqr catches it"
impulse 3.0
sleep 4
say "swap: ros2 param set /sim active_controller gains"
"$ros2" param set /sim active_controller gains
sleep 1
say "impulse: 3 N·m again -> the paper's K = [320, 25] catches it faster"
impulse 3.0
sleep 4
say "swap to an unknown controller is refused:"
"$ros2" param set /sim active_controller pid || true
say "swap: open_loop, then a small push -> it falls to the ground"
"$ros2" param set /sim active_controller open_loop
impulse 0.5
sleep 4
for j in "${jobs_bg[@]}"; do wait "$j" || echo "an impulse was not acknowledged (see $out/impulses.log)" >&2; done
kill -INT "$sim"; wait "$sim" || { echo "sim_node failed; see $out/sim.log" >&2; exit 1; }
say "sim stopped; closing the bag"
kill -INT "$rec"; wait "$rec" || true
grep -h RECORDED "$out/record.log" || true

say "plot: $out/demo.png (+ .svg) from the bag, with the discrete-theory overlay"
"$bin/plot" "$out/bag" -o "$out/demo.png" --svg \
  --title "demo bag: ankle 30 Hz, lqr → gains → open_loop, an impulse under each"
echo
echo "Bag: $out/bag (rosbag2 MCAP: ros2 bag info / Foxglove / rosbags read it)"
echo "Plot: $out/demo.png"
