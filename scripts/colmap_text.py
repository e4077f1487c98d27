"""Shared by the scripts that write COLMAP text models (standard library only)."""
import math
import os
import random


def rotation_to_qvec(r):
    """Rotation matrix (rows) to a unit quaternion [w, x, y, z], w >= 0."""
    trace = r[0][0] + r[1][1] + r[2][2]
    if trace > 0:
        s = 0.5 / math.sqrt(trace + 1.0)
        q = [0.25 / s, (r[2][1] - r[1][2]) * s, (r[0][2] - r[2][0]) * s, (r[1][0] - r[0][1]) * s]
    elif r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2])
        q = [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    elif r[1][1] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2])
        q = [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1])
        q = [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    norm = math.sqrt(sum(v * v for v in q))
    q = [v / norm for v in q]
    return q if q[0] >= 0 else [-v for v in q]


def write_atomic(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_text_model(out_dir, cameras, images, points):
    """cameras.txt, images.txt, points3D.txt from their data lines (headers added here)."""
    os.makedirs(out_dir, exist_ok=True)
    files = {
        "cameras.txt": ["# Camera list with one line of data per camera:",
                        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]"] + cameras,
        "images.txt": ["# Image list with two lines of data per image:",
                       "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
                       "#   POINTS2D[] as (X, Y, POINT3D_ID)"] + images,
        "points3D.txt": ["# 3D point list with one line of data per point:",
                         "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)"]
        + points,
    }
    for name, lines in files.items():
        write_atomic(os.path.join(out_dir, name), "\n".join(lines) + "\n")


def axis_angle_to_rotation(axis, angle):
    """Rodrigues: the rotation (rows) by `angle` radians about the unit vector `axis`."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    k = 1.0 - c
    return [[c + x * x * k, x * y * k - z * s, x * z * k + y * s],
            [y * x * k + z * s, c + y * y * k, y * z * k - x * s],
            [z * x * k - y * s, z * y * k + x * s, c + z * z * k]]


def random_unit(rng):
    """A direction uniform on the sphere (normalized Gaussian sample)."""
    while True:
        v = [rng.gauss(0.0, 1.0) for _ in range(3)]
        n = math.sqrt(sum(c * c for c in v))
        if n > 1e-9:
            return [c / n for c in v]


def centre_of(r, t):
    """Camera centre −Rᵀt of cam_from_world (R rows, t)."""
    return [-sum(r[j][i] * t[j] for j in range(3)) for i in range(3)]


def scene_extent(centres):
    """3DGS's scene extent (`getNerfppNorm`): 1.1 × the largest distance of a camera centre from
    their mean; 1 if all centres coincide (glomesh's `train::trainer::scene_extent`)."""
    mean = [sum(c[i] for c in centres) / len(centres) for i in range(3)]
    radius = max(math.dist(c, mean) for c in centres)
    return 1.1 * radius if radius > 0 else 1.0


def perturb_pose(r, t, angle_range_deg, centre_shift, rng):
    """cam_from_world (R rows, t) turned by an angle uniform in `angle_range_deg` (degrees) about
    a random axis (R ← R_δ·R) and with its centre moved by `centre_shift` (scene units) in a
    random direction — the rule of glomesh's tests/train_run.rs::perturbed."""
    angle = math.radians(rng.uniform(*angle_range_deg))
    delta = axis_angle_to_rotation(random_unit(rng), angle)
    r_new = [[sum(delta[i][k] * r[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    d = random_unit(rng)
    c = [ci + centre_shift * di for ci, di in zip(centre_of(r, t), d)]
    t_new = [-sum(r_new[i][j] * c[j] for j in range(3)) for i in range(3)]
    return r_new, t_new


def perturb_poses(poses, angle_range_deg, centre_fraction, seed):
    """Every pose of `poses` ([(R rows, t)]) but the first (the gauge glomesh train fixes)
    perturbed by `perturb_pose`, the centre shift `centre_fraction` × `scene_extent` of the
    unperturbed centres. Returns the new list and the extent used."""
    extent = scene_extent([centre_of(r, t) for r, t in poses])
    rng = random.Random(seed)
    out = poses[:1] + [perturb_pose(r, t, angle_range_deg, centre_fraction * extent, rng)
                       for r, t in poses[1:]]
    return out, extent
