#!/usr/bin/env bash
# The main job: set up, then run the paper's experiments on the emulated
# device — the firmware (C, host port) with the control core, the CiA 402
# drives, the ADS1232 load cell and a patient model over a virtual CAN bus in
# virtual time — print our figures beside the paper's and write a report
# (out/report/report.md with plots).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Both plants side by side; the error budget (each imperfection alone: 7 x 19 more runs,
# ~10 min on 2 cores) is `gard report` without --no-budget (docs/experiments.md has its figures).
exec .venv/bin/gard report -o out/report --force --no-budget "$@"   # the main job makes the report anew
