#!/usr/bin/env bash
# Embree 3 baseline on the exact Sylva bench forest and rays, in one run.
# Run by hand from the repository root (nothing in CI uses it):
#
#   tools/embree/run.sh [instance counts...]      (default: 100000 1000000)
#
# Needs root for apt-get when libembree-dev is missing. Dumps go to
# $DUMP_ROOT/sylva_forest_N (default /tmp); CARGO_TARGET_DIR is honoured.
set -euo pipefail
cd "$(dirname "$0")/../.."
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(100000 1000000)
dump_root=${DUMP_ROOT:-/tmp}
target=${CARGO_TARGET_DIR:-target}

if [ ! -f /usr/include/embree3/rtcore.h ]; then
    apt-get install -y libembree-dev
fi
bench="$target/forest_bench"
mkdir -p "$target"
gcc -O3 -march=native -Wall -Wextra -o "$bench" tools/embree/forest_bench.c -lembree3 -lpthread -lm
cargo build --release --example forest_dump

for n in "${counts[@]}"; do
    dir="$dump_root/sylva_forest_$n"
    echo "== $n instances =="
    uptime
    "$target/release/examples/forest_dump" "$n" "$dir"
    # Scene flags (robust off/on) x top-level build quality (high/medium);
    # each in its own process so VmHWM is that configuration's peak.
    for robust in 0 1; do
        for top in high medium; do
            "$bench" "$dir" "$robust" "$top"
        done
    done
done
