#!/usr/bin/env bash
# Sets everything up, then runs the whole test suite (lint, unit tests, scenario regression).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
exec .venv/bin/python -m pytest -q "$@"
