#!/bin/sh
# Embree 4.4 (instance API, the library inside the embreex wheel) and Sylva
# on the same rays of ../shared/peers/, in one run, alternating, 2 threads.
#
#   VENV=/path/to/venv PEERS_OUT=/path tools/embree/peers44.sh SYLVA_BINARY [N...]
#
# Needs, in $PEERS_OUT (see ../shared/peers/README.md): scene/ from
# scene_gen.py, rays/ from dump_rays.py, sylva/forest_N_b.toml from
# to_sylva.py --binary, bin/embree_inst_bench from build_embree_bench.sh.
# Writes the rays rotated to Sylva's +Y up beside them (*_yup.f32). Prints
# one line per instance count and ray order: Mrays/s of each tracer, the
# median over ROUNDS (default 3) alternating rounds of Embree, Sylva
# tracing the rays as given (`--order given`, one after another as
# Embree's loop does), Sylva sorting them first (`--order sorted`, its
# default) and, with REBRAID=K above 1, Sylva re-braided (as given); each
# round the median of 3 traces in one process (Embree's own repetitions;
# `sylva trace --lod off --repeat 3`), and its bytes per instance (Embree:
# resident-set growth of the top-level build over N; Sylva: instance
# records and TLAS).
set -e
SYLVA=${1:?usage: peers44.sh SYLVA_BINARY [N...]}
shift
OUT=${PEERS_OUT:?set PEERS_OUT}
PY=${VENV:?set VENV}/bin/python
REBRAID=${REBRAID:-1}
GAIN=${GAIN:-100}
NS=${*:-1000 10000 100000 1000000}
for f in "$OUT"/rays/rays_*_random.f32 "$OUT"/rays/rays_*_coherent.f32; do
    y="${f%.f32}_yup.f32"
    [ -f "$y" ] || "$PY" -c "
import numpy as np, sys
a = np.fromfile(sys.argv[1], dtype='<f4').reshape(-1, 6)
b = a.copy()
for o in (0, 3):
    b[:, o + 1], b[:, o + 2] = a[:, o + 2], -a[:, o + 1]
b.tofile(sys.argv[2])" "$f" "$y"
done
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
sylva() { # N ORDER REBRAID TRACE-ORDER: "Mrays/s bytes-per-instance", median of 3 traces in one process
    "$SYLVA" trace "$OUT/sylva/forest_$1_b.toml" --lod off --threads 2 --repeat 3 \
        --rays "$OUT/rays/rays_$1_$2_yup.f32" --rebraid "$3" --rebraid-gain "$GAIN" --order "$4" |
        awk '/Mrays\/s/ { for (i = 1; i < NF; i++) if ($(i + 1) == "Mrays/s") m = $i }
             /bytes per instance/ { for (i = 2; i <= NF; i++) if ($i == "bytes") b = $(i - 1) }
             END { print m, b }'
}
embree() { # N ORDER: "Mrays/s bytes-per-instance", median of 3 traces in one process
    "$OUT/bin/embree_inst_bench" "$OUT/scene" "$1" "$OUT/rays/rays_$1_$2.f32" 2 3 inst |
        sed -n 's/.*"bytes_per_instance": *\([0-9.]*\).*"Mrays_s": *\([0-9.]*\).*/\2 \1/p'
}
ROUNDS=${ROUNDS:-3}
for n in $NS; do
    for order in random coherent; do
        es="" s1s="" s2s="" srs="" rb=-
        for k in $(seq "$ROUNDS"); do
            set -- $(embree "$n" "$order"); es="$es $1"; eb=$2
            set -- $(sylva "$n" "$order" 1 given); s1s="$s1s $1"; sb=$2
            set -- $(sylva "$n" "$order" 1 sorted); s2s="$s2s $1"
            if [ "$REBRAID" -gt 1 ]; then
                set -- $(sylva "$n" "$order" "$REBRAID" given); srs="$srs $1"; rb=$2
            fi
        done
        e=$(echo $es | tr ' ' '\n' | median)
        s1=$(echo $s1s | tr ' ' '\n' | median)
        s2=$(echo $s2s | tr ' ' '\n' | median)
        line=$(awk -v n="$n" -v o="$order" -v e="$e" -v a="$s1" -v c="$s2" -v eb="$eb" -v sb="$sb" 'BEGIN {
            printf "%8d %-9s embree4.4 %6.3f (%s B)  sylva as given %6.3f (%.2fx, %s B)  sorted %6.3f (%.2fx)",
                n, o, e, eb, a, a / e, sb, c, c / e }')
        if [ "$REBRAID" -gt 1 ]; then
            sr=$(echo $srs | tr ' ' '\n' | median)
            line="$line$(awk -v e="$e" -v b="$sr" -v k="$REBRAID" -v rb="$rb" 'BEGIN {
                printf "  --rebraid %d %6.3f (%.2fx, %s B)", k, b, b / e, rb }')"
        fi
        echo "$line"
    done
done
