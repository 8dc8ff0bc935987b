#!/usr/bin/env bash
# Debian tools the tests use: strace (the mission store's fsync test reads its system calls).
# Usage: bash tools/setup_tools.sh
set -euo pipefail
if ! command -v strace >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq strace >/dev/null
    else
        echo "setup_tools: strace missing and not root: install it (apt-get install strace)" >&2
        exit 1
    fi
fi
