#!/usr/bin/env bash
# The SfM benchmark over the dev sets: for each set, `glomesh compare-colmap` (our mapper and
# COLMAP 3.8's incremental mapper on the same database, in one run), then one table row:
# registered ours / COLMAP, reprojection error, rotation error against the exact ground truth
# (where the set has one) and against COLMAP's model, wall times and their ratio. Not run by CI.
#
# Usage: scripts/bench-sfm.sh DB_ROOT [scene ...]
#   DB_ROOT holds one folder per scene as scripts/make-bench-databases.sh makes them
#   (database.db, images/, and transforms_gt.json or gt/ for the exact poses).
# Env: GLOMESH (default target/release/glomesh), JSON_DIR (keep each run's JSON there).
set -euo pipefail
root=${1:?database root (see scripts/make-bench-databases.sh)}; shift
scenes=("$@"); [ ${#scenes[@]} -gt 0 ] || scenes=(ethiopian-head ethiopian-head-masked statue
  british_museum cake ET sacre-coeur lund nerf-chair nerf-chair-noprior spot-render spot-render-noprior)
glomesh=${GLOMESH:-target/release/glomesh}
json_dir=${JSON_DIR:-$(mktemp -d)}
mkdir -p "$json_dir"
export QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
for scene in "${scenes[@]}"; do
  dir="$root/$scene"
  gt=()
  if [ -f "$dir/transforms_gt.json" ]; then gt=(--gt "$dir/transforms_gt.json");
  elif [ -d "$dir/gt" ]; then gt=(--gt "$dir/gt"); fi
  "$glomesh" compare-colmap --database "$dir/database.db" --images "$dir/images" "${gt[@]}" \
    --json > "$json_dir/$scene.json" 2> "$json_dir/$scene.log" || true
done
python3 - "$json_dir" "${scenes[@]}" <<'PY'
import json, sys, os
out, scenes = sys.argv[1], sys.argv[2:]
def rot(c):
    if not c: return "—"
    r = c["rotation_error_deg"]
    return f"{r['mean']:.2f}° / {r['max']:.2f}° ({c['matched_images']})"
print("| set | registered ours / COLMAP | reproj. ours / COLMAP px | rotation vs exact GT, mean / max: ours | COLMAP | ours vs COLMAP's model | ours s | COLMAP s | ratio |")
print("|---|---|---|---|---|---|---|---|---|")
for s in scenes:
    path = f"{out}/{s}.json"
    try:
        r = json.load(open(path))
    except Exception:
        log = open(f"{out}/{s}.log").read().strip().splitlines() if os.path.exists(f"{out}/{s}.log") else []
        err = next((l for l in reversed(log) if l.startswith("error")), log[-1] if log else "no output")
        print(f"| {s} | {err} | | | | | | | |")
        continue
    ours, col = r["ours"], r.get("colmap")
    n = r["input_images"]
    reg = f"{ours['stats']['registered_images']}/{n} / " + (f"{col['stats']['registered_images']}/{n}" if col else "failed")
    rep = f"{ours['stats']['mean_reprojection_error_px']:.2f} / " + (f"{col['stats']['mean_reprojection_error_px']:.2f}" if col else "—")
    cs = col["wall_seconds"] if col else r["colmap_failure"]["wall_seconds"]
    gt = rot(r.get('ours_vs_ground_truth'))
    if r.get('ours_vs_ground_truth_on_colmaps_images'):
        gt += f"; on COLMAP's: {rot(r['ours_vs_ground_truth_on_colmaps_images'])}"
    print(f"| {s} | {reg} | {rep} | {gt} | {rot(r.get('colmap_vs_ground_truth'))} | {rot(r.get('ours_vs_colmap'))} | {ours['wall_seconds']:.2f} | {cs:.2f} | {r['speedup']:.1f}× |")
PY
