#!/usr/bin/env bash
# The model-update benchmark: times WalkingModel::update on the recorded ticks of the shipped
# scenarios (controller/src/model/tests/data/ticks.txt) and the in-process part of a tick before
# the solve in a closed-loop push_recovery run; prints p50/p99/max.
#   bench/model_update.sh            (MODEL_UPDATE_PASSES=N: passes over the ticks, default 20)
set -euo pipefail
if [[ "${1:-}" == -h || "${1:-}" == --help ]]; then sed -n 2,5p "$0"; exit 0; fi
cd "$(dirname "$0")/.."
cargo nextest run --release -p system-tests --run-ignored only --no-capture \
    -E 'binary_id(system-tests::model_ticks) & test(=model_update_timing)'
