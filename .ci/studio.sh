#!/usr/bin/env bash
# The studio's browser tests (tests/studio, marker "browser") need a real browser: Debian's
# chromium package, driven by Playwright for Python. Playwright's own browser download
# ('playwright install') is never used. With CI=true those tests fail instead of skipping when
# either is missing, so this script must run before 'make test'.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x /usr/bin/chromium ]; then
    SUDO=""
    [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y chromium
fi
# Playwright itself comes with the test environment (the 'studio' extra in the Makefile)
