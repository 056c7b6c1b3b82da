#!/bin/sh
# Embree 4.4 and Sylva on the same rays of ../shared/peers/ at the same
# time, one thread each, pinned to the two cores and swapped every round.
# Sequential runs on this shared machine drift with the host's load (the
# same binary's Mrays/s moves by up to 25% between runs); side by side,
# both see the same load, so their ratio is steadier.
#
#   VENV=/path/to/venv PEERS_OUT=/path tools/embree/peers44_pinned.sh SYLVA_BINARY [N...]
#
# Needs what peers44.sh needs (and has it write the +Y-up ray files).
# Each round Embree traces the rays 3 times in one process on one core
# (its median) while `sylva trace --threads 1 --repeat 3` runs on the
# other, again and again until Embree is done. Prints, per instance count
# and ray order, the median over ROUNDS (default 4) of each tracer's
# single-thread Mrays/s and their ratio. Sylva traces the rays as given,
# one after another as Embree does; ORDER=sorted times its default order.
set -e
SYLVA=${1:?usage: peers44_pinned.sh SYLVA_BINARY [N...]}
shift
OUT=${PEERS_OUT:?set PEERS_OUT}
NS=${*:-1000 10000 100000 1000000}
ROUNDS=${ROUNDS:-4}
median() { sort -g | awk '{ a[NR] = $1 } END { print a[int((NR + 1) / 2)] }'; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for n in $NS; do
    for order in random coherent; do
        : > "$tmp/s"
        : > "$tmp/e"
        for k in $(seq "$ROUNDS"); do
            if [ $((k % 2)) -eq 0 ]; then ce=0 cs=1; else ce=1 cs=0; fi
            taskset -c $ce "$OUT/bin/embree_inst_bench" "$OUT/scene" "$n" \
                "$OUT/rays/rays_${n}_${order}.f32" 1 3 inst > "$tmp/e.json" &
            epid=$!
            while kill -0 $epid 2> /dev/null; do
                taskset -c $cs "$SYLVA" trace "$OUT/sylva/forest_${n}_b.toml" --lod off \
                    --threads 1 --repeat 3 --rays "$OUT/rays/rays_${n}_${order}_yup.f32" \
                    --order "${ORDER:-given}" |
                    awk '/^rays / { n = $2 + 0 } /^build .* trace / { for (i = 1; i < NF; i++)
                        if ($i == "trace") t = $(i + 1) } END { printf "%.4f\n", n / t / 1e6 }' >> "$tmp/s"
            done
            wait $epid
            sed -n 's/.*"Mrays_s": *\([0-9.]*\).*/\1/p' "$tmp/e.json" >> "$tmp/e"
        done
        e=$(median < "$tmp/e")
        s=$(median < "$tmp/s")
        awk -v n="$n" -v o="$order" -v e="$e" -v s="$s" -v ne="$(wc -l < "$tmp/e")" \
            -v ns="$(wc -l < "$tmp/s")" 'BEGIN {
            printf "%8d %-9s embree4.4 %6.3f (median of %d)  sylva %6.3f (median of %d)  sylva/embree %.2fx\n",
                n, o, e, ne, s, ns, s / e }'
    done
done
