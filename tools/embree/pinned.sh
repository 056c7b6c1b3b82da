#!/usr/bin/env bash
# Sylva against Embree with both running at once, one thread each, pinned to
# the two cores (swapped every round). On this shared VM the host's load
# moves sequential runs by 10-20%; running side by side, both see the same
# load, so their ratio is steadier (A/A spread about +-5% over 6 rounds).
# Run by hand from the repository root (nothing in CI uses it):
#
#   tools/embree/pinned.sh [instances] [rounds]      (default: 100000 4)
#
# SYLVA_BENCH_EYE=fx,fz moves the eye off the centre of the square (for
# both, through the dump; see sylva::bench::forest::bench_eye).
#
# Embree (tools/embree/forest_bench.c, FOREST_BENCH_THREADS=1) traces the
# dump of examples/forest_dump; meanwhile examples/traversal_probe (same
# forest and rays, RAYON_NUM_THREADS=1) runs again and again on the other
# core. Prints the median single-thread Mrays/s of each and their ratio.
set -euo pipefail
cd "$(dirname "$0")/../.."
n=${1:-100000}
rounds=${2:-4}
dir=${DUMP_ROOT:-/tmp}/sylva_forest_$n${SYLVA_BENCH_EYE:+_eye$SYLVA_BENCH_EYE}
target=${CARGO_TARGET_DIR:-target}
[ -f /usr/include/embree3/rtcore.h ] || apt-get install -y libembree-dev
gcc -O3 -march=native -Wall -Wextra -o "$target/forest_bench" tools/embree/forest_bench.c -lembree3 -lpthread -lm
cargo build --release --example forest_dump --example traversal_probe
[ -f "$dir/rays_random.bin" ] || "$target/release/examples/forest_dump" "$n" "$dir"
out=$(mktemp)
for i in $(seq "$rounds"); do
    if [ $((i % 2)) -eq 0 ]; then ce=0; cs=1; else ce=1; cs=0; fi
    FOREST_BENCH_THREADS=1 taskset -c $ce "$target/forest_bench" "$dir" 0 high > "$out.e" 2>&1 &
    epid=$!
    while kill -0 $epid 2>/dev/null; do
        RAYON_NUM_THREADS=1 taskset -c $cs "$target/release/examples/traversal_probe" "$n" avx2 2>&1 |
            grep -E "avx2 +(random|coherent)" | awk '{print "sylva", $2, $3}' >> "$out"
    done
    wait $epid
    grep -E "^embree +(random|coherent)" "$out.e" | awk '{print "embree", $2, $3}' >> "$out"
done
python3 - "$out" <<'P'
import statistics as st, sys
d = {}
for line in open(sys.argv[1]):
    who, order, v = line.split()
    d.setdefault((who, order), []).append(float(v))
for o in ["random:", "coherent:"]:
    s, e = st.median(d[("sylva", o)]), st.median(d[("embree", o)])
    print(f"{o:10} Sylva {s:.3f} Mrays/s (median of {len(d[('sylva', o)])}), "
          f"Embree {e:.3f} (median of {len(d[('embree', o)])} medians of 5), Sylva/Embree {s / e:.3f}")
P
rm -f "$out" "$out.e"
