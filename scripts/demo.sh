#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: install the Debian packages, build glomesh, and
# run `glomesh reconstruct` on a bundled scene.
#
# Default scene, fixtures/spot-mini: 24 renders of the spot cow on white with their exact poses
# and the exact surface. Training keeps the given poses (--gt-poses), the mesh is measured
# against the surface (--gt-mesh): the Chamfer distance and F-score are printed at the end.
#
# GLOMESH_DEMO_SCENE=lund-mini: 12 real photos, the whole photo path (COLMAP's SIFT features and
# matches, our global mapper, joint training of splats and poses, the mesh); no ground truth.
#
# GLOMESH_DEMO_OUT sets the run directory, GLOMESH_DEMO_STEPS the step count.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
export QT_QPA_PLATFORM=offscreen
cargo build --locked --bin glomesh
glomesh="${CARGO_TARGET_DIR:-target}/debug/glomesh"
scene="${GLOMESH_DEMO_SCENE:-spot-mini}"
out="${GLOMESH_DEMO_OUT:-target/demo/$scene}"
steps=()
if [ -n "${GLOMESH_DEMO_STEPS:-}" ]; then
  steps=(--steps "$GLOMESH_DEMO_STEPS")
fi
case "$scene" in
  spot-mini)
    "$glomesh" reconstruct fixtures/spot-mini/images --output "$out" --quality preview \
      --white-background --gt-poses fixtures/spot-mini/sparse_gt \
      --gt-mesh fixtures/spot-mini/gt_mesh.obj "${steps[@]}"
    ;;
  lund-mini)
    "$glomesh" reconstruct fixtures/lund-mini/images --output "$out" --quality preview \
      "${steps[@]}"
    ;;
  *)
    echo "GLOMESH_DEMO_SCENE=$scene: spot-mini or lund-mini" >&2
    exit 2
    ;;
esac
