#!/usr/bin/env bash
# Builds the COLMAP 3.8 databases the SfM benchmarks read (not run by CI; needs python3 + Pillow):
#   nerf-chair:  the first 40 training renders, composited onto white, 400×400, PINHOLE with the GT
#                intrinsics as the prior (fx = fy = 200 / tan(camera_angle_x / 2), c = 200).
#   nerf-chair-800: all 100 training renders on white at 800×800, ≤ 4,096 SIFT features each
#                (issue 6's perturbed-pose run; not in the default list: ≈ 20 min on 2 cores).
#   sacre-coeur: the 10 internet photos as they are, one camera per image (unknown intrinsics).
#   lund:        the 29 photos, 1024×768, one shared camera.
#   nerf-chair-noprior: nerf-chair's 40 renders with one shared camera and no focal prior.
#   spot-render: the 48 exact-pose renders with the GT intrinsics as the prior;
#   spot-render-noprior: the same without the prior.
#   ethiopian-head: every second of the 66 photos (33), one shared camera, no prior.
#   ethiopian-head-masked: the same 33 with the set's object masks (binarized at 128, COLMAP's
#                `--ImageReader.mask_path`): its background does not move with the head, so
#                without masks the capture is not one rigid scene (see src/pipeline/masks.rs).
#   statue, british_museum, cake, ET: sfm-dev's sets, one shared camera, no prior.
# Usage: scripts/make-bench-databases.sh SHARED_DATA_DIR OUT_DIR [scene ...]
set -euo pipefail
data=${1:?shared data dir}; out=${2:?output dir}; shift 2
scenes=("$@"); [ ${#scenes[@]} -gt 0 ] || scenes=(nerf-chair nerf-chair-noprior spot-render
  spot-render-noprior sacre-coeur lund ethiopian-head ethiopian-head-masked statue british_museum
  cake ET)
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
    nerf-chair|nerf-chair-800|nerf-chair-noprior)
      # nerf-chair: 40 frames at 400×400 (the SfM benchmark); nerf-chair-800: all 100 at their
      # 800×800 (the tracks of issue 6's perturbed-pose training run), at most 4,096 SIFT each.
      if [ "$scene" != nerf-chair-800 ]; then frames=40 size=400 extra=(); else
        frames=100 size=800 extra=(--SiftExtraction.max_num_features 4096); fi
      python3 - "$data/nerf-chair" "$dir" "$frames" "$size" <<'PY'
import json, math, sys
from PIL import Image
src, dst, count, size = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
meta = json.load(open(f"{src}/transforms_train.json"))
frames = meta["frames"][:count]
for f in frames:
    name = f["file_path"].split("/")[-1]
    rgba = Image.open(f"{src}/{f['file_path']}.png").convert("RGBA")
    if rgba.size != (size, size):
        rgba = rgba.resize((size, size), Image.LANCZOS)
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
    Image.alpha_composite(white, rgba).convert("RGB").save(f"{dst}/images/{name}.png")
focal = 0.5 * size / math.tan(0.5 * meta["camera_angle_x"])
c = 0.5 * size
open(f"{dst}/camera_params.txt", "w").write(f"{focal},{focal},{c:g},{c:g}")
# Ground truth for the comparison: the same frames' transforms, scaled intrinsics.
json.dump({"camera_angle_x": meta["camera_angle_x"],
           "frames": [dict(f, file_path=f["file_path"]) for f in frames]},
          open(f"{dst}/transforms_gt.json", "w"), indent=1)
PY
      if [ "$scene" = nerf-chair-noprior ]; then
        extract_and_match "$dir" --ImageReader.single_camera 1
      else
        extract_and_match "$dir" --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE \
          --ImageReader.camera_params "$(cat "$dir/camera_params.txt")" "${extra[@]}"
      fi
      ;;
    spot-render|spot-render-noprior)
      cp "$data/spot-render/images/"*.png "$dir/images/"
      rm -rf "$dir/gt"; cp -r "$data/spot-render/sparse_gt" "$dir/gt"
      if [ "$scene" = spot-render ]; then
        extract_and_match "$dir" --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE \
          --ImageReader.camera_params 320.78029864690876,320.78029864690876,200,200
      else
        extract_and_match "$dir" --ImageReader.single_camera 1
      fi
      ;;
    ethiopian-head)
      # Every second photo (33 of 66): COLMAP 3.8 registers all of them.
      ls "$data/ethiopian-head/images" | sort | awk 'NR % 2 == 1' |
        while read -r f; do cp "$data/ethiopian-head/images/$f" "$dir/images/"; done
      extract_and_match "$dir" --ImageReader.single_camera 1
      ;;
    ethiopian-head-masked)
      ls "$data/ethiopian-head/images" | sort | awk 'NR % 2 == 1' |
        while read -r f; do cp "$data/ethiopian-head/images/$f" "$dir/images/"; done
      python3 - "$data/ethiopian-head/masks" "$dir" <<'PY'
import os, sys
from PIL import Image
src, dst = sys.argv[1], sys.argv[2]
os.makedirs(f"{dst}/masks", exist_ok=True)
for name in os.listdir(f"{dst}/images"):
    mask = Image.open(f"{src}/{os.path.splitext(name)[0]}.png").convert("L")
    mask.point(lambda v: 255 if v >= 128 else 0).save(f"{dst}/masks/{name}.png")
PY
      extract_and_match "$dir" --ImageReader.single_camera 1 --ImageReader.mask_path "$dir/masks"
      ;;
    british_museum)
      # Internet photos of different sizes: one camera per image (single_camera would skip them).
      cp "$data/sfm-dev/$scene/images/"* "$dir/images/"
      extract_and_match "$dir"
      ;;
    statue|cake|ET)
      cp "$data/sfm-dev/$scene/images/"* "$dir/images/"
      extract_and_match "$dir" --ImageReader.single_camera 1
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
