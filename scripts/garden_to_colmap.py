#!/usr/bin/env python3
"""Turn gsplat's `test_garden.npz` (Mip-NeRF 360 garden: coloured points and 3 cameras) into a
COLMAP text model (cameras.txt, images.txt, points3D.txt without tracks).

Usage: garden_to_colmap.py NPZ OUT_DIR [--max-points N] [--scale S] [--seed K]

--scale multiplies the intrinsics and the image size (gsplat's K uses pixel centres at i + 0.5,
COLMAP's convention, so scaling K is exact). --max-points keeps a seeded random subset.
Standard library only (the .npy arrays are little-endian f4 / u1 / i8, read by hand).
"""
import argparse
import ast
import os
import random
import struct
import sys
import zipfile

from colmap_text import rotation_to_qvec, write_text_model


def read_npy(archive, name):
    raw = archive.read(name)
    if raw[:6] != b"\x93NUMPY":
        sys.exit(f"error: {name}: not a .npy array")
    major = raw[6]
    header_len_size = 2 if major == 1 else 4
    fmt = "<H" if major == 1 else "<I"
    header_len = struct.unpack(fmt, raw[8 : 8 + header_len_size])[0]
    start = 8 + header_len_size
    header = ast.literal_eval(raw[start : start + header_len].decode("latin1"))
    data = raw[start + header_len :]
    codes = {"<f4": "f", "<f8": "d", "|u1": "B", "<i8": "q"}
    if header["descr"] not in codes or header["fortran_order"]:
        sys.exit(f"error: {name}: unsupported dtype {header['descr']}")
    code = codes[header["descr"]]
    count = len(data) // struct.calcsize(code)
    values = struct.unpack(f"<{count}{code}", data)
    return values, header["shape"]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("npz")
    parser.add_argument("out_dir")
    parser.add_argument("--max-points", type=int, default=0)
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    archive = zipfile.ZipFile(args.npz)
    means, means_shape = read_npy(archive, "means3d.npy")
    colors, _ = read_npy(archive, "colors.npy")
    viewmats, vm_shape = read_npy(archive, "viewmats.npy")
    ks, _ = read_npy(archive, "Ks.npy")
    (height,), _ = read_npy(archive, "height.npy")
    (width,), _ = read_npy(archive, "width.npy")
    num_points = means_shape[0]
    num_cams = vm_shape[0]

    indices = list(range(num_points))
    if 0 < args.max_points < num_points:
        indices = sorted(random.Random(args.seed).sample(indices, args.max_points))

    w = max(1, round(width * args.scale))
    h = max(1, round(height * args.scale))
    cameras = []
    images = []
    for c in range(num_cams):
        k = ks[9 * c : 9 * c + 9]
        fx, cx, fy, cy = k[0] * w / width, k[2] * w / width, k[4] * h / height, k[5] * h / height
        cameras.append(f"{c + 1} PINHOLE {w} {h} {fx!r} {fy!r} {cx!r} {cy!r}")
        m = viewmats[16 * c : 16 * c + 16]
        r = [[m[4 * i + j] for j in range(3)] for i in range(3)]
        t = [m[4 * i + 3] for i in range(3)]
        q = rotation_to_qvec(r)
        images.append(f"{c + 1} {q[0]!r} {q[1]!r} {q[2]!r} {q[3]!r} {t[0]!r} {t[1]!r} {t[2]!r} "
                      f"{c + 1} garden_{c:02d}.png")
        images.append("")
    points = []
    for n, i in enumerate(indices):
        x, y, z = means[3 * i : 3 * i + 3]
        r, g, b = colors[3 * i : 3 * i + 3]
        points.append(f"{n + 1} {x!r} {y!r} {z!r} {r} {g} {b} 0")

    write_text_model(args.out_dir, cameras, images, points)
    print(f"{len(indices)} points, {num_cams} cameras {w}x{h} -> {args.out_dir}")


if __name__ == "__main__":
    main()
