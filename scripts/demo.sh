#!/usr/bin/env bash
# Sets everything up, then runs the demo scenario: the robot stands up and drives forward.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/hybrid-drake run scenarios/drive_straight.yaml "$@"
