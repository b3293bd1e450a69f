#!/usr/bin/env bash
# bench/round_trip.sh: the state->plan round trip outside the solve, leg by leg, with the
# spin-waits off and on (controller runtime.spin_wait_us, bridge --spin-wait-us), in lockstep
# co-process runs with both processes under SCHED_FIFO (needs root or CAP_SYS_NICE).
#
#   bench/round_trip.sh [--runs N] [--out FILE] [--scenario FILE] [...]
#
# Builds the release binaries, then runs bench/round_trip.py (its --help lists every option):
# N runs per mode (default 10), interleaved, and writes the JSON (default out/round_trip.json;
# the committed one is bench/round_trip.json, rendered into docs/performance.md by
# bench/tables.py). Exit code 1 when a run fails, 2 on a usage or build error.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
if [[ "${1:-}" == -h || "${1:-}" == --help ]]; then
    sed -n '2,11p' "$0"
    python3 "$root/bench/round_trip.py" --help
    exit 0
fi
(cd "$root" && cargo build --release -q -p controller -p sim-bridge) || exit 2
exec python3 "$root/bench/round_trip.py" "$@"
