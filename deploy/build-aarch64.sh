#!/usr/bin/env bash
# deploy/build-aarch64.sh: the release binaries for the robot's aarch64 Linux computer, cross
# built on an x86-64 Debian machine (docs/cross-build.md).
#
#   deploy/build-aarch64.sh [--out DIR]
#
# Builds `controller` and `sim-bridge` for aarch64-unknown-linux-gnu in release, the bridge
# without its PNG plots (`--no-default-features`: no fontconfig or freetype for the target, and
# none needed on the robot; a run there writes summary.json, log.csv and plans.csv). The linker
# and the qemu runner come from .cargo/config.toml. The binaries are left in
# target/aarch64-unknown-linux-gnu/release/ (under $CARGO_TARGET_DIR when set); with --out DIR
# stripped copies (no debug information: what goes onto the robot) are written to DIR as well.
#
# Needs the Rust standard library for the target (`rustup target add aarch64-unknown-linux-gnu`,
# unless the toolchain already has it) and the Debian packages gcc-aarch64-linux-gnu and
# libc6-dev-arm64-cross; the script says which is missing. Relative paths are taken from the
# directory the script is started in. Exit code 1 when the build fails, 2 when something it needs
# is missing or an option is wrong.
set -euo pipefail

target=aarch64-unknown-linux-gnu
here="$(pwd)"
root="$(cd "$(dirname "$0")/.." && pwd)"
out=""
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="${2:?--out needs a directory}"; shift 2 ;;
        -h | --help) sed -n '2,/^set -euo/p' "$0" | sed -e '/^set -euo/d' -e 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "build-aarch64.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
case "$out" in "" | /*) ;; *) out="$here/$out" ;; esac

missing=()
if ! rustc --print sysroot >/dev/null 2>&1; then
    missing+=("a Rust toolchain (rustup)")
elif [ ! -d "$(rustc --print sysroot)/lib/rustlib/$target/lib" ]; then
    missing+=("the Rust standard library for $target (rustup target add $target)")
fi
command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 ||
    missing+=("the cross linker aarch64-linux-gnu-gcc (Debian: apt-get install gcc-aarch64-linux-gnu)")
[ -e /usr/aarch64-linux-gnu/lib/libc.so.6 ] ||
    missing+=("the aarch64 C library (Debian: apt-get install libc6-dev-arm64-cross)")
if [ -n "$out" ] && ! command -v aarch64-linux-gnu-strip >/dev/null 2>&1; then
    missing+=("aarch64-linux-gnu-strip for --out (Debian: apt-get install binutils-aarch64-linux-gnu)")
fi
if [ "${#missing[@]}" -gt 0 ]; then
    printf 'build-aarch64.sh: missing %s\n' "${missing[@]}" >&2
    exit 2
fi

cd "$root"
cargo build --release --target "$target" -p controller -p sim-bridge --no-default-features \
    --bin controller --bin sim-bridge || exit 1
target_dir="${CARGO_TARGET_DIR:-$root/target}"
case "$target_dir" in /*) ;; *) target_dir="$here/$target_dir" ;; esac
bin="$target_dir/$target/release"
if [ -n "$out" ]; then
    mkdir -p "$out"
    for b in controller sim-bridge; do
        aarch64-linux-gnu-strip -o "$out/$b" "$bin/$b"
    done
    bin="$out"
fi
for b in controller sim-bridge; do
    printf '%s (%s bytes)\n' "$bin/$b" "$(stat -c %s "$bin/$b")"
done
