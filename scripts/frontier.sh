#!/usr/bin/env bash
# The accuracy–time frontier: train every preset on every scene, then place every
# model on one frontier with `rayvis frontier` (CSV, JSON, plots, index.html).
#
# Usage: scripts/frontier.sh [OUT_DIR]            (default frontier-out)
# Environment (all optional):
#   SCENES="sphere cube bunny torus lattice"   scene names under scenes/
#   PRESETS="..."       presets to train (default: every preset `rayvis train --help`
#                       lists; "default" when this rayvis has no --preset)
#   THREADS=2           threads for training and for the timed queries
#   SEEDS=1             training seeds per scene and preset (0 … SEEDS−1); with
#                       more than one, run folders are <scene>-<preset>-s<seed> and
#                       `rayvis frontier --seeds SEEDS` reports each point's mean
#                       and range over them
#   TRAIN_ARGS="..."    extra `rayvis train` arguments (e.g. "--epochs 2
#                       --train-samples 2000000" for a quick pass)
#   FRONTIER_ARGS="..." extra `rayvis frontier` arguments (e.g. "--quick")
# Each trained model is calibrated for the exact mode (`rayvis calibrate`) before the
# frontier prices it. Runs already trained (OUT_DIR/runs/<scene>-<preset>[-s<seed>]/best.safetensors) are kept;
# delete a run folder to retrain it. Builds the release binary first.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-frontier-out}"
scenes="${SCENES:-sphere cube bunny torus lattice}"
threads="${THREADS:-2}"
seeds="${SEEDS:-1}"
case "$seeds" in ''|*[!0-9]*|0) echo "frontier.sh: SEEDS must be a positive integer (got '$seeds')" >&2; exit 2;; esac
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/rayvis"

# Presets: the names in `rayvis train --help`'s --preset list, when it has one.
if "$bin" train --help | grep -q -- '--preset'; then
  listed="$("$bin" train --help | awk '/--preset/ {on = 1; next} on && /^ +--/ {on = 0}
    on && /^ +- [A-Za-z0-9_-]+/ {sub(/:.*/, "", $2); print $2}' | tr '\n' ' ')"
  presets="${PRESETS:-$listed}"
  [ -n "$presets" ] || { echo "frontier.sh: could not read the presets from rayvis train --help; set PRESETS" >&2; exit 2; }
  preset_flag=1
else
  presets="${PRESETS:-default}"
  preset_flag=0
  echo "frontier.sh: this rayvis has no --preset; training its defaults only" >&2
fi

mkdir -p "$out/runs"
scene_args=()
model_args=()
for scene in $scenes; do
  scene_args+=(--scene "scenes/$scene.toml")
  for preset in $presets; do
   for seed in $(seq 0 $((seeds - 1))); do
    run="$out/runs/$scene-$preset"
    [ "$seeds" -gt 1 ] && run="$run-s$seed"
    if [ ! -f "$run/best.safetensors" ]; then
      flag=()
      [ "$preset_flag" = 1 ] && flag=(--preset "$preset")
      echo "== training $preset on $scene (seed $seed) → $run" >&2
      # shellcheck disable=SC2086
      "$bin" train "scenes/$scene.toml" -o "$run" "${flag[@]}" --seed "$seed" --threads "$threads" ${TRAIN_ARGS:-}
    fi
    # The exact mode's thresholds, stored in the model once (a model calibrated
    # on this scene is left as it is).
    if "$bin" --help | grep -q calibrate && ! grep -aq '"exact_calibration"' "$run/best.safetensors"; then
      echo "== calibrating $run on $scene" >&2
      "$bin" calibrate "$run/best.safetensors" --scene "scenes/$scene.toml" --threads "$threads"
    fi
    model_args+=(--model "$run")
   done
  done
done
seed_args=()
[ "$seeds" -gt 1 ] && seed_args=(--seeds "$seeds")

# shellcheck disable=SC2086
"$bin" frontier "${scene_args[@]}" "${model_args[@]}" "${seed_args[@]}" -o "$out/frontier" --threads "$threads" ${FRONTIER_ARGS:-}
echo "frontier: $out/frontier/index.html, frontier.csv, frontier.json"
