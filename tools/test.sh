#!/usr/bin/env bash
# The test command (README, .ci/run): formatting, lints, every test, doc tests, generated-code
# drift. Tests that use UDP multicast enter a private network namespace themselves.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
export CARGO_TERM_COLOR=${CARGO_TERM_COLOR:-never}
echo "== cargo fmt --check"
cargo fmt --all --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -q -- -D warnings
echo "== generated LCM code is up to date"
tools/regen-lcmtypes.sh --check
echo "== tests"
# Cross-process tests start the service binaries: build them all first.
cargo build --workspace --bins -q
if cargo nextest --version >/dev/null 2>&1; then
    cargo nextest run --workspace --no-fail-fast
    cargo test --workspace --doc -q
else
    cargo test --workspace --no-fail-fast
fi
