#!/usr/bin/env bash
# Path A's matching: COLMAP's exhaustive matcher against retrieval pairs (`glomesh pairs`, VLAD
# of COLMAP's own SIFT) matched by `colmap matches_importer`, side by side on one extraction
# per set. Then `glomesh sfm` on both databases, and the retrieval model's rotations against the
# exhaustive model's (`glomesh compare-colmap --gt`, which also maps the retrieval database with
# COLMAP's mapper). One table row per set and k. Not run by CI.
#
# Usage: scripts/bench-path-a-retrieval.sh DATA_ROOT [set ...]     (DATA_ROOT: ../shared/data)
# Env: GLOMESH (default target/release/glomesh), OUT (work dir, default a temp dir),
#      KS (retrieval k values, default "20 10").
set -euo pipefail
root=${1:?data root, e.g. ../shared/data}; shift
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(ethiopian-head spot-render lund)
glomesh=${GLOMESH:-target/release/glomesh}
out=${OUT:-$(mktemp -d)}
read -r -a ks <<< "${KS:-20 10}"
export QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
now() { date +%s.%N; }

for set in "${sets[@]}"; do
  dir="$out/$set"; rm -rf "$dir"; mkdir -p "$dir"
  echo "bench-path-a-retrieval: $set" >&2
  case "$set" in
    ethiopian-head|spot-render|lund) images="$root/$set/images" ;;
    *) images="$root/sfm-dev/$set/images" ;;
  esac
  # As `glomesh reconstruct` extracts: one camera, 4,096 features, on the CPU.
  colmap feature_extractor --database_path "$dir/features.db" --image_path "$images" \
    --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0 \
    --SiftExtraction.max_num_features 4096 > "$dir/extract.log" 2>&1
  cp "$dir/features.db" "$dir/exhaustive.db"
  t0=$(now)
  colmap exhaustive_matcher --database_path "$dir/exhaustive.db" --SiftMatching.use_gpu 0 \
    > "$dir/exhaustive.log" 2>&1
  t1=$(now)
  "$glomesh" sfm --database "$dir/exhaustive.db" --output "$dir/exhaustive-sfm" --json \
    > "$dir/exhaustive-sfm.json" 2> "$dir/exhaustive-sfm.log" || true
  echo "$t0 $t1" > "$dir/exhaustive.times"
  for k in "${ks[@]}"; do
    cp "$dir/features.db" "$dir/k$k.db"
    t0=$(now)
    "$glomesh" pairs --database "$dir/k$k.db" --output "$dir/k$k-pairs.txt" --k "$k" > "$dir/k$k-pairs.log"
    t1=$(now)
    colmap matches_importer --database_path "$dir/k$k.db" --match_list_path "$dir/k$k-pairs.txt" \
      --match_type pairs --SiftMatching.use_gpu 0 > "$dir/k$k-match.log" 2>&1
    t2=$(now)
    "$glomesh" sfm --database "$dir/k$k.db" --output "$dir/k$k-sfm" --json \
      > "$dir/k$k-sfm.json" 2> "$dir/k$k-sfm.log" || true
    gt=(); [ -d "$dir/exhaustive-sfm/0" ] && gt=(--gt "$dir/exhaustive-sfm/0")
    "$glomesh" compare-colmap --database "$dir/k$k.db" --images "$images" "${gt[@]}" --json \
      > "$dir/k$k-compare.json" 2> "$dir/k$k-compare.log" || true
    echo "$t0 $t1 $t2" > "$dir/k$k.times"
  done
done

python3 - "$out" "${ks[*]}" "${sets[@]}" <<'PY'
import json, sys, sqlite3
out, ks, sets = sys.argv[1], sys.argv[2].split(), sys.argv[3:]
def load(p):
    try: return json.load(open(p))
    except Exception: return None
def registered(p):
    s = load(p)
    return s.get("registered_images", 0) if s else 0
def verified(db):
    return sqlite3.connect(db).execute(
        "select count(*) from two_view_geometries where rows >= 15").fetchone()[0]
print("| set | photos | pairs | matching s | verified pairs (≥ 15 inliers) | registered by `glomesh sfm` | rotation vs exhaustive model, mean / max (images) |")
print("|---|---:|---|---:|---:|---:|---|")
for s in sets:
    d = f"{out}/{s}"
    n = sqlite3.connect(f"{d}/features.db").execute("select count(*) from images").fetchone()[0]
    t = [float(x) for x in open(f"{d}/exhaustive.times").read().split()]
    print(f"| {s} | {n} | exhaustive {n*(n-1)//2} | {t[1]-t[0]:.1f} | {verified(f'{d}/exhaustive.db')} | "
          f"{registered(f'{d}/exhaustive-sfm.json')} | — |")
    for k in ks:
        t = [float(x) for x in open(f"{d}/k{k}.times").read().split()]
        pairs = sum(1 for _ in open(f"{d}/k{k}-pairs.txt"))
        c = load(f"{d}/k{k}-compare.json") or {}
        rot = c.get("ours_vs_ground_truth")
        rot = f"{rot['rotation_error_deg']['mean']:.2f}° / {rot['rotation_error_deg']['max']:.2f}° ({rot['matched_images']})" if rot else "—"
        print(f"| {s} | {n} | retrieval k = {k}: {pairs} | {t[2]-t[0]:.1f} (pairs {t[1]-t[0]:.1f}) | "
              f"{verified(f'{d}/k{k}.db')} | {registered(f'{d}/k{k}-sfm.json')} | {rot} |")
PY
