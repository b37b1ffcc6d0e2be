#!/usr/bin/env bash
# Run the libFuzzer target on the CDR decoding + validation of every message
# type the stack accepts, for a bounded time.
#
#   fuzz/run.sh [SECONDS] [CORPUS_DIR]     (default 30 s, capped at 60 s)
#
# Installs cargo-fuzz if it is missing; exits 77 ("skip") if that fails.
# cargo-fuzz needs nightly-only flags (-Zsanitizer=address); RUSTC_BOOTSTRAP=1
# lets the stable toolchain accept them. A crash leaves the input in
# fuzz/artifacts/cdr_decode/ and exits non-zero; replay it with
#   RUSTC_BOOTSTRAP=1 cargo fuzz run cdr_decode fuzz/artifacts/cdr_decode/<file>
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-30}
if (( secs > 60 )); then secs=60; fi
corpus=${2:-corpus/cdr_decode}
mkdir -p "$corpus"

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz/run.sh: cargo-fuzz missing: cargo install cargo-fuzz --locked" >&2
    if ! cargo install cargo-fuzz --locked >&2; then
        echo "fuzz/run.sh: SKIP: cargo-fuzz could not be installed" >&2
        exit 77
    fi
fi
export RUSTC_BOOTSTRAP=1
cargo fuzz build cdr_decode
exec cargo fuzz run cdr_decode "$corpus" -- \
    -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1
