#!/usr/bin/env bash
# Regenerate what is generated from the message definitions, both committed and drift-checked:
# - lcmtypes/src/gen from lcmtypes/lcm/**/*.lcm (the LCM types);
# - lcmtypes/schemas/*.schema.json from the contract's Rust types (the JSON payloads carried
#   inside LCM messages, apprentice_contract::schema).
# With --check nothing is written and the script fails when either would change.
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(find lcmtypes/lcm -name '*.lcm' | LC_ALL=C sort)
cargo run -q -p apprentice-lcmgen --bin apprentice-lcmgen -- "$@" --out lcmtypes/src/gen "${files[@]}"
cargo run -q -p apprentice-contract --bin apprentice-schemas -- "$@" --out lcmtypes/schemas
