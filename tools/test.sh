#!/usr/bin/env bash
# Install everything into .venv and run lint and the whole test suite.
# Usage: bash tools/test.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test]'
bash tools/setup_browser.sh   # Debian chromium for Playwright, npm packages of the page
bash tools/setup_postgres.sh  # Debian's PostgreSQL: the database tests run on it and SQLite
bash tools/need_package.sh strace command -v strace  # tests/unit/test_companion_bounds.py
.venv/bin/ruff check .
# Two workers (pytest-xdist): most flight tests wait on simulated time, not on CPU. The
# wall-clock-sensitive files and the heavy multi-process ones run in one group, first, on one
# worker (tests/conftest.py); every other file runs whole on the other. Every test takes free
# ports and its own temporary directories. `-n 0` runs everything serially.
.venv/bin/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder "$@"
