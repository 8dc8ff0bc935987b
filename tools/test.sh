#!/usr/bin/env bash
# Install everything into .venv and run lint and the whole test suite.
# Usage: bash tools/test.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test]'
bash tools/setup_browser.sh   # Debian chromium for Playwright, npm packages of the page
.venv/bin/ruff check .
.venv/bin/python -m pytest "$@"
