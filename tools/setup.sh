#!/usr/bin/env bash
# Install what a fresh Debian machine lacks for building, testing and running the demo:
# Debian packages (as root, only when missing) and the Python venv of reference peers (.venv).
#   tools/setup.sh           # CI peers (lcm==1.5.3)
#   tools/setup.sh --bench   # also the benchmark peers (Pinocchio, apriltag, ...)
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
for pkg in iproute2 util-linux liblcm-bin libglib2.0-0 python3-venv gcc pkg-config; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
# npm installs Foxglove's schema package for the Foxglove log tests (tools/foxglove-schemas.sh)
# and the operator console's build and browser-test packages (services/console/web).
command -v npm >/dev/null 2>&1 || need+=(nodejs npm)
# The console's browser tests (tests/console.rs) drive Debian's chromium headless.
dpkg-query -W -f='${Status}' chromium 2>/dev/null | grep -q "install ok installed" || need+=(chromium)
if [ ${#need[@]} -gt 0 ]; then
    if [ "$(id -u)" != "0" ]; then
        echo "setup: missing Debian packages: ${need[*]} (run as root, or apt-get install them)" >&2
        exit 1
    fi
    echo "setup: apt-get install ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
fi

req=tools/python/requirements-ci.txt
[ "${1:-}" = "--bench" ] && req=tools/python/requirements-bench.txt
stamp=".venv/.installed-$(basename "$req" .txt)-$(sha256sum "$req" tools/python/requirements-ci.txt | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
    [ -x .venv/bin/python ] || python3 -m venv .venv
    .venv/bin/pip install -q -r "$req"
    touch "$stamp"
fi

# Foxglove's published JSON Schemas (npm @foxglove/schemas), for tests/foxglove.rs.
tools/foxglove-schemas.sh

# The operator console's build dependencies (three.js, esbuild, playwright-core; pinned in
# services/console/web/package-lock.json, never committed): services/console/build.rs bundles
# the page with them. Reinstalled when the lock file changes.
web=services/console/web
web_stamp="$web/node_modules/.installed-$(sha256sum "$web/package-lock.json" | cut -c1-16)"
if [ ! -f "$web_stamp" ]; then
    npm ci --silent --no-audit --no-fund --prefix "$web" >/dev/null
    touch "$web_stamp"
fi
