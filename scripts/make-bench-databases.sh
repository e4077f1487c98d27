#!/usr/bin/env bash
# Builds the COLMAP 3.8 databases the SfM benchmarks read (not run by CI; needs python3 + Pillow):
#   nerf-chair:  the first 40 training renders, composited onto white, 400×400, PINHOLE with the GT
#                intrinsics as the prior (fx = fy = 200 / tan(camera_angle_x / 2), c = 200).
#   sacre-coeur: the 10 internet photos as they are, one camera per image (unknown intrinsics).
#   lund:        the 29 photos, 1024×768, one shared camera.
# Usage: scripts/make-bench-databases.sh SHARED_DATA_DIR OUT_DIR [scene ...]
set -euo pipefail
data=${1:?shared data dir}; out=${2:?output dir}; shift 2
scenes=("$@"); [ ${#scenes[@]} -gt 0 ] || scenes=(nerf-chair sacre-coeur lund)
export QT_QPA_PLATFORM=offscreen
mkdir -p "$out"

extract_and_match() { # dir, extra feature_extractor args...
  local dir=$1; shift
  rm -f "$dir/database.db"
  colmap feature_extractor --database_path "$dir/database.db" --image_path "$dir/images" \
    --SiftExtraction.use_gpu 0 "$@" > "$dir/feature_extractor.log" 2>&1
  colmap exhaustive_matcher --database_path "$dir/database.db" --SiftMatching.use_gpu 0 \
    > "$dir/exhaustive_matcher.log" 2>&1
}

for scene in "${scenes[@]}"; do
  dir="$out/$scene"; mkdir -p "$dir/images"
  case "$scene" in
    nerf-chair)
      python3 - "$data/nerf-chair" "$dir" <<'PY'
import json, math, sys
from PIL import Image
src, dst = sys.argv[1], sys.argv[2]
meta = json.load(open(f"{src}/transforms_train.json"))
frames = meta["frames"][:40]
for f in frames:
    name = f["file_path"].split("/")[-1]
    rgba = Image.open(f"{src}/{f['file_path']}.png").convert("RGBA").resize((400, 400), Image.LANCZOS)
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
    Image.alpha_composite(white, rgba).convert("RGB").save(f"{dst}/images/{name}.png")
focal = 200.0 / math.tan(0.5 * meta["camera_angle_x"])
open(f"{dst}/camera_params.txt", "w").write(f"{focal},{focal},200,200")
# Ground truth for the comparison: the same frames' transforms, scaled intrinsics.
json.dump({"camera_angle_x": meta["camera_angle_x"],
           "frames": [dict(f, file_path=f["file_path"]) for f in frames]},
          open(f"{dst}/transforms_gt.json", "w"), indent=1)
PY
      extract_and_match "$dir" --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE \
        --ImageReader.camera_params "$(cat "$dir/camera_params.txt")"
      ;;
    sacre-coeur)
      cp "$data/sacre-coeur/mapping/"*.jpg "$dir/images/"
      extract_and_match "$dir"
      ;;
    lund)
      cp "$data/lund/images/"* "$dir/images/"
      extract_and_match "$dir" --ImageReader.single_camera 1
      ;;
    *) echo "unknown scene $scene" >&2; exit 2 ;;
  esac
  echo "$scene: $(sqlite3 "$dir/database.db" 'select count(*) from images') images, $(sqlite3 "$dir/database.db" 'select count(*) from two_view_geometries where rows > 0') verified pairs"
done
