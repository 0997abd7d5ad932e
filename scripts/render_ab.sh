#!/bin/bash
# Rendering throughput side by side: an old rayvis against this tree's, alternating
# runs, ROUNDS rounds, 2 threads. Each round runs, for each binary:
#   bunny64      rayvis render scenes/bunny_soft.toml --spp 64            (320×240)
#   bunny64_big  the same at --width 1280 --height 960
#   bunny4       the same at --spp 4
#   torus4       rayvis render scenes/torus_1m.toml --light-radius 0.5 --spp 4
#   bench_*      rayvis bench scenes/bunny.toml scenes/torus_1m.toml (its render
#                section: soft light, 4 spp, Embree shadows)
# and prints camera samples per second (the render's own `seconds`), then the median
# of each measure per binary and the ratio new/old. Binaries that know
# --hide-lights get it, so that both draw the same image (older ones never show the
# light); the two bunny64 images are then compared (examples/image_difference).
#
#   scripts/render_ab.sh                      # old = OLD_REV (default b0be1c0, where
#                                             # the render branch left main), built in a
#                                             # scratch worktree; new = this tree
#   ROUNDS=7 OLD_REV=main scripts/render_ab.sh
#   scripts/render_ab.sh OLD/rayvis NEW/rayvis # prebuilt binaries
#
# Run it on a quiet machine: the ratios are what it is for.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-5}
OLD_REV=${OLD_REV:-b0be1c0}
WORK=${WORK:-/tmp/rayvis-render-ab}
mkdir -p "$WORK"

if [ $# -eq 2 ]; then
  old=$1 new=$2
else
  # The old tree in a scratch worktree with its own target directory.
  if [ ! -d "$WORK/old" ]; then
    git worktree add --detach "$WORK/old" "$OLD_REV" >/dev/null
  fi
  (cd "$WORK/old" && CARGO_TARGET_DIR="$WORK/old-target" cargo build --release --locked --quiet)
  old="$WORK/old-target/release/rayvis"
  target=${CARGO_TARGET_DIR:-target}
  cargo build --release --locked --quiet --bin rayvis --example image_difference
  new="$target/release/rayvis"
fi

flags() { if "$1" render --help | grep -q -- --hide-lights; then echo --hide-lights; fi; }
rate() { python3 -c 'import json,sys; d=json.loads(sys.stdin.read().strip().splitlines()[-1]); print(d["camera_rays"]/d["seconds"])'; }
bench_rates() {
  python3 -c '
import json, sys
d = json.loads(sys.stdin.read().strip().splitlines()[-1])
for s in d["scenes"]:
    name = s["scene"].split("/")[-1].split(".")[0]
    for r in s["threaded"]["render"]:
        if r["visibility"] == "embree":
            print("bench_" + name, r["camera_samples_per_s"])'
}

log="$WORK/runs.txt"
: > "$log"
for round in $(seq "$ROUNDS"); do
  for which in old new; do
    bin=${!which}
    hide=$(flags "$bin")
    run() { # name, args...
      local name=$1; shift
      local value
      value=$("$bin" render "$@" --threads 2 --json --force $hide 2>/dev/null | rate)
      echo "$round $which $name $value" | tee -a "$log"
    }
    run bunny64 scenes/bunny_soft.toml -o "$WORK/$which.exr" --spp 64
    run bunny64_big scenes/bunny_soft.toml -o "$WORK/${which}_big.exr" --spp 64 --width 1280 --height 960
    run bunny4 scenes/bunny_soft.toml -o "$WORK/${which}_4.exr" --spp 4
    run torus4 scenes/torus_1m.toml -o "$WORK/${which}_torus.exr" --light-radius 0.5 --spp 4
    "$bin" bench scenes/bunny.toml scenes/torus_1m.toml --threads 2 --json 2>/dev/null | bench_rates |
      while read -r name value; do echo "$round $which $name $value" | tee -a "$log"; done
  done
done

echo
echo "median camera samples/s (M) over $ROUNDS rounds; load average now: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$log" <<'EOF'
import statistics, sys
runs = {}
for line in open(sys.argv[1]):
    _, which, name, value = line.split()
    runs.setdefault(name, {}).setdefault(which, []).append(float(value))
print(f"{'measure':<14}{'old':>10}{'new':>10}{'new/old':>10}")
for name, by in runs.items():
    old, new = statistics.median(by["old"]), statistics.median(by["new"])
    print(f"{name:<14}{old / 1e6:>10.2f}{new / 1e6:>10.2f}{new / old:>9.2f}x")
EOF
diff_tool="${CARGO_TARGET_DIR:-target}/release/examples/image_difference"
if [ -x "$diff_tool" ]; then
  echo
  "$diff_tool" "$WORK/old.exr" "$WORK/new.exr"
fi
