#!/usr/bin/env python3
"""Downscale a NeRF-synthetic split's RGBA images by an integer factor, keeping alpha.

Usage: nerf_downscale_rgba.py TRANSFORMS.json OUT_DIR [--factor F]

Each F×F block is averaged in premultiplied alpha (PIL's "RGBa"), so compositing the result onto
white equals compositing the original onto white and then averaging the block, which is what
`glomesh train --white-background --downscale` does: a 400×400 copy of nerf-chair trained with
`--downscale 2` sees the same 200×200 targets (up to 8-bit rounding) as the 800×800 originals
with `--downscale 4`. Needed because `glomesh train` requires images of the model camera's size,
and a model whose keypoints come from a 400×400 database is a 400×400 model.
"""
import argparse
import json
import os

from PIL import Image


def main():
    p = argparse.ArgumentParser()
    p.add_argument("transforms")
    p.add_argument("out_dir")
    p.add_argument("--factor", type=int, default=2)
    a = p.parse_args()
    if a.factor < 1:
        p.error("--factor must be at least 1")
    base = os.path.dirname(os.path.abspath(a.transforms))
    frames = json.load(open(a.transforms))["frames"]
    os.makedirs(a.out_dir, exist_ok=True)
    for f in frames:
        src = os.path.join(base, f["file_path"] + ".png")
        out = Image.open(src).convert("RGBA").convert("RGBa").reduce(a.factor).convert("RGBA")
        out.save(os.path.join(a.out_dir, os.path.basename(f["file_path"]) + ".png"))
    print(f"{len(frames)} images, 1/{a.factor} size -> {a.out_dir}")


if __name__ == "__main__":
    main()
