#!/usr/bin/env bash
# The main job on the bundled scene (fixtures/lund-mini: 12 real photos), from a fresh Debian 12
# machine: `glomesh reconstruct` takes the folder of photos to a mesh — COLMAP's SIFT features and
# matches, our global mapper, joint training of splats, poses and track points (lavapipe when
# there is no GPU), and the mesh of the trained splats with its quality report — then renders the
# trained splats with depth and normals from the refined cameras (`glomesh render`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --locked --bin glomesh
glomesh="${CARGO_TARGET_DIR:-target}/debug/glomesh"
out="${GLOMESH_DEMO_OUT:-target/demo/lund-mini}"
steps="${GLOMESH_DEMO_STEPS:-1000}"
"$glomesh" reconstruct fixtures/lund-mini/images --output "$out" --quality preview --steps "$steps"
"$glomesh" render --splats "$out/03-train/splats.ply" --model "$out/03-train/sparse" \
  --out "$out/renders" --depth --normals
