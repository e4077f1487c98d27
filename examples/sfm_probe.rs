//! Stage-by-stage probe of the global mapper against reference poses (a NeRF transforms file or a
//! COLMAP model):
//! relative poses, rotation averaging, and the whole mapper with variants of its options.
//! `cargo run --release --example sfm_probe -- DB TRANSFORMS.json|MODEL_DIR`
use std::collections::BTreeMap;

use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::io::ground_truth::read_ground_truth;
use glomesh::sfm::relative_pose::{estimate_relative_poses, RelativePoseOptions};
use glomesh::sfm::rotation_averaging::{
    average_rotations, RelativeRotation, RotationAveragingOptions,
};
use glomesh::sfm::view_graph::load_view_graph;
use glomesh::sfm::{run_global_sfm, Progress, SfmOptions};
use nalgebra::{Isometry3, Vector3};

type Variant = (&'static str, Box<dyn Fn(&mut SfmOptions)>);

fn stats(name: &str, v: &mut [f64]) {
    if v.is_empty() {
        println!("{name}: none");
        return;
    }
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "{name}: n {} mean {:.3} median {:.3} p90 {:.3} max {:.3}",
        v.len(),
        mean,
        v[v.len() / 2],
        v[v.len() * 9 / 10],
        v[v.len() - 1]
    );
}

