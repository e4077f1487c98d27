#!/usr/bin/env python3
"""Makes fixtures/spot-mini from the shared spot-render data (see its README.md).

Usage, from the repository root: python3 scripts/make-fixture-spot-mini.py ../shared/data/spot-render
Copies every second view (24 of 48) byte for byte with its mask and depth, the GT mesh, and the
COLMAP model and transforms.json cut down to those views. CI never re-makes the fixture.
"""
import json
import os
import shutil
import sys

src = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/spot-render"
dst = "fixtures/spot-mini"
keep = [f"view_{i:03d}.png" for i in range(0, 48, 2)]

for d in ["images", "masks", "depth"]:
    os.makedirs(f"{dst}/{d}", exist_ok=True)
    for name in keep:
        shutil.copyfile(f"{src}/{d}/{name}", f"{dst}/{d}/{name}")
shutil.copyfile(f"{src}/gt_mesh.obj", f"{dst}/gt_mesh.obj")
os.makedirs(f"{dst}/sparse_gt", exist_ok=True)
for f in ["cameras.txt", "points3D.txt"]:
    shutil.copyfile(f"{src}/sparse_gt/{f}", f"{dst}/sparse_gt/{f}")

# images.txt: the header with the new count, then the two lines of each kept image.
lines = open(f"{src}/sparse_gt/images.txt").read().split("\n")
header = [l for l in lines if l.startswith("#")]
data = [l for l in lines if not l.startswith("#")]
records, i = [], 0
while i < len(data):
    if data[i].strip() == "":
        i += 1
        continue
    records.append((data[i], data[i + 1] if i + 1 < len(data) else ""))
    i += 2
kept = [(l, p) for l, p in records if l.split()[9] in keep]
assert len(kept) == len(keep), len(kept)
header = [
    f"# Number of images: {len(kept)}, mean observations per image: 0"
    if h.startswith("# Number of images")
    else h
    for h in header
]
with open(f"{dst}/sparse_gt/images.txt", "w") as out:
    out.write("\n".join(header) + "\n")
    for l, p in kept:
        out.write(l + "\n" + p + "\n")

transforms = json.load(open(f"{src}/transforms.json"))
stems = {k[: -len(".png")] for k in keep}
transforms["frames"] = [
    f for f in transforms["frames"] if os.path.basename(f["file_path"]).split(".")[0] in stems
]
assert len(transforms["frames"]) == len(keep)
json.dump(transforms, open(f"{dst}/transforms.json", "w"), indent=1)
