#!/usr/bin/env bash
# bench/memory.sh: resident memory of the `controller run` process over many ticks.
#
# Builds the controller and the measurement program (bench/memory.rs, the controller package's
# example `memory`), then runs it: it starts `controller run` with the shipped configuration,
# plays a standing robot over iceoryx2 (one state per plan, as fast as the controller answers),
# and reads VmRSS and VmHWM from /proc/<pid>/status after 1 000, 10 000 and 50 000 ticks and at
# the end. The result (format miqp-memory/1: commit, date, CPU model, thread count, the samples,
# the growth) is printed and written as JSON.
#
#   bench/memory.sh [--ticks N] [--out FILE] [--config FILE] [--robot FILE]
#
#   --ticks N      states to send (default 100000)
#   --out FILE     where the JSON goes (default out/memory.json)
#   --config FILE  controller file (default config/controller.toml)
#   --robot FILE   robot file (default config/robots/icub.toml)
#
# Relative paths are taken from the directory the script is started in. Exit code 1 when the
# resident memory grew between the first and the last sample by more than the program's limit
# (a leak), 2 on a usage or set-up error. Linux only (/proc).
set -euo pipefail

here="$(pwd)"
root="$(cd "$(dirname "$0")/.." && pwd)"
out="out/memory.json"
args=()
while [ $# -gt 0 ]; do
    case "$1" in
        --ticks) args+=(--ticks "$2"); shift 2 ;;
        --out) out="$2"; shift 2 ;;
        --config | --robot)
            case "$2" in /*) p="$2" ;; *) p="$here/$2" ;; esac
            args+=("$1" "$p"); shift 2 ;;
        -h | --help) sed -n '2,20p' "$0"; exit 0 ;;
        *) echo "memory.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
case "$out" in /*) ;; *) out="$here/$out" ;; esac
mkdir -p "$(dirname "$out")"

cd "$root"
cargo build --release -p controller --bin controller --example memory
exec target/release/examples/memory "${args[@]}" --out "$out"
