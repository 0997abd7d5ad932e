#!/usr/bin/env bash
# Regenerate the README's small renders: the four thesis scenes, hard shadows (point
# light) and soft shadows (sphere light of radius 0.5, equal power), 64 spp,
# 240×180, Embree, exposure +1 stop.  Usage: scripts/render_docs.sh [OUT_DIR]
# (default docs/renders). Builds the release binary first.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/renders}"
mkdir -p "$out"
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/rayvis"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
for scene in sphere cube bunny torus; do
  for kind in hard soft; do
    radius=0; [ "$kind" = soft ] && radius=0.5
    "$bin" render "scenes/$scene.toml" -o "$tmp/${scene}_$kind.exr" --spp 64 \
      --visibility embree --light-radius "$radius" --width 240 --height 180 \
      --exposure 1 --seed 1 --force
    mv "$tmp/${scene}_$kind.png" "$out/${scene}_$kind.png"
  done
done
echo "wrote $out/{sphere,cube,bunny,torus}_{hard,soft}.png"
