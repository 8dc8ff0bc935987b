#!/usr/bin/env bash
# Browser tests' needs: Debian's chromium (Playwright drives it by executable path; never
# `playwright install`) and the page's npm packages (Leaflet, uPlot) in web/node_modules.
# Usage: bash tools/setup_browser.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/need_package.sh chromium command -v chromium
(cd web && npm ci --no-audit --no-fund --loglevel=error)
echo "setup_browser: $(chromium --version 2>/dev/null | head -1), web/node_modules ready"
