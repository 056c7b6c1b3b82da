#!/bin/sh
# Sylva and Embree 4.4 on the same rays of ../shared/peers/, counted
# instead of timed: instructions, branch mispredictions and cache misses
# per ray, from valgrind's cachegrind (a 32 KiB L1 and a 512 KiB last
# level, this EPYC core's L1 and L2). The counts do not depend on the
# machine's load, which moves timed ratios by up to 0.25 here.
#
#   VENV=/path/to/venv PEERS_OUT=/path tools/embree/per_ray.sh SYLVA_BINARY [N...]
#
# Needs what peers44.sh needs (it writes the +Y-up ray files this reads),
# and valgrind. Each figure is a 50,000-ray slice of the 10^6 rays (rays
# 600,000 on, which in the coherent order is mid-image) traced on one
# thread, minus the same run with only its first ray, so that loading and
# the builds cancel. Sylva and Embree run side by side, one per core.
# On an AVX-512 machine give it a binary built for AVX2 machines (valgrind
# stops at AVX-512 instructions): RUSTFLAGS="-C target-cpu=x86-64-v3"
# cargo build --release --target-dir target/v3.
set -e
SYLVA=${1:?usage: per_ray.sh SYLVA_BINARY [N...]}
shift
OUT=${PEERS_OUT:?set PEERS_OUT}
NS=${*:-1000 10000 100000 1000000}
SKIP=600000
RAYS=50000
command -v valgrind > /dev/null || apt-get install -y valgrind
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
slice() { # FILE OUT: the slice and its first ray
    tail -c +$((24 * SKIP + 1)) "$1" | head -c $((24 * RAYS)) > "$2"
    head -c 24 "$2" > "$2.one"
}
grind() { # OUT_TXT COMMAND...: cachegrind's summary of one run
    out=$1
    shift
    valgrind --tool=cachegrind --cache-sim=yes --branch-sim=yes --D1=32768,8,64 \
        --LL=524288,8,64 --cachegrind-out-file=/dev/null "$@" > "$out" 2>&1
}
field() { # TXT PATTERN: the summary's total for one event
    grep -E "$2" "$1" | head -1 | sed 's/.*: *\([0-9,]*\).*/\1/' | tr -d ,
}
per_ray() { # TXT_SLICE TXT_ONE: instructions, mispredicts, L1 and L2 misses per ray
    for k in "I +refs" "Mispredicts" "D1 +misses" "LL misses"; do
        echo "$(field "$1" "$k") $(field "$2" "$k")"
    done | awk -v n=$((RAYS - 1)) '{ v[NR] = ($1 - $2) / n }
        END { printf "%7.0f %6.1f %6.1f %6.1f", v[1], v[2], v[3], v[4] }'
}
echo "instances order     | Sylva: instr mispred L1miss L2miss | Embree 4.4: instr mispred L1miss L2miss"
for n in $NS; do
    for order in random coherent; do
        slice "$OUT/rays/rays_${n}_${order}_yup.f32" "$tmp/s.f32"
        slice "$OUT/rays/rays_${n}_${order}.f32" "$tmp/e.f32"
        for part in "" .one; do
            grind "$tmp/s$part.txt" "$SYLVA" trace "$OUT/sylva/forest_${n}_b.toml" --lod off \
                --threads 1 --order given --rays "$tmp/s.f32$part" &
            grind "$tmp/e$part.txt" "$OUT/bin/embree_inst_bench" "$OUT/scene" "$n" \
                "$tmp/e.f32$part" 1 1 inst
            wait
        done
        printf "%9d %-9s | %s | %s\n" "$n" "$order" \
            "$(per_ray "$tmp/s.txt" "$tmp/s.one.txt")" "$(per_ray "$tmp/e.txt" "$tmp/e.one.txt")"
    done
done
