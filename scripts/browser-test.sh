#!/usr/bin/env bash
# End-to-end test of the browser GUI in headless Chromium (tests/browser/e2e.mjs, then
# tests/browser/plan.mjs), and the HTML report printed to PDF (tests/browser/print.mjs).
# Installs what it needs when missing (Debian chromium + chromium-driver and poppler-utils, the
# npm packages),
# then runs the test against KINCAL_BIN (default target/debug/kincal; build it first).
#   scripts/browser-test.sh                     # uses target/debug/kincal
#   KINCAL_BIN=target/release/kincal scripts/browser-test.sh
# KINCAL_SIM_BIN picks another binary for `kincal simulate`; KINCAL_MOCK=1 runs against a mock API.
set -euo pipefail
cd "$(dirname "$0")/.."

# chromium for the GUI and to print the report to PDF; poppler-utils' pdftoppm turns the PDF's
# pages into images for tests/browser/print.mjs.
missing=""
[ -x /usr/bin/chromium ] || missing=" chromium chromium-driver"
command -v pdftoppm >/dev/null || missing="$missing poppler-utils"
if [ -n "$missing" ]; then
  echo "browser-test: installing$missing" >&2
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi

if ! command -v node >/dev/null; then
  echo "browser-test: node (>= 18) is needed" >&2
  exit 1
fi

if [ ! -d tests/browser/node_modules/playwright-core ] || [ ! -d tests/browser/node_modules/axe-core ]; then
  (cd tests/browser && npm ci --no-audit --no-fund)
fi

export KINCAL_BIN="${KINCAL_BIN:-target/debug/kincal}"
node tests/browser/e2e.mjs
# The same GUI flow on PostgreSQL when a server is at hand (scripts/test starts one): the page
# must behave the same on both backends.
if [ -n "${KINCAL_TEST_PG:-}" ] && [ "${KINCAL_MOCK:-}" != "1" ]; then
  echo "browser-test: the GUI flow again, on PostgreSQL" >&2
  KINCAL_E2E_PG="$KINCAL_TEST_PG" node tests/browser/e2e.mjs
fi
# The "Plan poses" panel and the DH editor's joint limits (a real server, not the mock).
if [ "${KINCAL_MOCK:-}" != "1" ]; then
  node tests/browser/plan.mjs
  # The report printed to PDF by Chromium: whole tables and plots, no blank page.
  node tests/browser/print.mjs
fi
