#!/bin/bash
# Side by side: `rayvis sample` of the bunny on 2 threads for each binary given, to a
# disk directory and to tmpfs, alternating, ROUNDS times. Prints per run: round,
# binary, directory, samples_per_s, raw_embree_rays_per_s (same run), their ratio.
#
#   N=50000000 ROUNDS=4 DISK_DIR=target/sample_ab scripts/sample_ab.sh OLD/rayvis NEW/rayvis
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-50000000}
ROUNDS=${ROUNDS:-2}
DISK_DIR=${DISK_DIR:-target/sample_ab}
TMPFS_DIR=${TMPFS_DIR:-/dev/shm}
[ $# -ge 1 ] || { echo "usage: $0 RAYVIS_BINARY..." >&2; exit 2; }
field() { grep -o "\"$1\":[0-9.e+-]*" | head -1 | cut -d: -f2; }
for round in $(seq "$ROUNDS"); do
  for bin in "$@"; do
    for dir in "$DISK_DIR" "$TMPFS_DIR"; do
      mkdir -p "$dir"
      out="$dir/sample_ab.npz"
      rm -f "$out"
      json=$("$bin" sample scenes/bunny.toml -n "$N" -o "$out" --threads 2 --json 2>/dev/null | tail -1)
      rm -f "$out"
      echo "$round $bin $dir $(echo "$json" | field samples_per_s) $(echo "$json" | field raw_embree_rays_per_s) $(echo "$json" | field ratio_to_raw_embree)"
    done
  done
done
