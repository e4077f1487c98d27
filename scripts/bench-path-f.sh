#!/usr/bin/env bash
# Path F against path A, side by side in one run, per set: images → model wall time.
#   A: colmap feature_extractor (SIFT, CPU) + exhaustive_matcher + `glomesh sfm`
#   F: `glomesh features` (XFeat + LighterGlue, CPU)          + `glomesh sfm`
# Then one table row: registered images of each, F's rotations against A's model
# (`glomesh compare-colmap --gt A`, which also maps F's database with `colmap mapper`), the
# per-photo extraction and per-pair matching times of both, and the wall-time ratio. Not run by CI.
#
# Usage: scripts/bench-path-f.sh DATA_ROOT [set ...]     (DATA_ROOT: ../shared/data)
# Env: GLOMESH (default target/release/glomesh), OUT (work dir, default a temp dir),
#      FEATURES_ARGS (extra `glomesh features` arguments, e.g. "--matcher mnn").
set -euo pipefail
root=${1:?data root, e.g. ../shared/data}; shift
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(statue british_museum cake ET sacre-coeur ethiopian-head lund)
glomesh=${GLOMESH:-target/release/glomesh}
out=${OUT:-$(mktemp -d)}
export QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
now() { date +%s.%N; }

for set in "${sets[@]}"; do
  dir="$out/$set"; rm -rf "$dir"; mkdir -p "$dir/images"
  echo "bench-path-f: $set" >&2
  single=(--ImageReader.single_camera 1); per_image=()
  case "$set" in
    statue|cake|ET) cp "$root/sfm-dev/$set/images/"* "$dir/images/" ;;
    british_museum) cp "$root/sfm-dev/$set/images/"* "$dir/images/"; single=(); per_image=(--camera-per-image) ;;
    sacre-coeur) cp "$root/sacre-coeur/mapping/"*.jpg "$dir/images/"; single=(); per_image=(--camera-per-image) ;;
    lund) cp "$root/lund/images/"* "$dir/images/" ;;
    ethiopian-head)
      # Every second photo (33 of 66), as in scripts/make-bench-databases.sh.
      ls "$root/ethiopian-head/images" | sort | awk 'NR % 2 == 1' |
        while read -r f; do cp "$root/ethiopian-head/images/$f" "$dir/images/"; done ;;
    *) echo "unknown set $set" >&2; exit 2 ;;
  esac
  t0=$(now)
  colmap feature_extractor --database_path "$dir/A.db" --image_path "$dir/images" \
    --SiftExtraction.use_gpu 0 "${single[@]}" > "$dir/A-extract.log" 2>&1
  t1=$(now)
  colmap exhaustive_matcher --database_path "$dir/A.db" --SiftMatching.use_gpu 0 > "$dir/A-match.log" 2>&1
  t2=$(now)
  "$glomesh" sfm --database "$dir/A.db" --output "$dir/A-sfm" --json > "$dir/A-sfm.json" 2> "$dir/A-sfm.log" || true
  t3=$(now)
  # shellcheck disable=SC2086
  "$glomesh" features --images "$dir/images" --database "$dir/F.db" "${per_image[@]}" ${FEATURES_ARGS:-} \
    --json > "$dir/F-features.json" 2> "$dir/F-features.log"
  t4=$(now)
  "$glomesh" sfm --database "$dir/F.db" --output "$dir/F-sfm" --json > "$dir/F-sfm.json" 2> "$dir/F-sfm.log" || true
  t5=$(now)
  gt=(); [ -d "$dir/A-sfm/0" ] && gt=(--gt "$dir/A-sfm/0")
  "$glomesh" compare-colmap --database "$dir/F.db" --images "$dir/images" "${gt[@]}" --json \
    > "$dir/compare.json" 2> "$dir/compare.log" || true
  echo "$t0 $t1 $t2 $t3 $t4 $t5" > "$dir/times"
done

python3 - "$out" "${sets[@]}" <<'PY'
import json, sys, sqlite3
out, sets = sys.argv[1], sys.argv[2:]
def load(p):
    try: return json.load(open(p))
    except Exception: return None
def registered(sfm):
    return sfm.get("registered_images", 0) if sfm else 0
print("| set | photos | A: SIFT ms/photo, ms/pair | F: XFeat ms/photo, LighterGlue ms/pair | A images → model s | F images → model s | speed-up | registered A / F / COLMAP on F's db | F vs A rotation mean / max |")
print("|---|---:|---|---|---:|---:|---:|---|---|")
for s in sets:
    d = f"{out}/{s}"
    t = [float(x) for x in open(f"{d}/times").read().split()]
    n = sqlite3.connect(f"{d}/A.db").execute("select count(*) from images").fetchone()[0]
    pairs_a = n * (n - 1) // 2
    f = load(f"{d}/F-features.json") or {}
    a_total, f_total = t[3] - t[0], t[5] - t[3]
    c = load(f"{d}/compare.json") or {}
    col = c.get("colmap")
    rot = c.get("ours_vs_ground_truth")
    rot = f"{rot['rotation_error_deg']['mean']:.2f}° / {rot['rotation_error_deg']['max']:.2f}° ({rot['matched_images']})" if rot else "—"
    reg = f"{registered(load(f'{d}/A-sfm.json'))} / {registered(load(f'{d}/F-sfm.json'))} / " + (str(col['stats']['registered_images']) if col else "failed")
    print(f"| {s} | {n} | {1e3*(t[1]-t[0])/n:.0f}, {1e3*(t[2]-t[1])/pairs_a:.0f} | "
          f"{f.get('ms_per_image_extract', 0):.0f}, {f.get('ms_per_pair_match', 0):.0f} ({f.get('pairs', 0)} pairs) | "
          f"{a_total:.1f} | {f_total:.1f} | {a_total / f_total:.1f}× | {reg} | {rot} |")
PY
