#!/usr/bin/env bash
# The main job on the bundled scene (fixtures/lund-mini), from a fresh Debian 12 machine:
# global SfM on COLMAP 3.8's database (`glomesh sfm`), a summary of the model checked against the
# photos (`colmap-info`), a short joint training of splats, poses and track points on it
# (`glomesh train`, lavapipe when there is no GPU), and renders of the trained splats with depth
# and normals from the refined cameras (`glomesh render`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --locked --bin glomesh
glomesh="${CARGO_TARGET_DIR:-target}/debug/glomesh"
scene=fixtures/lund-mini
out="${GLOMESH_DEMO_OUT:-target/demo/lund-mini}"
steps="${GLOMESH_DEMO_STEPS:-150}"
"$glomesh" colmap-info "$scene/database.db"
"$glomesh" sfm --database "$scene/database.db" --images "$scene/images" --output "$out/sparse" --text
"$glomesh" colmap-info "$out/sparse/0" --images "$scene/images"
"$glomesh" train --model "$out/sparse/0" --images "$scene/images" --output "$out/train" \
  --steps "$steps" --downscale 4 --checkpoint-every 100 --bench
"$glomesh" render --splats "$out/train/splats.ply" --model "$out/train/sparse" \
  --out "$out/renders" --depth --normals
