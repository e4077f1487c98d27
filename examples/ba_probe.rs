//! Bundle adjustment alone (Ceres, Huber 1 px, first pose fixed, intrinsics fixed) of a model
//! with tracks, e.g. `glomesh triangulate`'s output from perturbed poses: how close pure BA gets
//! to the truth, the yardstick for joint training. Rounds of BA, then drop observations above
//! the threshold (px), as the mapper does.
//! `cargo run --release --example ba_probe -- MODEL OUT_TXT_DIR THRESHOLD_PX ROUNDS GT.json`
//! (ROUNDS 0: only compare MODEL's poses with the ground truth.)
use glomesh::bridge::bundle_adjustment::{bundle_adjust, BundleAdjustmentOptions, Observation};
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::io::colmap_model::{read_model, write_model, ModelFormat};
use glomesh::io::nerf_transforms::read_nerf_transforms;
use nalgebra::Point3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 6 {
        return Err("usage: ba_probe MODEL OUT_TXT_DIR THRESHOLD_PX ROUNDS GT.json".into());
    }
    let mut model = read_model(&args[1])?;
    let threshold: f64 = args[3].parse()?;
    let rounds: usize = args[4].parse()?;
    let mut cameras: Vec<_> = model.cameras.values().cloned().collect();
    let camera_index: std::collections::HashMap<_, _> = model
        .cameras
        .keys()
        .enumerate()
        .map(|(i, id)| (*id, i))
        .collect();
    let ids: Vec<_> = model.images.keys().copied().collect();
    let slot: std::collections::HashMap<_, _> =
        ids.iter().enumerate().map(|(i, id)| (*id, i)).collect();
    let image_camera: Vec<usize> = model
        .images
        .values()
        .map(|i| camera_index[&i.camera_id])
        .collect();
    let mut poses: Vec<_> = model.images.values().map(|i| i.cam_from_world).collect();
    let mut points: Vec<_> = model.points.values().map(|p| p.xyz).collect();
    let mut tracks: Vec<Vec<(usize, u32)>> = model
        .points
        .values()
        .map(|p| p.track.iter().map(|&(id, k)| (slot[&id], k)).collect())
        .collect();
    let options = BundleAdjustmentOptions {
        refine_focal: false,
        refine_extra: false,
        ..Default::default()
    };
    for round in 0..rounds {
        let mut observations = Vec::new();
        for (p, track) in tracks.iter().enumerate() {
            if track.len() < 2 {
                continue;
            }
            for &(image, k) in track {
                observations.push(Observation {
                    image,
                    point: p,
                    pixel: model.images[&ids[image]].points2d[k as usize].xy,
                });
            }
        }
        let summary = bundle_adjust(
            &mut cameras,
            &image_camera,
            &mut poses,
            &mut points,
            &observations,
            &options,
        )?;
        let mut dropped = 0;
        let mut errors = Vec::new();
        for (p, track) in tracks.iter_mut().enumerate() {
            track.retain(|&(image, k)| {
                let camera = &cameras[image_camera[image]];
                let error = camera
                    .project((poses[image] * Point3::from(points[p])).coords)
                    .map_or(f64::INFINITY, |x| {
                        (x - model.images[&ids[image]].points2d[k as usize].xy).norm()
                    });
                errors.push(error.min(1e3));
                let keep = error <= threshold;
                dropped += usize::from(!keep);
                keep
            });
        }
        errors.sort_by(f64::total_cmp);
        if errors.is_empty() {
            return Err("no observations left".into());
        }
        println!(
            "round {round}: {} iterations, {} observations, error median {:.3} p90 {:.3} px, dropped {dropped}",
            summary.iterations,
            observations.len(),
            errors[errors.len() / 2],
            errors[errors.len() * 9 / 10]
        );
    }
    for (image, pose) in model.images.values_mut().zip(&poses) {
        image.cam_from_world = *pose;
    }
    for (point, xyz) in model.points.values_mut().zip(&points) {
        point.xyz = *xyz;
    }
    write_model(&args[2], &model, ModelFormat::Text)?;
    let gt = read_nerf_transforms(&args[5])?;
    let estimate: Vec<_> = model
        .images
        .values()
        .map(|i| (i.name.clone(), i.cam_from_world))
        .collect();
    let c = compare_poses(&gt, &estimate, &PoseMetricsOptions::default())?;
    let extent = glomesh::train::trainer::scene_extent(&gt.iter().map(|g| g.1).collect::<Vec<_>>());
    println!(
        "vs GT: rotation mean {:.3}° median {:.3}° max {:.3}°, ATE {:.5} ({:.3}% of extent {extent:.4})",
        c.rotation_error_deg.mean,
        c.rotation_error_deg.median,
        c.rotation_error_deg.max,
        c.ate,
        100.0 * c.ate / extent
    );
    Ok(())
}
