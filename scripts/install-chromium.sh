#!/usr/bin/env bash
# Headless Chromium for the browser tests of `alliance view` (tests/test_view.py).
# Does nothing when a Chromium is already on PATH; as root on Debian or Ubuntu it installs
# the distribution's package; otherwise it says what to do and leaves the choice to you
# (the browser tests then fail, naming this script, unless ALLIANCE_NO_BROWSER=1).
set -euo pipefail
for name in chromium chromium-browser google-chrome; do
    if command -v "$name" >/dev/null 2>&1; then
        exit 0
    fi
done
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing chromium (Debian package) for the browser tests" >&2
    export DEBIAN_FRONTEND=noninteractive
    if ! apt-get install -y -q chromium >/dev/null 2>&1; then
        apt-get update -q >/dev/null
        apt-get install -y -q chromium >/dev/null
    fi
    exit 0
fi
echo "note: no Chromium found; the browser tests need one (as root: apt-get install chromium)" >&2
