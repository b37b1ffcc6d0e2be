#!/usr/bin/env bash
# The one test command (README, .ci/run): formatting, lints, the Rust tests,
# then the cross-process and rclpy tests against the release binaries.
#   STACK_LONG_TESTS=1  also runs the long soak tests
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
"$repo/launch_scripts/setup.sh"
step() { printf '\n\033[1m== %s\033[0m\n' "$*"; }

step "cargo fmt --check"
cargo fmt --all -- --check
step "cargo clippy --all-targets -D warnings"
cargo clippy --release --workspace --all-targets --quiet -- -D warnings
step "cargo test (release)"
cargo test --release --workspace --quiet
step "pytest: cross-process and rclpy tests"
export STACK_BIN_DIR="$repo/target/release" STACK_REQUIRE_BINS=1 ROS_DISTRO=kilted
export STACK_LOG_DIR="${STACK_LOG_DIR:-$repo/target/test-logs}"
cd tests
exec "$repo/.venv/bin/python" -m pytest -q "$@"
