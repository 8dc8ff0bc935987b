#!/usr/bin/env bash
# Database tests' needs: Debian's PostgreSQL server binaries (/usr/lib/postgresql/<N>/bin). The
# tests start their own throwaway server in a temporary directory (gcs/db/pgcluster.py); the
# package's own cluster service is not needed and not started here.
# Usage: bash tools/setup_postgres.sh
set -euo pipefail
bash "$(dirname "$0")/need_package.sh" postgresql bash -c 'ls /usr/lib/postgresql/*/bin/pg_ctl'
if [ "$(id -u)" = 0 ] && ! id postgres >/dev/null 2>&1; then
    echo "setup_postgres: no 'postgres' user to run the test server as (PostgreSQL refuses root)" >&2
    exit 1
fi
echo "setup_postgres: $(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)"
