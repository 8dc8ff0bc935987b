#!/usr/bin/env bash
# Install a Debian package unless a probe finds it: root installs it with apt-get, anyone else
# is told what to install. Usage: bash tools/need_package.sh PACKAGE PROBE [ARG...]
# (PROBE ARG...: a command that succeeds when the package is there, e.g. `command -v strace`).
set -euo pipefail
package=$1
shift
if "$@" >/dev/null 2>&1; then
    exit 0
fi
if [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$package" >/dev/null
else
    echo "need_package: $package missing and not root: install it (apt-get install $package)" >&2
    exit 1
fi
