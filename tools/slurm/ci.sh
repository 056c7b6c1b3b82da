#!/usr/bin/env bash
# A real Slurm run: starts munged, slurmctld and slurmd for one node on this
# machine (tools/slurm/slurm.conf), submits `sylva farm slurm
# ecosystems/conifer_forest.toml --tiles 4` at a small size, waits for the array
# and the merge, checks the merged EXR byte for byte against a single
# render, and stops the daemons. Run as root (CI is); installs slurm-wlm and
# munge with apt when they are missing. Usage: tools/slurm/ci.sh [SYLVA]
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$(pwd)
sylva=$(realpath "${1:-target/release/sylva}")
size=(--width 96 --height 54 --spp 2)

if ! command -v sbatch >/dev/null || ! command -v slurmctld >/dev/null ||
    ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    echo "== installing slurm-wlm and munge"
    apt-get update -q >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null
fi

state=$(mktemp -d /tmp/sylva-slurm.XXXXXX)
pids=()
stop() {
    # Only the daemons started here, by their process ids.
    for pid in "${pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    done
    rm -rf "$state"
}
trap stop EXIT

# --- munge: a key of its own, its socket in the scratch folder ---
mkdir -p "$state/munge"
dd if=/dev/urandom of="$state/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$state/munge/munge.key"
socket="$state/munge/munge.socket"
munged --force --key-file="$state/munge/munge.key" --socket="$socket" \
    --pid-file="$state/munge/munged.pid" --log-file="$state/munge/munged.log" \
    --seed-file="$state/munge/munged.seed"
pids+=("$(cat "$state/munge/munged.pid")")

# --- Slurm: the repository's slurm.conf with this machine's size ---
cpus=$(nproc)
memory=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
mkdir -p "$state/slurmctld" "$state/slurmd"
sed -e "s|@CPUS@|$cpus|" -e "s|@MEMORY@|$memory|" -e "s|@STATE@|$state|g" \
    tools/slurm/slurm.conf > "$state/slurm.conf"
echo "AuthInfo=socket=$socket" >> "$state/slurm.conf"
export SLURM_CONF="$state/slurm.conf"
slurmctld -i
slurmd -N localhost
for _ in $(seq 100); do
    [ -s "$state/slurmctld.pid" ] && [ -s "$state/slurmd.pid" ] && break
    sleep 0.1
done
pids+=("$(cat "$state/slurmctld.pid")" "$(cat "$state/slurmd.pid")")
for _ in $(seq 100); do
    sinfo -h -o %T 2>/dev/null | grep -q -E '^idle' && break
    sleep 0.2
done
sinfo

# --- the farm render against a single one ---
out="$state/farm"
"$sylva" farm slurm "$repo/ecosystems/conifer_forest.toml" --tiles 4 "${size[@]}" -o "$out" --wait
"$sylva" render "$repo/ecosystems/conifer_forest.toml" "${size[@]}" -q -o "$state/single.exr"
for log in "$out"/logs/*; do
    echo "-- $log"; cat "$log"
done
cmp "$out/image.exr" "$state/single.exr"
test -s "$out/image.png"
echo "slurm: 4 array tasks merged to the single render's bytes ($(stat -c %s "$out/image.exr") bytes)"
