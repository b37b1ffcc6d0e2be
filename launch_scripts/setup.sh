#!/usr/bin/env bash
# Install what the stack needs on a fresh Debian machine, idempotently:
#   - Debian: libode-dev (ODE 0.16.2, double precision), pkg-config, python3-venv, and the
#     tools of the tests and the bench (iproute2, chromium, cyclonedds-tools for ddsperf)
#   - .venv/ : rclpy (ROS 2 Kilted, Fast DDS) and the test/reference packages
#   - the release build of every binary in the workspace
# Says what it installs; skips what is already there.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
say() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }

need_apt=()
pkg-config --exists ode 2>/dev/null || need_apt+=(libode-dev)
command -v pkg-config >/dev/null || need_apt+=(pkg-config)
command -v cc >/dev/null || need_apt+=(gcc)
python3 -c "import ensurepip, venv" 2>/dev/null || need_apt+=(python3-venv)
command -v ip >/dev/null || need_apt+=(iproute2)
command -v chromium >/dev/null || need_apt+=(chromium)  # the live page's browser test (tests/test_viz.py)
command -v ddsperf >/dev/null || need_apt+=(cyclonedds-tools)  # bench's Cyclone DDS peer (ddsperf ping/pong)
if [ ${#need_apt[@]} -gt 0 ]; then
  say "installing Debian packages: ${need_apt[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import rclpy, control, rosbags, pytest_timeout, websockets" 2>/dev/null; then
  say "creating .venv with rclpy (ROS 2 Kilted) and the test packages (tests/requirements.txt)"
  python3 -m venv .venv
  .venv/bin/pip install -q --upgrade pip >/dev/null
  .venv/bin/pip install -q -r tests/requirements.txt
fi

command -v cargo >/dev/null || { echo "setup: cargo not found (install Rust with rustup)" >&2; exit 1; }
say "building the workspace (release)"
cargo build --release --workspace --bins --quiet
say "ready: binaries in target/release, Python in .venv"