/// Pairwise relative-rotation errors (deg) of `est` against `gt` over all pairs.
fn pairwise(est: &[(String, Isometry3<f64>)], gt: &BTreeMap<String, Isometry3<f64>>) -> Vec<f64> {
    let mut out = Vec::new();
    for a in 0..est.len() {
        for b in a + 1..est.len() {
            let (Some(ga), Some(gb)) = (gt.get(&est[a].0), gt.get(&est[b].0)) else {
                continue;
            };
            let r_est = est[b].1.rotation * est[a].1.rotation.inverse();
            let r_gt = gb.rotation * ga.rotation.inverse();
            out.push(r_est.angle_to(&r_gt).to_degrees());
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let db = ColmapDatabase::open(&args[1]).unwrap();
    let gt_list = read_ground_truth(std::path::Path::new(&args[2])).unwrap();
    let gt: BTreeMap<String, Isometry3<f64>> = gt_list.iter().cloned().collect();
    let input = load_view_graph(&db).unwrap();
    let name = |i: usize| input.images[i].name.clone();
    let cameras: Vec<_> = input
        .image_camera
        .iter()
        .map(|&c| &input.cameras[c])
        .collect();
    println!("camera params {:?}", input.cameras[0].params);
    let t = std::time::Instant::now();
    let estimates = estimate_relative_poses(
        &cameras,
        &input.keypoints,
        &input.pairs,
        &RelativePoseOptions::default(),
    );
    println!("relative poses {:.3}s", t.elapsed().as_secs_f64());
    let (mut rot, mut dir) = (Vec::new(), Vec::new());
    let mut axis_sum = Vector3::zeros();
    let mut edges = Vec::new();
    for e in estimates.iter().flatten() {
        let gi = gt[&name(e.i)];
        let gj = gt[&name(e.j)];
        let rel = gj * gi.inverse();
        let err = e.cam_j_from_cam_i.rotation * rel.rotation.inverse();
        rot.push(err.angle().to_degrees());
        axis_sum += err.scaled_axis().abs();
        let d = e
            .cam_j_from_cam_i
            .translation
            .vector
            .angle(&rel.translation.vector)
            .to_degrees();
        dir.push(d);
        if std::env::var("PROBE_VERBOSE").is_ok() {
            println!(
                "pair {} {} inl {} ratio {:.2} rot {:.3} dir {:.3} gt-angle {:.1}",
                name(e.i),
                name(e.j),
                e.inlier_matches.len(),
                e.inlier_ratio,
                err.angle().to_degrees(),
                d,
                rel.rotation.angle().to_degrees()
            );
        }
        edges.push(RelativeRotation {
            i: e.i,
            j: e.j,
            cam_j_from_cam_i: e.cam_j_from_cam_i.rotation,
            weight: e.inlier_matches.len() as f64,
        });
    }
    if std::env::var("PROBE_PAIRS").is_ok() {
        use glomesh::geometry::essential::{essential_from_pose, squared_sampson_error};
        use glomesh::geometry::Correspondence;
        for (pair, est) in input.pairs.iter().zip(&estimates) {
            let gi = gt[&name(pair.i)];
            let gj = gt[&name(pair.j)];
            let rel = gj * gi.inverse();
            let rel_unit = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::from(rel.translation.vector.normalize()),
                rel.rotation,
            );
            let (ci, cj) = (cameras[pair.i], cameras[pair.j]);
            let thr = 0.5 * (1.0 / ci.mean_focal() + 1.0 / cj.mean_focal());
            let corr: Vec<Correspondence> = pair
                .matches
                .iter()
                .map(|&(a, b)| Correspondence {
                    x1: ci.image_to_normalized(input.keypoints[pair.i][a as usize]),
                    x2: cj.image_to_normalized(input.keypoints[pair.j][b as usize]),
                })
                .collect();
            let count = |pose: &Isometry3<f64>| {
                let e = essential_from_pose(pose);
                corr.iter()
                    .filter(|c| squared_sampson_error(&e, c) <= thr * thr)
                    .count()
            };
            let gt_inl = count(&rel_unit);
            let (est_inl, err) = match est {
                Ok(p) => (
                    count(&p.cam_j_from_cam_i) as i64,
                    format!(
                        "{:.2}",
                        (p.cam_j_from_cam_i.rotation * rel.rotation.inverse())
                            .angle()
                            .to_degrees()
                    ),
                ),
                Err(r) => (-1, format!("{r:?}")),
            };
            println!(
                "P {} {} matches {} gt-sampson-inliers {} est-sampson-inliers {} est {}",
                name(pair.i),
                name(pair.j),
                pair.matches.len(),
                gt_inl,
                est_inl,
                err
            );
        }
    }
    println!(
        "mean |error axis| (cam j frame) {:.4?}",
        axis_sum / rot.len() as f64
    );
    stats("relative rotation error deg", &mut rot);
    stats("relative direction error deg", &mut dir);

    let ra = average_rotations(
        input.images.len(),
        &edges,
        &RotationAveragingOptions::default(),
    )
    .unwrap();
    let ra_poses: Vec<(String, Isometry3<f64>)> = ra
        .cams_from_world
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.map(|r| (name(i), Isometry3::from_parts(Default::default(), r))))
        .collect();
    println!("rotation averaging: {} images", ra_poses.len());
    if std::env::var("PROBE_VERBOSE").is_ok() {
        for (k, e) in edges.iter().enumerate() {
            let gi = gt[&name(e.i)];
            let gj = gt[&name(e.j)];
            let rel = gj.rotation * gi.rotation.inverse();
            println!(
                "edge {} {} w {} kept {} residual {:.2} err-vs-gt {:.2}",
                name(e.i),
                name(e.j),
                e.weight,
                ra.edge_kept[k],
                ra.edge_error_deg[k],
                e.cam_j_from_cam_i.angle_to(&rel).to_degrees()
            );
        }
    }
    stats(
        "rotation averaging pairwise error deg",
        &mut pairwise(&ra_poses, &gt),
    );

    let variants: Vec<Variant> = vec![
        ("default", Box::new(|_o: &mut SfmOptions| {})),
        (
            "positioning only",
            Box::new(|o: &mut SfmOptions| {
                o.bundle_adjustment_rounds = 0;
                o.retriangulate = false;
            }),
        ),
        (
            "one BA round",
            Box::new(|o: &mut SfmOptions| {
                o.bundle_adjustment_rounds = 1;
                o.retriangulate = false;
            }),
        ),
        (
            "tight BA",
            Box::new(|o: &mut SfmOptions| {
                let s = &mut o.bundle_adjustment.solver;
                s.function_tolerance = 1e-12;
                s.parameter_tolerance = 1e-12;
                s.gradient_tolerance = 1e-14;
                s.max_iterations = 2000;
            }),
        ),
        (
            "fixed focal",
            Box::new(|o: &mut SfmOptions| o.bundle_adjustment.refine_focal = false),
        ),
    ];
    for (label, f) in variants {
        let mut o = SfmOptions::default();
        f(&mut o);
        let t = std::time::Instant::now();
        let r = match run_global_sfm(&db, &o, Progress::Hidden) {
            Ok(r) => r,
            Err(e) => {
                println!("{label}: {e}");
                continue;
            }
        };
        let secs = t.elapsed().as_secs_f64();
        let est = r.model.named_poses();
        let cmp = compare_poses(&gt_list, &est, &PoseMetricsOptions::default()).unwrap();
        println!(
            "== {label}: {secs:.2}s {} images {} points {:.3}px, rot mean {:.3} max {:.3}, centre mean {:.3}, cams {:?}",
            est.len(),
            r.stats.points,
            r.stats.mean_reprojection_error_px,
            cmp.rotation_error_deg.mean,
            cmp.rotation_error_deg.max,
            cmp.centre_error.mean,
            r.model.cameras.values().map(|c| c.params.clone()).collect::<Vec<_>>()
        );
        stats("   pairwise rotation error deg", &mut pairwise(&est, &gt));
        // Per-image rotation error axis in the camera frame after the Sim(3) alignment of the
        // centres: R_err = R_est_aligned · R_gtᵀ expressed as a rotation vector.
        if let Ok((sim3, _)) = glomesh::geometry::robust_umeyama(
            &est.iter()
                .map(|(_, p)| glomesh::geometry::centre(p))
                .collect::<Vec<_>>(),
            &est.iter()
                .map(|(n, _)| glomesh::geometry::centre(&gt[n]))
                .collect::<Vec<_>>(),
            true,
            0.5,
            0,
        ) {
            let mut mean_axis = Vector3::zeros();
            for (n, p) in &est {
                let aligned = glomesh::eval::pose::transform_pose(&sim3, p);
                let err = aligned.rotation * gt[n].rotation.inverse();
                // In camera coordinates (cam_from_world frame): the axis as seen by the camera.
                let axis = err.scaled_axis().map(f64::to_degrees);
                let dc = glomesh::geometry::centre(&aligned) - glomesh::geometry::centre(&gt[n]);
                let dc_cam = gt[n].rotation * dc;
                mean_axis += axis.abs();
                if std::env::var("PROBE_VERBOSE").is_ok() {
                    println!(
                        "   {n}: err axis(cam) {:.2?} centre err(cam) {:.3?}",
                        axis, dc_cam
                    );
                }
            }
            println!("   mean |axis| deg {:.3?}", mean_axis / est.len() as f64);
        }
        println!(
            "   stages {:?}",
            r.stats
                .stage_seconds
                .iter()
                .map(|s| (s.stage, (s.seconds * 1000.0).round() / 1000.0))
                .collect::<Vec<_>>()
        );
    }
}
