#!/usr/bin/env bash
# Install into .venv (if needed) and run the demo on localhost.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/ecoswarm ] || { python3 -m venv .venv && .venv/bin/python -m pip install --quiet -e .; }
[ -d web/node_modules ] || (cd web && npm ci --no-audit --no-fund --loglevel=error)
exec .venv/bin/ecoswarm demo "$@"
