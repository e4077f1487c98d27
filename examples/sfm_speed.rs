//! Speed/accuracy sweep of the global mapper's options: runs `run_global_sfm` on each database
//! with each named variant and prints registered images, points, reprojection error, wall time,
//! Levenberg–Marquardt iterations per solve, and the rotation difference to the first variant's
//! model (or to REFERENCE: a NeRF transforms file or a COLMAP model directory).
//! `cargo run --release --example sfm_speed -- VARIANTS DB[:REFERENCE]...`
//! with VARIANTS a comma-separated list of the names below ("default" first for a reference).
use std::collections::BTreeMap;

use glomesh::bridge::bundle_adjustment::Gauge;
use glomesh::bridge::solver::{LinearSolver, Loss};
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::io::ground_truth::read_ground_truth;
use glomesh::sfm::{run_global_sfm, Progress, SfmOptions};
use nalgebra::Isometry3;

fn variant(name: &str, o: &mut SfmOptions) -> bool {
    for part in name.split('+') {
        match part {
            "default" => {}
            // The mapper as it was before issue 3's session 4 (commit c5f9501): no focal
            // calibration, random positioning start, monotone LM, one BA function tolerance.
            "before" => {
                o.focal_calibration.enabled = false;
                o.positioning_linear_start = false;
                o.drop_small_angle_points_before_bundle_adjustment = false;
                o.bundle_adjustment.solver.use_nonmonotonic_steps = false;
                o.early_round_function_tolerance = o.bundle_adjustment.solver.function_tolerance;
            }
            "staged" => o.staged_bundle_adjustment = true,
            "noreg" => o.registration.enabled = false,
            "noinc" => o.incremental.enabled = false,
            "inc" => o.incremental.always = true,
            "norerun" => o.focal_reruns = 0,
            "unstaged" => o.staged_bundle_adjustment = false,
            "track3" => o.bundle_adjustment_min_track_length = 3,
            "fixintr" => {
                o.bundle_adjustment.refine_focal = false;
                o.bundle_adjustment.refine_extra = false;
            }
            "snc" => {
                o.dense_schur_max_images = 0;
                o.bundle_adjustment.solver.linear_solver = LinearSolver::SparseNormalCholesky;
            }
            "sschur" => {
                o.dense_schur_max_images = 0;
                o.bundle_adjustment.solver.linear_solver = LinearSolver::SparseSchur;
            }
            "gpschur" => o.positioning.solver.linear_solver = LinearSolver::SparseSchur,
            "inner" => o.bundle_adjustment.solver.use_inner_iterations = true,
            "nonmono" => o.bundle_adjustment.solver.use_nonmonotonic_steps = true,
            "mono" => o.bundle_adjustment.solver.use_nonmonotonic_steps = false,
            "gpscaled" => o.linear_start_eliminates_scales = false,
            "gpinner" => o.positioning.solver.use_inner_iterations = true,
            "gpnonmono" => o.positioning.solver.use_nonmonotonic_steps = true,
            "gpcubic" => o.positioning.solver.bisection_line_search = false,
            "gpbisect" => o.positioning.solver.bisection_line_search = true,
            "gpscales" => o.positioning.eliminate_scales = false,
            "gpvarpro" => o.positioning.eliminate_scales = true,
            "track2" => o.bundle_adjustment_min_track_length = 2,
            "nocal" => o.focal_calibration.enabled = false,
            "random" => o.positioning_linear_start = false,
            "noangle" => o.drop_small_angle_points_before_bundle_adjustment = false,
            "nofocal" => o.bundle_adjustment.refine_focal = false,
            "noextra" => o.bundle_adjustment.refine_extra = false,
            "scalegauge" => o.bundle_adjustment.gauge = Gauge::FirstPoseAndScale,
            "freescale" => o.bundle_adjustment.gauge = Gauge::FirstPose,
            "trivial" => o.bundle_adjustment.loss = Loss::Trivial,
            "threads2" => {
                o.bundle_adjustment.solver.num_threads = 2;
                o.positioning.solver.num_threads = 2;
            }
            p if p.starts_with("incgrowth") => match p[9..].parse() {
                Ok(v) => o.incremental.growth_per_bundle_adjustment = v,
                Err(_) => return false,
            },
            p if p.starts_with("seedangle") => match p[9..].parse() {
                Ok(v) => o.incremental.min_seed_angle_deg = v,
                Err(_) => return false,
            },
            p if p.starts_with("rpmin") => match p[5..].parse() {
                Ok(n) => o.relative_pose.min_inliers = n,
                Err(_) => return false,
            },
            p if p.starts_with("rptrials") => match p[8..].parse() {
                Ok(n) => o.relative_pose.min_trials = n,
                Err(_) => return false,
            },
            p if p.starts_with("axis") => match p[4..].parse() {
                Ok(v) => o.focal_calibration.min_axis_offset = v,
                Err(_) => return false,
            },
            p if p.starts_with("calloss") => match p[7..].parse() {
                Ok(v) => o.focal_calibration.loss_scale = v,
                Err(_) => return false,
            },
            p if p.starts_with("early") => match p[5..].parse() {
                Ok(n) => o.early_round_max_iterations = n,
                Err(_) => return false,
            },
            p if p.starts_with("gpiter") => match p[6..].parse() {
                Ok(n) => o.positioning.solver.max_iterations = n,
                Err(_) => return false,
            },
            p if p.starts_with("gpftol") => match p[6..].parse() {
                Ok(v) => o.positioning.solver.function_tolerance = v,
                Err(_) => return false,
            },
            p if p.starts_with("eftol") => match p[5..].parse() {
                Ok(v) => o.early_round_function_tolerance = v,
                Err(_) => return false,
            },
            p if p.starts_with("ftol") => match p[4..].parse() {
                Ok(v) => o.bundle_adjustment.solver.function_tolerance = v,
                Err(_) => return false,
            },
            _ => return false,
        }
    }
    true
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: sfm_speed VARIANTS DB[:REFERENCE]...");
        std::process::exit(2);
    }
    let variants: Vec<&str> = args[1].split(',').collect();
    let repeats: usize = std::env::var("REPEATS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    for spec in &args[2..] {
        let (db_path, gt_path) = match spec.split_once(':') {
            Some((d, g)) => (d, Some(g)),
            None => (spec.as_str(), None),
        };
        let db = match ColmapDatabase::open(db_path) {
            Ok(db) => db,
            Err(e) => {
                eprintln!("{db_path}: {e}");
                continue;
            }
        };
        let gt = gt_path.map(|g| match read_ground_truth(std::path::Path::new(g)) {
            Ok(gt) => gt,
            Err(e) => {
                eprintln!("{g}: {e}");
                std::process::exit(1);
            }
        });
        println!("# {db_path}");
        let mut reference: Option<Vec<(String, Isometry3<f64>)>> = gt.clone();
        for name in &variants {
            let mut o = SfmOptions::default();
            if !variant(name, &mut o) {
                eprintln!("unknown variant {name}");
                continue;
            }
            let mut best = f64::INFINITY;
            let mut result = None;
            for _ in 0..repeats {
                let t = std::time::Instant::now();
                let r = run_global_sfm(&db, &o, Progress::Hidden);
                best = best.min(t.elapsed().as_secs_f64());
                result = Some(r);
            }
            let r = match result {
                Some(Ok(r)) => r,
                Some(Err(e)) => {
                    println!("{name}: {e}");
                    continue;
                }
                None => continue,
            };
            // SFM_SPEED_WRITE=DIR keeps each variant's model in DIR/VARIANT (binary).
            if let Ok(dir) = std::env::var("SFM_SPEED_WRITE") {
                let out = std::path::Path::new(&dir).join(name);
                let written = std::fs::create_dir_all(&out)
                    .map_err(|e| e.to_string())
                    .and_then(|_| {
                        glomesh::io::colmap_model::write_model(
                            &out,
                            &r.model,
                            glomesh::io::colmap_model::ModelFormat::Binary,
                        )
                        .map_err(|e| e.to_string())
                    });
                if let Err(e) = written {
                    eprintln!("{}: {e}", out.display());
                }
            }
            let est = r.model.named_poses();
            let rot = match &reference {
                Some(reference) => {
                    match compare_poses(reference, &est, &PoseMetricsOptions::default()) {
                        Ok(c) => format!(
                            "rot vs ref mean {:.3} max {:.3} (n {})",
                            c.rotation_error_deg.mean, c.rotation_error_deg.max, c.matched_images
                        ),
                        Err(e) => format!("rot vs ref: {e}"),
                    }
                }
                None => {
                    reference = Some(est.clone());
                    "reference".to_string()
                }
            };
            let stages: BTreeMap<&str, f64> = r
                .stats
                .stage_seconds
                .iter()
                .map(|s| (s.stage, (s.seconds * 1000.0).round() / 1000.0))
                .collect();
            println!(
                "{name:28} {:.3}s {} img {} pts {:.3}px {rot} gp {} ba {:?}\n    {stages:?}",
                best,
                r.stats.registered_images,
                r.stats.points,
                r.stats.mean_reprojection_error_px,
                r.stats.positioning_iterations,
                r.stats.bundle_adjustment_iterations,
            );
        }
    }
}
