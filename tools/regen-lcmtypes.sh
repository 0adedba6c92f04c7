#!/usr/bin/env bash
# Regenerate lcmtypes/src/gen from lcmtypes/lcm/**/*.lcm. The generated code is committed; the
# lcmtypes drift test fails when this script would change it.
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(find lcmtypes/lcm -name '*.lcm' | LC_ALL=C sort)
cargo run -q -p apprentice-lcmgen --bin apprentice-lcmgen -- "$@" --out lcmtypes/src/gen "${files[@]}"
