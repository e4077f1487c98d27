#!/usr/bin/env bash
# The main job on the bundled scene (fixtures/lund-mini), from a fresh Debian 12 machine.
# The newest stage is global SfM: map COLMAP 3.8's database with `glomesh sfm`, then summarize
# the model it wrote (and check it against the photos) with `colmap-info`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --locked --bin glomesh
glomesh=target/debug/glomesh
scene=fixtures/lund-mini
out="${GLOMESH_DEMO_OUT:-target/demo/lund-mini}"
"$glomesh" colmap-info "$scene/database.db"
"$glomesh" sfm --database "$scene/database.db" --images "$scene/images" --output "$out/sparse" --text
"$glomesh" colmap-info "$out/sparse/0" --images "$scene/images"
