#!/usr/bin/env python3
"""A NeRF-synthetic `transforms_*.json` (Blender camera-to-world, OpenGL axes) as a COLMAP text
model with ground-truth poses and a random point cloud (the 3DGS Blender init: points uniform in
a cube, random colours), for training with GT poses.

Usage: nerf_to_colmap.py TRANSFORMS.json OUT_DIR [--width W] [--height H] [--points N]
       [--extent E] [--seed K] [--perturb-rotation-deg MIN MAX] [--perturb-centre F]
       [--perturb-seed S]

With --perturb-rotation-deg and/or --perturb-centre, every pose but the first (the gauge that
`glomesh train` keeps fixed) is turned by an angle uniform in [MIN, MAX] degrees about a random
axis and its centre moved by F × the scene extent (3DGS's: 1.1 × the largest distance of a GT
camera centre from their mean) in a random direction, the rule of tests/train_run.rs::perturbed;
pass the same TRANSFORMS.json to `glomesh train --gt` to measure the recovery. The model has no
tracks (random points), so `glomesh train` runs without its L_BA term on it.

Image names are the frames' file names with .png (as in the dataset's folder). PINHOLE
intrinsics from camera_angle_x at the image size given (default 800×800). Standard library only.
"""
import argparse
import json
import math
import os
import random

from colmap_text import perturb_poses, rotation_to_qvec, write_text_model


def main():
    p = argparse.ArgumentParser()
    p.add_argument("transforms")
    p.add_argument("out_dir")
    p.add_argument("--width", type=int, default=800)
    p.add_argument("--height", type=int, default=800)
    p.add_argument("--points", type=int, default=100_000)
    p.add_argument("--extent", type=float, default=1.3)
    p.add_argument("--seed", type=int, default=0, help="seed of the random points")
    p.add_argument("--perturb-rotation-deg", type=float, nargs=2, metavar=("MIN", "MAX"),
                   help="turn every pose but the first by an angle uniform in [MIN, MAX] degrees")
    p.add_argument("--perturb-centre", type=float, default=0.0, metavar="F",
                   help="move every camera centre but the first by F x the scene extent")
    p.add_argument("--perturb-seed", type=int, default=0, help="seed of the pose perturbation")
    a = p.parse_args()
    angles = a.perturb_rotation_deg or (0.0, 0.0)
    if not (0.0 <= angles[0] <= angles[1] < 180.0) or a.perturb_centre < 0.0:
        p.error("--perturb-rotation-deg needs 0 <= MIN <= MAX < 180, --perturb-centre F >= 0")
    d = json.load(open(a.transforms))
    f = 0.5 * a.width / math.tan(0.5 * d["camera_angle_x"])
    cameras = [f"1 PINHOLE {a.width} {a.height} {f!r} {f!r} {a.width / 2!r} {a.height / 2!r}"]
    poses = []
    for frame in d["frames"]:
        c2w = frame["transform_matrix"]
        # OpenGL (x right, y up, z back) → OpenCV (x right, y down, z forward).
        r_c2w = [[c2w[i][0], -c2w[i][1], -c2w[i][2]] for i in range(3)]
        t_c2w = [c2w[i][3] for i in range(3)]
        r = [[r_c2w[j][i] for j in range(3)] for i in range(3)]  # transpose
        t = [-sum(r[i][j] * t_c2w[j] for j in range(3)) for i in range(3)]
        poses.append((r, t))
    perturbed = a.perturb_rotation_deg is not None or a.perturb_centre > 0.0
    if perturbed:
        poses, extent = perturb_poses(poses, angles, a.perturb_centre, a.perturb_seed)
    images = []
    for k, (frame, (r, t)) in enumerate(zip(d["frames"], poses)):
        q = rotation_to_qvec(r)
        name = os.path.basename(frame["file_path"]) + ".png"
        images.append(f"{k + 1} {q[0]!r} {q[1]!r} {q[2]!r} {q[3]!r} {t[0]!r} {t[1]!r} {t[2]!r} 1 {name}")
        images.append("")
    rng = random.Random(a.seed)
    points = []
    for n in range(a.points):
        x, y, z = (rng.uniform(-a.extent, a.extent) for _ in range(3))
        r, g, b = (rng.randrange(256) for _ in range(3))
        points.append(f"{n + 1} {x!r} {y!r} {z!r} {r} {g} {b} 0")
    write_text_model(a.out_dir, cameras, images, points)
    note = ""
    if perturbed:
        note = (f", poses 2..{len(poses)} perturbed by {angles[0]:g}-{angles[1]:g} deg and "
                f"{a.perturb_centre:g} x extent {extent:.4f}")
    print(f"{len(d['frames'])} images, {a.points} points{note} -> {a.out_dir}")


if __name__ == "__main__":
    main()
