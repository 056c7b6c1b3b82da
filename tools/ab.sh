#!/usr/bin/env bash
# A/B timing of two builds on a shared 2-core machine, by hand (CI never runs it).
#
#   tools/ab.sh probe  OLD NEW [rounds] [instances]   # examples/traversal_probe binaries,
#                                                     # each BIN or BIN:CONFIG (default avx2;
#                                                     # e.g. fast, balanced, high)
#   tools/ab.sh render OLD NEW [rounds]               # benches/render binaries (--bench)
#
# Each core runs the two binaries one after the other, one thread each, core 0
# as OLD, NEW and core 1 as NEW, OLD, `rounds` times. A ratio compares two
# runs on the same core a second apart, so neither the host's slow drift nor
# a noisy neighbour on one core (which can make side-by-side pairs swing by
# +-30%) lands on one side only. An A/A run of one
# binary gave medians of 1.009 / 1.000 (random / coherent), most pairs
# within 4%. Prints the median NEW/OLD speed ratio and every pair's.
#
# probe: Mrays/s of the `avx2` configuration, random and coherent order
# (SYLVA_PROBE_RAYS=k traces the first k rays only). render: CPU-seconds
# per million samples (SYLVA_RENDER_DIV, default 2 in this script, and the other
# SYLVA_RENDER_* variables pass through).
set -euo pipefail
mode=$1
old=$2
new=$3
rounds=${4:-6}
n=${5:-100000}
out=$(mktemp -d)
one() { # core binary[:config] -> prints "order value" lines
    if [ "$mode" = probe ]; then
        local bin=${2%%:*} cfg=avx2
        [ "$bin" = "$2" ] || cfg=${2#*:}
        RAYON_NUM_THREADS=1 taskset -c "$1" "$bin" "$n" "$cfg" 2>&1 |
            grep -E "^ *$cfg +(random|coherent)" | awk '{sub(":", "", $2); print $2, $3}'
    else
        SYLVA_RENDER_DIV=${SYLVA_RENDER_DIV:-2} RAYON_NUM_THREADS=1 taskset -c "$1" "$2" --bench 2>&1 |
            grep -oE "[0-9.]+ CPU-s per M" | head -1 | awk '{print "render", 1 / $1}'
    fi
}
lane() { # core first second swapped
    for _ in $(seq "$rounds"); do
        one "$1" "$2" > "$out/a$1"
        one "$1" "$3" > "$out/b$1"
        if [ "$4" = 0 ]; then paste "$out/a$1" "$out/b$1"; else paste "$out/b$1" "$out/a$1"; fi |
            awk '{print $1, $2, $4}' >> "$out/pairs"
    done
}
lane 0 "$old" "$new" 0 &
lane 1 "$new" "$old" 1
wait
python3 - "$out/pairs" <<'P'
import statistics as st, sys
d = {}
for line in open(sys.argv[1]):
    order, a, b = line.split()
    d.setdefault(order, []).append((float(a), float(b)))
for order, v in d.items():
    r = sorted(b / a for a, b in v)
    print(f"{order:9} OLD {st.median(a for a, _ in v):.3f} NEW {st.median(b for _, b in v):.3f} "
          f"NEW/OLD median {st.median(r):.3f} over {len(r)} pairs: {[round(x, 3) for x in r]}")
P
rm -rf "$out"
