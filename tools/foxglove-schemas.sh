#!/usr/bin/env bash
# Foxglove's published JSON Schemas, from the npm package @foxglove/schemas (MIT).
#   tools/foxglove-schemas.sh            # install the package into .npm-foxglove (once)
#   tools/foxglove-schemas.sh --vendor   # also rewrite services/logger/foxglove/*.json from it
#   tools/foxglove-schemas.sh --dir      # print the directory the package's schemas are dumped to
# The logger embeds the vendored copies (include_str!); tests/foxglove.rs checks that they equal
# the package's and validates every Foxglove message the logger writes against the package's.
set -euo pipefail
cd "$(dirname "$0")/.."
VERSION=2.1.0
SCHEMAS="FrameTransforms SceneUpdate RawImage CompressedImage CameraCalibration Log"
pkg=.npm-foxglove
if [ ! -f "$pkg/.installed-$VERSION" ]; then
    mkdir -p "$pkg"
    npm install --silent --no-audit --no-fund --prefix "$pkg" "@foxglove/schemas@$VERSION" >/dev/null
    touch "$pkg/.installed-$VERSION"
fi
out="$pkg/jsonschema"
mkdir -p "$out"
# The package ships the schemas as JavaScript objects (dist/jsonschema); write each as JSON.
node -e '
const s = require(process.argv[1] + "/node_modules/@foxglove/schemas/jsonschema");
const fs = require("fs");
for (const n of process.argv.slice(3)) {
  fs.writeFileSync(process.argv[2] + "/" + n + ".json", JSON.stringify(s[n], null, 2) + "\n");
}' "$PWD/$pkg" "$out" $SCHEMAS
case "${1:-}" in
    --vendor)
        for n in $SCHEMAS; do cp "$out/$n.json" "services/logger/foxglove/$n.json"; done
        echo "vendored $SCHEMAS from @foxglove/schemas@$VERSION"
        ;;
    --dir) echo "$PWD/$out" ;;
esac
