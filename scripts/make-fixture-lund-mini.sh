#!/usr/bin/env bash
# Rebuilds fixtures/lund-mini from the shared lund photos with COLMAP 3.8 (CPU, headless).
# Not run by CI: the fixture is committed. COLMAP 3.8's CPU matching is not deterministic here
# (two runs, even with --SiftMatching.num_threads 1, gave 3606 and 3587 matches), so a rerun
# gives a similar fixture, not the committed bytes; the tests read only the committed files. Needs colmap 3.8 and python3 with Pillow.
# Usage: scripts/make-fixture-lund-mini.sh ../shared/data/lund [OUT_DIR]
set -euo pipefail
LUND=${1:?usage: $0 LUND_DATA_DIR [OUT_DIR]}
OUT=${2:-"$(cd "$(dirname "$0")/.." && pwd)/fixtures/lund-mini"}
PY=${PYTHON:-python3}
export QT_QPA_PLATFORM=offscreen

# 12 consecutive photos (01..12) along the facade, 1024x768 -> 512x384, JPEG quality 85.
mkdir -p "$OUT/images"
"$PY" - "$LUND/images" "$OUT/images" <<'PYEOF'
import sys
from PIL import Image
src, dst = sys.argv[1], sys.argv[2]
for i in range(1, 13):
    name = f"{i:02d}.jpg"
    im = Image.open(f"{src}/{name}")
    # Keep the EXIF: COLMAP reads FocalLengthIn35mmFilm from it for the focal prior.
    exif = im.info.get("exif", b"")
    im = im.convert("RGB").resize((512, 384), Image.LANCZOS)
    im.save(f"{dst}/{name}", quality=85, exif=exif)
PYEOF

rm -rf "$OUT/database.db" "$OUT/sparse" "$OUT/sparse_txt"
colmap feature_extractor --database_path "$OUT/database.db" --image_path "$OUT/images" \
  --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0 --SiftExtraction.max_num_features 1024
# Default mapper options find no initial pair on this forward-moving sequence (nor does
# init_min_tri_angle 4 / init_min_num_inliers 50); these relaxed ones registered all 12 images
# in the committed run.
MAPPER_ARGS=${MAPPER_ARGS:---Mapper.init_min_tri_angle 1 --Mapper.init_min_num_inliers 30 --Mapper.min_model_size 3 --Mapper.abs_pose_min_num_inliers 15 --Mapper.tri_min_angle 0.5 --Mapper.filter_min_tri_angle 0.5}
# Matching varies run to run and some runs only give a 3-image model: match and map again
# (up to ATTEMPTS times) until the largest model registers at least MIN_IMAGES images.
ATTEMPTS=${ATTEMPTS:-6}
MIN_IMAGES=${MIN_IMAGES:-10}
for attempt in $(seq 1 "$ATTEMPTS"); do
  sqlite3 "$OUT/database.db" "DELETE FROM matches; DELETE FROM two_view_geometries;"
  colmap exhaustive_matcher --database_path "$OUT/database.db" --SiftMatching.use_gpu 0
  rm -rf "$OUT/sparse" && mkdir -p "$OUT/sparse"
  colmap mapper --database_path "$OUT/database.db" --image_path "$OUT/images" \
    --output_path "$OUT/sparse" $MAPPER_ARGS || true
  # The mapper may write several models (sparse/0, sparse/1, ...); keep the largest as sparse/0.
  best=$(ls -S "$OUT"/sparse/*/images.bin 2>/dev/null | head -1 | xargs -r dirname || true)
  [ -n "$best" ] || continue
  if [ "$best" != "$OUT/sparse/0" ]; then
    rm -rf "$OUT/sparse/0.small" && mv "$OUT/sparse/0" "$OUT/sparse/0.small" && mv "$best" "$OUT/sparse/0"
  fi
  registered=$(colmap model_analyzer --path "$OUT/sparse/0" 2>&1 | sed -n 's/.*Registered images: *//p')
  echo "attempt $attempt: largest model registers ${registered:-0} images"
  [ "${registered:-0}" -ge "$MIN_IMAGES" ] && break
done
[ "${registered:-0}" -ge "$MIN_IMAGES" ] || { echo "no model with $MIN_IMAGES images" >&2; exit 1; }
find "$OUT/sparse" -mindepth 1 -maxdepth 1 ! -name 0 -exec rm -rf {} +
mkdir -p "$OUT/sparse_txt"
colmap model_converter --input_path "$OUT/sparse/0" --output_path "$OUT/sparse_txt" --output_type TXT
colmap model_analyzer --path "$OUT/sparse/0"
# COLMAP leaves the database in WAL mode; read-only readers of a WAL database leave -shm/-wal
# files next to it, so the committed copy uses the rollback journal (content unchanged).
sqlite3 "$OUT/database.db" "PRAGMA journal_mode=DELETE;"
rm -f "$OUT/sparse/0/project.ini"
{
  printf 'The photos in images/ (and everything COLMAP derived from them here) are Mapillary photos\n'
  printf 'from the OpenSfM repository (github.com/mapillary/OpenSfM, data/lund), downscaled to 512x384.\n'
  printf 'OpenSfM distributes them under its license, reproduced below.\n\n'
  cat "$LUND/LICENSE-OpenSfM"
} > "$OUT/LICENSE"
