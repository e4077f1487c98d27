#!/usr/bin/env bash
# The main job on the bundled scene (fixtures/lund-mini), from a fresh Debian 12 machine.
# For now the newest stage is COLMAP interop: summarize the COLMAP 3.8 database and sparse model.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --locked --bin glomesh
glomesh=target/debug/glomesh
scene=fixtures/lund-mini
"$glomesh" colmap-info "$scene/database.db"
"$glomesh" colmap-info "$scene/sparse/0" --images "$scene/images"
