//! Speed/accuracy probe of the global mapper's solver settings on one database: each variant's
//! stage times, solver iterations, and its poses against the first variant's (or a NeRF ground
//! truth when given). `cargo run --release --example sfm_speed_probe -- DB [TRANSFORMS.json]`
use glomesh::bridge::solver::LinearSolver;
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::io::nerf_transforms::read_nerf_transforms;
use glomesh::sfm::{run_global_sfm, Progress, SfmOptions};
use nalgebra::Isometry3;

type Variant = (&'static str, Box<dyn Fn(&mut SfmOptions)>);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let db = ColmapDatabase::open(&args[1]).unwrap();
    let mut reference: Option<Vec<(String, Isometry3<f64>)>> =
        args.get(2).map(|p| read_nerf_transforms(p).unwrap());
    let only: Option<String> = std::env::var("PROBE_ONLY").ok();
    let variants: Vec<Variant> = vec![
        ("default", Box::new(|_| {})),
        (
            "old solver settings",
            Box::new(|o| {
                o.positioning.solver.function_tolerance = 1e-6;
                o.bundle_adjustment.solver.function_tolerance = 1e-6;
                o.dense_schur_max_images = 0;
                o.min_filtered_fraction_for_next_round = -1.0;
            }),
        ),
        (
            "GP sparse normal cholesky",
            Box::new(|o| o.positioning.solver.linear_solver = LinearSolver::SparseNormalCholesky),
        ),
        (
            "GP+BA sparse normal cholesky",
            Box::new(|o| {
                o.positioning.solver.linear_solver = LinearSolver::SparseNormalCholesky;
                o.dense_schur_max_images = 0;
                o.bundle_adjustment.solver.linear_solver = LinearSolver::SparseNormalCholesky;
            }),
        ),
        (
            "GP 50 it",
            Box::new(|o| o.positioning.solver.max_iterations = 50),
        ),
        (
            "GP 30 it",
            Box::new(|o| o.positioning.solver.max_iterations = 30),
        ),
        (
            "threads 2",
            Box::new(|o| {
                o.positioning.solver.num_threads = 2;
                o.bundle_adjustment.solver.num_threads = 2;
            }),
        ),
        (
            "BA dense schur",
            Box::new(|o| o.bundle_adjustment.solver.linear_solver = LinearSolver::DenseSchur),
        ),
        (
            "BA iterative schur",
            Box::new(|o| o.bundle_adjustment.solver.linear_solver = LinearSolver::IterativeSchur),
        ),
        (
            "GP iterative schur",
            Box::new(|o| o.positioning.solver.linear_solver = LinearSolver::IterativeSchur),
        ),
    ];
    for (label, f) in variants {
        if only
            .as_deref()
            .is_some_and(|o| !o.split(',').any(|x| x == label))
        {
            continue;
        }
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
        let est: Vec<(String, Isometry3<f64>)> = r
            .model
            .images
            .values()
            .map(|im| (im.name.clone(), im.cam_from_world))
            .collect();
        let against = match &reference {
            Some(reference) => match compare_poses(reference, &est, &PoseMetricsOptions::default())
            {
                Ok(c) => format!(
                    "rot mean {:.3} max {:.3} centre mean {:.4}",
                    c.rotation_error_deg.mean, c.rotation_error_deg.max, c.centre_error.mean
                ),
                Err(e) => format!("{e}"),
            },
            None => {
                reference = Some(est.clone());
                "reference".into()
            }
        };
        println!(
            "== {label}: {secs:.2}s {} images {} points {:.3}px; {against}; GP it {} BA it {:?}",
            est.len(),
            r.stats.points,
            r.stats.mean_reprojection_error_px,
            r.stats.positioning_iterations,
            r.stats.bundle_adjustment_iterations,
        );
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
