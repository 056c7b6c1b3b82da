#!/usr/bin/env bash
# The path tracer's own rays, Sylva against Embree, side by side on the two
# cores (one thread each, swapped every round), and what the render would
# cost with Embree's traversal in place of Sylva's.
#
#   tools/embree/pt_pinned.sh [rounds]        (default 4; run from anywhere)
#
# The render bench (benches/render.rs) renders its forest once on one thread
# with every ray recorded (`--features ray-log`, SYLVA_RENDER_DUMP) and
# writes the scene and the rays (closest-hit and shadow, in the order
# traced). Then, each round, the plain bench binary replays those rays
# (SYLVA_RENDER_REPLAY, 5 rounds) and renders the same film on one core,
# while Embree (forest_bench.c `pt` mode) traces the same rays again and
# again on the other. Both check their hits against the dump's.
#
# The estimate "with Embree's traversal" (render - Sylva's replay + Embree's)
# takes the replay's one-ray-at-a-time figures; since the film traces a
# pixel's camera rays in packets, the render spends less on them than the
# replay does, so the estimate now flatters Embree (the replay also prints
# the camera rays in packets, for the difference).
#
# SYLVA_RENDER_SYNTHETIC=1 (the issue's 6.0k / 11.7k / 17.8k-triangle trees),
# SYLVA_RENDER_DIV (default 2: 320x180), SYLVA_RENDER_INSTANCES,
# SYLVA_RENDER_SPP, SYLVA_RENDER_SEED and SYLVA_BENCH_EYE pass through to the
# bench. Rates are wall time on a pinned core, the render CPU-seconds; the
# Embree runs that overlap Sylva's scene build count too. Run by hand; nothing
# in CI uses it.
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-4}
export SYLVA_RENDER_DIV=${SYLVA_RENDER_DIV:-2}
# The dump is kept between runs, keyed by everything that changes its rays.
trees=grammar
[ "${SYLVA_RENDER_SYNTHETIC:-0}" != 0 ] && trees=synthetic
tag=_${trees}_${SYLVA_RENDER_INSTANCES:-100000}_div${SYLVA_RENDER_DIV}_spp${SYLVA_RENDER_SPP:-16}_seed${SYLVA_RENDER_SEED:-1}${SYLVA_BENCH_EYE:+_eye$SYLVA_BENCH_EYE}
dir=${DUMP_ROOT:-/tmp}/sylva_pt$tag
target=${CARGO_TARGET_DIR:-target}
[ -f /usr/include/embree3/rtcore.h ] || apt-get install -y libembree-dev
gcc -O3 -march=native -Wall -Wextra -o "$target/forest_bench" tools/embree/forest_bench.c -lembree3 -lpthread -lm
bench_binary() {
    cargo bench --bench render --no-run "$@" 2>&1 | tee /dev/stderr |
        sed -n 's/.*Executable benches\/render.rs (\(.*\))/\1/p' | tail -1
}
if [ ! -f "$dir/pt.txt" ]; then
    logged=$(bench_binary --features ray-log)
    SYLVA_RENDER_DUMP=$dir "$logged" --bench
fi
plain=$(bench_binary)
cp "$plain" "$target/render_replay"
out=$(mktemp)
spid=
trap 'if [ -n "$spid" ]; then kill "$spid" 2>/dev/null || true; fi; rm -f "$out" "$out".*' EXIT
for i in $(seq "$rounds"); do
    if [ $((i % 2)) -eq 0 ]; then ce=0; cs=1; else ce=1; cs=0; fi
    SYLVA_RENDER_REPLAY=$dir RAYON_NUM_THREADS=1 taskset -c $cs "$target/render_replay" --bench \
        > "$out.s" 2>&1 &
    spid=$!
    while kill -0 $spid 2>/dev/null; do
        FOREST_BENCH_THREADS=1 taskset -c $ce "$target/forest_bench" "$dir" pt >> "$out.e" 2>&1
    done
    wait $spid
    spid=
    cat "$out.s" >> "$out.all"
done
python3 - "$out.all" "$out.e" "$dir/pt.txt" <<'P'
import re, statistics as st, sys
sylva, embree, info = open(sys.argv[1]).read(), open(sys.argv[2]).read(), open(sys.argv[3]).read()
samples = float(re.search(r"samples (\d+)", info).group(1))
n = {k: float(re.search(k + r" (\d+)", info).group(1)) for k in ("closest", "shadow")}
med = lambda xs: st.median(float(x) for x in xs)
s_c = med(re.findall(r"closest ([\d.]+) Mrays/s", sylva))
s_s = med(re.findall(r"shadow ([\d.]+) Mrays/s", sylva))
e_c = med(re.findall(r"pt closest run \d+: ([\d.]+)", embree))
e_s = med(re.findall(r"pt shadow run \d+: ([\d.]+)", embree))
render = med(re.findall(r"([\d.]+) CPU-s per M samples", sylva))
agree = sorted(set(re.findall(r"pt (\w+) run \d+: .*agree with Sylva ([\d.]+)%", embree)))
per_m = lambda rate, kind: n[kind] / samples / rate  # s per M samples
s_t = per_m(s_c, "closest") + per_m(s_s, "shadow")
e_t = per_m(e_c, "closest") + per_m(e_s, "shadow")
print(f"rays per sample: {n['closest'] / samples:.2f} closest-hit, {n['shadow'] / samples:.2f} shadow")
print(f"closest-hit: Sylva {s_c:.3f} Mrays/s, Embree {e_c:.3f}: {s_c / e_c:.3f}x")
print(f"shadow:      Sylva {s_s:.3f} Mrays/s, Embree {e_s:.3f}: {s_s / e_s:.3f}x")
print(f"traversal per M samples: Sylva {s_t:.3f} s, Embree {e_t:.3f} s: {e_t / s_t:.3f}x")
print(f"render, one thread: {render:.3f} CPU-s per M samples; traversal {s_t / render:.0%} of it")
print(f"with Embree's traversal: {render - s_t + e_t:.3f} s per M samples; "
      f"2 cores: Sylva {2 / render:.3f} M samples/s, with Embree {2 / (render - s_t + e_t):.3f}, "
      f"Embree with free shading {2 / e_t:.3f}")
print("hit agreement (Embree against the dump):", ", ".join(f"{k} {v}%" for k, v in agree))
P
