//! Bundle adjustment alone — [`glomesh::train::pre_bundle`], the stage a joint run starts with
//! (Ceres, a Cauchy round then Huber 1 px, first pose fixed, intrinsics fixed, rounds that drop observations above
//! the threshold) — of a model with tracks, e.g. `glomesh triangulate`'s output from perturbed
//! poses, against the ground truth: the sparse yardstick for joint training.
//! `cargo run --release --example ba_probe -- MODEL OUT_TXT_DIR THRESHOLD_PX ROUNDS GT`
//! (GT a COLMAP model or NeRF transforms JSON; ROUNDS 0: only compare MODEL's poses.)
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::io::colmap_model::{read_model, write_model, ModelFormat};
use glomesh::io::ground_truth::read_ground_truth;
use glomesh::train::pre_bundle::{bundle_adjust_model, PreBundleOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 6 {
        return Err("usage: ba_probe MODEL OUT_TXT_DIR THRESHOLD_PX ROUNDS GT".into());
    }
    let mut model = read_model(&args[1])?;
    let options = PreBundleOptions {
        max_reprojection_error_px: args[3].parse()?,
        rounds: args[4].parse()?,
        ..Default::default()
    };
    let report = bundle_adjust_model(&mut model, &options)?;
    for (k, round) in report.rounds.iter().enumerate() {
        println!(
            "round {k}: {} iterations, {} observations, error median {:.3} px, dropped {}",
            round.iterations, round.observations, round.median_error_px, round.dropped
        );
    }
    write_model(&args[2], &model, ModelFormat::Text)?;
    let gt = read_ground_truth(std::path::Path::new(&args[5]))?;
    let c = compare_poses(&gt, &model.named_poses(), &PoseMetricsOptions::default())?;
    let extent = glomesh::train::trainer::scene_extent(&gt.iter().map(|g| g.1).collect::<Vec<_>>());
    println!(
        "vs GT: rotation mean {:.3}° median {:.3}° max {:.3}°, ATE {:.5} ({:.3}% of extent \
         {extent:.4}), Sim(3) scale {:.4}",
        c.rotation_error_deg.mean,
        c.rotation_error_deg.median,
        c.rotation_error_deg.max,
        c.ate,
        100.0 * c.ate / extent,
        c.alignment_scale
    );
    Ok(())
}
