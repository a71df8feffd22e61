#!/usr/bin/env bash
# The main job: set up, then run every GARD mode on the emulated device and
# print each mode's errors beside the paper's figures.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/gard demo "$@"
