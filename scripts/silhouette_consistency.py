#!/usr/bin/env python3
"""Silhouette consistency of a sparse model: a referee for captures without exact poses.

A point on the object projects inside the object's silhouette in *every* image of a correct
model (occlusion does not matter for silhouettes), so the fraction of such projections measures
the poses and intrinsics against masks that no mapper saw. Object points are the model's points
that lie inside the mask of every image observing them; each is projected into every registered
image (in front of the camera, inside the frame) and counted inside or outside that image's mask.

Usage: scripts/silhouette_consistency.py MASK_DIR MODEL_DIR [MODEL_DIR ...]
  MASK_DIR:  one PNG per image, named like the image with .png (white = object), as
             ../shared/data/ethiopian-head/masks.
  MODEL_DIR: a COLMAP sparse model (bin or txt; converted with `colmap model_converter`).
Needs python3 with numpy and Pillow, and the colmap program. Not run by CI.
"""
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image


def rotation(qw, qx, qy, qz):
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
        [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
        [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)],
    ])


def data_lines(path):
    return [line.split() for line in open(path) if line.strip() and not line.startswith("#")]


def read_model(path):
    """Cameras {id: (model, w, h, params)}, images [(name, R, t, camera id)], points, tracks."""
    text = tempfile.mkdtemp()
    subprocess.run(["colmap", "model_converter", "--input_path", path, "--output_path", text,
                    "--output_type", "TXT"], check=True, capture_output=True,
                   env=dict(os.environ, QT_QPA_PLATFORM="offscreen"))
    cameras = {v[0]: (v[1], int(v[2]), int(v[3]), [float(x) for x in v[4:]])
               for v in data_lines(f"{text}/cameras.txt")}
    # images.txt alternates pose lines and keypoint lines (which may be empty).
    lines = [line for line in open(f"{text}/images.txt") if not line.startswith("#")]
    images, names = [], {}
    for pose in lines[0::2]:
        v = pose.split()
        names[v[0]] = v[9]
        images.append((v[9], rotation(*map(float, v[1:5])), np.array(list(map(float, v[5:8]))),
                       v[8]))
    rows = data_lines(f"{text}/points3D.txt")
    points = np.array([[float(x) for x in r[1:4]] for r in rows]).reshape(-1, 3)
    tracks = [{names[i] for i in r[8::2]} for r in rows]
    return cameras, images, points, tracks


def project(camera, R, t, points):
    """Pixels and a mask of the points in front of the camera and inside its frame."""
    model, w, h, p = camera
    if model not in ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        sys.exit(f"camera model {model} is not supported here")
    fx, fy, cx, cy = (p[0], p[0], p[1], p[2]) if model != "PINHOLE" else p[:4]
    k1 = p[3] if model in ("SIMPLE_RADIAL", "RADIAL") else 0.0
    k2 = p[4] if model == "RADIAL" else 0.0
    x = points @ R.T + t
    z = x[:, 2]
    u = x[:, :2] / np.where(z > 0, z, 1.0)[:, None]
    r2 = (u ** 2).sum(1, keepdims=True)
    u = u * (1 + k1 * r2 + k2 * r2 * r2)
    px, py = u[:, 0] * fx + cx, u[:, 1] * fy + cy
    return px, py, (z > 0) & (px >= 0) & (px < w) & (py >= 0) & (py < h)


def consistency(model_dir, mask_dir):
    cameras, images, points, tracks = read_model(model_dir)
    masks = {name: np.array(Image.open(os.path.join(mask_dir, os.path.splitext(name)[0] + ".png"))
                            .convert("L")) > 127 for name, _, _, _ in images}
    projections = [project(cameras[c], R, t, points) for _, R, t, c in images]

    def inside(k):
        px, py, ok = projections[k]
        hit = np.zeros(len(points), bool)
        hit[ok] = masks[images[k][0]][py[ok].astype(int), px[ok].astype(int)]
        return hit, ok

    on_object = np.ones(len(points), bool)
    for k, (name, _, _, _) in enumerate(images):
        hit, _ = inside(k)
        observed = np.array([name in track for track in tracks], bool)
        on_object &= ~observed | hit
    hits = total = 0
    for k in range(len(images)):
        hit, ok = inside(k)
        hits += (hit & on_object).sum()
        total += (ok & on_object).sum()
    return len(images), len(points), int(on_object.sum()), hits / max(total, 1)


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    mask_dir = sys.argv[1]
    for model_dir in sys.argv[2:]:
        n, points, on_object, fraction = consistency(model_dir, mask_dir)
        print(f"{model_dir}: {n} images, {on_object} of {points} points on the object, "
              f"{100 * fraction:.1f}% of their projections inside the silhouettes")
