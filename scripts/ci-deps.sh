#!/usr/bin/env bash
# Installs from Debian what CI's tests need and this machine lacks: only Chromium (the viewer's browser
# test, MMGRASP_REQUIRE_CHROMIUM=1). Nothing of Node.js or npm is needed: three.js comes straight from
# the npm registry (scripts/fetch_npm_package.py), so a preinstalled Node.js is never touched (Debian's
# npm package conflicts with one that brings its own npm: "held broken packages").
# Test hooks (crates/cli/tests/ci_deps.rs): MMGRASP_CHROMIUM (the browser's path), MMGRASP_APT_GET.
set -euo pipefail
chromium=${MMGRASP_CHROMIUM:-/usr/bin/chromium}
apt_get=${MMGRASP_APT_GET:-apt-get}
if [ -x "$chromium" ]; then
  echo "ci-deps: $chromium is there"
  exit 0
fi
echo "ci-deps: installing chromium"
"$apt_get" update -qq
DEBIAN_FRONTEND=noninteractive "$apt_get" install -y -qq chromium > /dev/null
