#!/usr/bin/env bash
# Set up everything the tests need on a fresh machine, then run them.
#   scripts/test.sh                 the whole suite (what CI runs)
#   scripts/test.sh -m "not slow"   the fast unit tests only
# Installs Debian's chromium for the browser tests when it is missing (needs root or sudo),
# creates .venv with the project and its test extras, and runs pytest in it.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x /usr/bin/chromium ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q chromium
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e '.[test]'
exec .venv/bin/python -m pytest "$@"
