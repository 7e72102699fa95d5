#!/usr/bin/env bash
# Sets everything up, then runs the whole test suite (lint, unit tests, scenario regression).
# Tests marked `quiet` (they measure this machine's timing or memory) run first and alone; the rest
# then runs on every core (pytest-xdist). Arguments go to both pytest runs (e.g. a test file).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
rc=0
.venv/bin/python -m pytest -q -m quiet "$@" || rc=$?
if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then  # 5: the arguments selected no quiet test
  exit "$rc"
fi
exec .venv/bin/python -m pytest -q -m "not quiet" -n auto --dist worksteal "$@"
