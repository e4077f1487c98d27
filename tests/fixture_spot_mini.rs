//! The spot-mini fixture is self-consistent: its COLMAP GT model reads, every view has its image,
//! mask and depth, the GT depth at interior pixels is the GT mesh's depth along the pixel's ray
//! (ray cast on parry3d's BVH), transforms.json holds the same poses, and `glomesh eval-mesh` of
//! the GT mesh against itself reports 0.

use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::io::colmap_model::read_model;
use glomesh::mesh::read_mesh;
use glomesh::mesh::spatial::SurfaceIndex;
use nalgebra::{Point3, Vector2};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/spot-mini")
}

/// Depth PNG units: z along the optical axis × 10000 (README).
const DEPTH_SCALE: f64 = 10_000.0;

#[test]
fn model_images_masks_and_depths_are_there() {
    let model = read_model(dir().join("sparse_gt")).unwrap();
    assert_eq!(model.images.len(), 24);
    assert_eq!(model.cameras.len(), 1);
    assert!(model.points.is_empty());
    for image in model.images.values() {
        for sub in ["images", "masks", "depth"] {
            let path = dir().join(sub).join(&image.name);
            let (w, h) = image::image_dimensions(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let cam = &model.cameras[&image.camera_id];
            assert_eq!(
                (w as u64, h as u64),
                (cam.width, cam.height),
                "{}",
                path.display()
            );
        }
        let mask = image::open(dir().join("masks").join(&image.name))
            .unwrap()
            .to_luma8();
        let depth = image::open(dir().join("depth").join(&image.name))
            .unwrap()
            .to_luma16();
        let object = mask.pixels().filter(|p| p[0] == 255).count();
        assert!(object > 5_000, "{}: {object} object pixels", image.name);
        let agree = mask
            .pixels()
            .zip(depth.pixels())
            .all(|(m, d)| (m[0] == 255) == (d[0] > 0));
        assert!(agree, "{}: mask and depth > 0 differ", image.name);
    }
}

/// Pixels whose 3×3 neighbourhood is all object with depths within 1% (away from silhouettes
/// and depth edges, where the pixel's centre ray and the rasterizer may pick different faces).
fn interior_pixels(depth: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>) -> Vec<(u32, u32)> {
    let (w, h) = depth.dimensions();
    let mut out = Vec::new();
    for row in (8..h - 8).step_by(37) {
        for col in (8..w - 8).step_by(41) {
            let around: Vec<f64> = (0..9)
                .map(|k| depth.get_pixel(col + k % 3 - 1, row + k / 3 - 1)[0] as f64)
                .collect();
            let (lo, hi) = around
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), &d| (l.min(d), h.max(d)));
            if lo > 0.0 && hi - lo < 0.01 * lo {
                out.push((col, row));
            }
        }
    }
    out
}

#[test]
fn gt_depth_is_the_gt_mesh_depth_along_each_pixel_ray() {
    let model = read_model(dir().join("sparse_gt")).unwrap();
    let mesh = read_mesh(dir().join("gt_mesh.obj")).unwrap();
    let index = SurfaceIndex::new(&mesh).unwrap();
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    for image in model.images.values() {
        let cam = &model.cameras[&image.camera_id];
        let depth = image::open(dir().join("depth").join(&image.name))
            .unwrap()
            .to_luma16();
        let world_from_cam = image.cam_from_world.inverse();
        let centre = world_from_cam * Point3::origin();
        let pixels = interior_pixels(&depth);
        assert!(
            pixels.len() >= 5,
            "{}: {} interior pixels",
            image.name,
            pixels.len()
        );
        for (col, row) in pixels {
            // Pixel (col, row) covers [col, col + 1) × [row, row + 1): its centre ray, scaled to
            // unit camera z so that the ray parameter is the depth.
            let n = cam.image_to_normalized(Vector2::new(col as f64 + 0.5, row as f64 + 0.5));
            let dir_world = world_from_cam.rotation * nalgebra::Vector3::new(n.x, n.y, 1.0);
            let z = index
                .cast_ray(centre.coords.into(), dir_world.into(), 100.0)
                .unwrap_or_else(|| panic!("{} ({col}, {row}): the ray misses", image.name));
            let stored = depth.get_pixel(col, row)[0] as f64 / DEPTH_SCALE;
            // Half a quantization step, and a little for the rasterizer's f32 arithmetic.
            let err = (z - stored).abs();
            assert!(
                err <= 0.5 / DEPTH_SCALE + 2e-5,
                "{} ({col}, {row}): ray {z}, depth {stored}",
                image.name
            );
            worst = worst.max(err);
            checked += 1;
        }
    }
    assert!(checked >= 24 * 5, "{checked}");
    eprintln!("{checked} pixels, worst |ray depth - stored| {worst:.2e}");
}

#[test]
fn transforms_json_holds_the_model_poses() {
    let model = read_model(dir().join("sparse_gt")).unwrap();
    let nerf =
        glomesh::io::nerf_transforms::read_nerf_transforms(dir().join("transforms.json")).unwrap();
    assert_eq!(nerf.len(), model.images.len());
    for (name, pose) in &nerf {
        let base = Path::new(name).file_name().unwrap().to_str().unwrap();
        let image = model
            .images
            .values()
            .find(|i| i.name == base)
            .unwrap_or_else(|| panic!("{name} not in sparse_gt"));
        let delta = pose.inverse() * image.cam_from_world;
        assert!(delta.translation.vector.norm() < 1e-9, "{name}");
        assert!(delta.rotation.angle() < 1e-9, "{name}");
    }
}

#[test]
fn eval_mesh_of_the_gt_mesh_against_itself_is_zero() {
    let gt = dir().join("gt_mesh.obj");
    let g = gt.to_str().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(["eval-mesh", g, "--gt", g, "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["chamfer"].as_f64().unwrap() < 1e-12, "{v}");
    assert!(
        v["accuracy"]["fraction_of_diagonal"]["max"]
            .as_f64()
            .unwrap()
            < 1e-12
    );
    assert!(
        v["completeness"]["fraction_of_diagonal"]["max"]
            .as_f64()
            .unwrap()
            < 1e-12
    );
    assert_eq!(v["fscore"], 1.0);
    assert_eq!(v["samples"], 100_000);
    let text = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(["eval-mesh", g, "--gt", g])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("chamfer       0.0000%"), "{text}");
}
