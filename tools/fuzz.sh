#!/usr/bin/env bash
# Fuzz every target of tests/fuzz.rs on the stable toolchain (bolero's random engine inside
# cargo test), each for --seconds N (default 10), one after the other, and print one line per
# target: run time, iterations per second, kept corpus inputs replayed, random inputs run.
#   tools/fuzz.sh [--seconds N] [--release] [TARGET_FILTER]
# A failing target prints its input (and BOLERO_RANDOM_SEED to reproduce it); save that input
# as tests/__fuzz__/<target>/crashes/<name> so that every later `cargo test --test fuzz`
# (tools/test.sh) replays it.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=10
profile=()
filter=()
while [ $# -gt 0 ]; do
    case "$1" in
        --seconds) secs="$2"; shift 2 ;;
        --release) profile=(--release); shift ;;
        -h|--help) sed -n 2,8p "$0"; exit 0 ;;
        *) filter=("$1"); shift ;;
    esac
done
case "$secs" in ''|*[!0-9]*) echo "error: --seconds $secs: a whole number of seconds" >&2; exit 2 ;; esac
export BOLERO_RANDOM_TEST_TIME_MS=$((secs * 1000))
nice -n 10 cargo test -q "${profile[@]}" -p apprentice-tests --test fuzz -- \
    --test-threads=1 --nocapture "${filter[@]}" 2>&1 |
    sed -n -e 's/^\.\{0,1\}test \([a-z_]*\) \.\.\.\t\(run time.*\)/\1: \2/p' -e '/panicked\|FAILED\|BOLERO_RANDOM_SEED\|^test result/p'
exit "${PIPESTATUS[0]}"
