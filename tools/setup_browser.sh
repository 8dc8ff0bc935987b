#!/usr/bin/env bash
# Browser tests' needs: Debian's chromium (Playwright drives it by executable path; never
# `playwright install`) and the page's npm packages (Leaflet, uPlot) in web/node_modules.
# Usage: bash tools/setup_browser.sh
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
        echo "setup_browser: chromium missing and not root: install it (apt-get install chromium)" >&2
        exit 1
    fi
fi
(cd web && npm ci --no-audit --no-fund --loglevel=error)
echo "setup_browser: $(chromium --version 2>/dev/null | head -1), web/node_modules ready"
