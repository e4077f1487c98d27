//! The joint training loop end to end on lund-mini at 64×48 (downscale 8): resume equivalence,
//! bad input, NaN detection, joint BA against its ablations, and `--merge-tracks`.

use std::path::{Path, PathBuf};

use glomesh::gpu::GpuContext;
use glomesh::io::colmap_model::{read_model, write_model, ModelFormat, SparseModel};
use glomesh::train::checkpoint;
use glomesh::train::joint_ba::TrackObservations;
use glomesh::train::run::{
    initial_gaussians, run_training, scaled_model, TrainReport, TrainRun, TrainRunError,
};
use glomesh::train::trainer::{scene_extent, TrainOptions, Trainer, TrainingError};
use glomesh::train::views::{load_views, pinhole_model, ViewOptions};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

const DOWNSCALE: u32 = 8;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn base_run(output: &Path, steps: u32) -> TrainRun {
    TrainRun {
        model: fixture().join("sparse/0"),
        images: fixture().join("images"),
        output: output.to_path_buf(),
        options: TrainOptions {
            steps,
            seed: 7,
            checkpoint_every: 0,
            ..Default::default()
        },
        views: ViewOptions {
            downscale: DOWNSCALE,
            ..Default::default()
        },
        init: Default::default(),
        resume: false,
        ground_truth: None,
        progress: false,
    }
}

fn ckpt_of(run: &TrainRun) -> checkpoint::Checkpoint {
    checkpoint::load(&run.output.join("checkpoints/latest.ckpt")).expect("checkpoint loads")
}

fn max_pose_difference(a: &[Isometry3<f64>], b: &[Isometry3<f64>]) -> (f64, f64) {
    a.iter().zip(b).fold((0.0, 0.0), |(r, t), (p, q)| {
        let d = p * q.inverse();
        (
            r.max(d.rotation.angle()),
            t.max(d.translation.vector.norm()),
        )
    })
}

/// N steps uninterrupted (twice, for the spread of GPU float atomics) against N/2 + resume to N.
/// MCMC refines at steps 3, 6, 9, 12, 15, so the resumed half crosses relocations (MCMC RNG)
/// and the SH degree schedule (one degree up every 8 steps) crosses the checkpoint too.
#[test]
fn resume_matches_uninterrupted_run() {
    let ctx = GpuContext::new().expect("GPU");
    let dir = tempfile::tempdir().unwrap();
    let n = 16;
    let configure = |run: &mut TrainRun| {
        run.options.mcmc.refine_start = 2;
        run.options.mcmc.refine_every = 3;
        run.options.sh_degree_interval = 8;
    };
    let mut reports: Vec<(TrainReport, checkpoint::Checkpoint)> = Vec::new();
    for name in ["a", "b"] {
        let mut run = base_run(&dir.path().join(name), n);
        configure(&mut run);
        let report = run_training(&ctx, &run).expect("uninterrupted run");
        reports.push((report, ckpt_of(&run)));
    }
    let mut run = base_run(&dir.path().join("resumed"), n / 2);
    configure(&mut run);
    run_training(&ctx, &run).expect("first half");
    assert_eq!(ckpt_of(&run).step, u64::from(n / 2));
    run.options.steps = n;
    run.resume = true;
    let resumed = run_training(&ctx, &run).expect("resumed half");
    assert_eq!(resumed.resumed_from_step, Some(n / 2));
    assert_eq!(resumed.steps, n);
    let resumed_ckpt = ckpt_of(&run);

    let (a, ca) = &reports[0];
    let (b, cb) = &reports[1];
    let spread = (a.held_out.mean_psnr - b.held_out.mean_psnr).abs();
    let gap = (a.held_out.mean_psnr - resumed.held_out.mean_psnr).abs();
    let (spread_r, spread_t) = max_pose_difference(&ca.cam_from_world, &cb.cam_from_world);
    let (gap_r, gap_t) = max_pose_difference(&ca.cam_from_world, &resumed_ckpt.cam_from_world);
    eprintln!(
        "PSNR a {:.6} b {:.6} resumed {:.6}; spread {spread:.2e} dB, resume gap {gap:.2e} dB; \
         poses: spread {spread_r:.2e} rad {spread_t:.2e}, gap {gap_r:.2e} rad {gap_t:.2e}; \
         Gaussians {} {} {}",
        a.held_out.mean_psnr,
        b.held_out.mean_psnr,
        resumed.held_out.mean_psnr,
        a.num_gaussians,
        b.num_gaussians,
        resumed.num_gaussians
    );
    assert_eq!(a.num_gaussians, resumed.num_gaussians);
    // The integer state is exact: the MCMC stream position (two refinements before the
    // checkpoint, three after), the Adam step counters and the frozen poses.
    assert_eq!(ca.rng, resumed_ckpt.rng);
    assert_eq!(ca.groups_adam_step, resumed_ckpt.groups_adam_step);
    assert_eq!(ca.pose_adam.step, resumed_ckpt.pose_adam.step);
    assert_eq!(ca.point_adam.step, resumed_ckpt.point_adam.step);
    assert_eq!(ca.pose_frozen, resumed_ckpt.pose_frozen);
    // Measured on lavapipe (16 steps, 382 → 477 Gaussians), session 4's renderer, three runs:
    // two uninterrupted runs differ by 3e-4–1e-3 dB held-out PSNR and ≤ 1.4e-7 rad / 1.4e-8 units
    // in the poses (float atomics in the backward, amplified by five refinements); the resumed
    // run differs from the first by ≤ 3.6e-4 dB and ≤ 1.1e-7 rad. With session 5's rasterizers
    // (32 pixels per invocation, other summation orders) and the bundle adjustment before
    // training, six runs: spread 2.4e-7–7.2e-7 rad, resume gap 1.9e-7–1.3e-6 rad. Not restoring
    // the MCMC RNG (a mutation tried once) gives 0.56 dB and 7.2e-6 rad. A clean-clone CI run
    // (2026-12-25) had two uninterrupted runs 2.77e-6 rad apart and the resumed one 3.92e-6
    // rad from the first: the poses' bound is 3e-6 rad / units or three times this run's own
    // spread, whichever is larger; the PSNR bound, 0.02 dB, still catches the RNG mutation.
    assert!(gap <= 0.02, "held-out PSNR gap {gap} dB after resume");
    let (bound_r, bound_t) = (3e-6f64.max(3.0 * spread_r), 3e-6f64.max(3.0 * spread_t));
    assert!(
        gap_r <= bound_r && gap_t <= bound_t,
        "poses differ after resume: {gap_r} rad {gap_t} (bounds {bound_r:.2e}, {bound_t:.2e})"
    );
    assert_eq!(ca.sh_degree, resumed_ckpt.sh_degree);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn expect_error(ctx: &GpuContext, run: &TrainRun, needle: &str) -> String {
    let sentinel = run.output.join("metrics.json");
    std::fs::create_dir_all(&run.output).unwrap();
    std::fs::write(&sentinel, b"previous good output").unwrap();
    let error = match run_training(ctx, run) {
        Ok(_) => panic!("expected an error containing {needle:?}"),
        Err(e) => e.to_string(),
    };
    assert!(error.contains(needle), "{error:?} lacks {needle:?}");
    assert_eq!(std::fs::read(&sentinel).unwrap(), b"previous good output");
    assert!(!run.output.join("splats.ply").exists());
    error
}

#[test]
fn bad_input_is_a_clear_error_and_overwrites_nothing() {
    let ctx = GpuContext::new().expect("GPU");
    let dir = tempfile::tempdir().unwrap();
    let model = read_model(fixture().join("sparse/0")).unwrap();

    // No 3D points.
    let mut empty = model.clone();
    empty.points.clear();
    for image in empty.images.values_mut() {
        for p in &mut image.points2d {
            p.point3d_id = None;
        }
    }
    let empty_dir = dir.path().join("empty_model");
    write_model(&empty_dir, &empty, ModelFormat::Binary).unwrap();
    let mut run = base_run(&dir.path().join("out_empty"), 2);
    run.model = empty_dir;
    // Poses and no points: the run starts from random Gaussians in the cameras' shared view.
    let report = run_training(&ctx, &run).expect("a model with poses and no points trains");
    assert!(
        report.num_gaussians >= 1000,
        "{} Gaussians",
        report.num_gaussians
    );

    // An image missing on disk.
    let missing = dir.path().join("images_missing");
    copy_dir(&fixture().join("images"), &missing);
    let name = model.images.values().nth(3).unwrap().name.clone();
    std::fs::remove_file(missing.join(&name)).unwrap();
    let mut run = base_run(&dir.path().join("out_missing"), 2);
    run.images = missing.clone();
    let error = expect_error(&ctx, &run, &name);
    eprintln!("missing image: {error}");

    // An image whose size disagrees with its camera.
    let resized = dir.path().join("images_resized");
    copy_dir(&fixture().join("images"), &resized);
    let img = image::open(resized.join(&name)).unwrap();
    img.resize_exact(256, 192, image::imageops::FilterType::Triangle)
        .save(resized.join(&name))
        .unwrap();
    let mut run = base_run(&dir.path().join("out_resized"), 2);
    run.images = resized;
    let error = expect_error(&ctx, &run, "256x192");
    assert!(
        error.contains(&name) && error.contains("512x384"),
        "{error}"
    );

    // --resume without a checkpoint.
    let mut run = base_run(&dir.path().join("out_resume"), 2);
    run.resume = true;
    let error = expect_error(&ctx, &run, "--resume: no checkpoint");
    assert!(matches!(
        run_training(&ctx, &run),
        Err(TrainRunError::NoCheckpoint(_))
    ));
    eprintln!("resume: {error}");

    // The CLI: one `error: …` line naming the missing file, non-zero exit, no panic.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(["train", "--model"])
        .arg(fixture().join("sparse/0"))
        .arg("--images")
        .arg(&missing)
        .arg("--output")
        .arg(dir.path().join("out_cli"))
        .args(["--steps", "2", "--downscale", "8"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    // The Vulkan loader may warn about XDG_RUNTIME_DIR on this machine; that is not ours.
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.contains("XDG_RUNTIME_DIR"))
        .collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains(&name),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Views, tracks and Gaussians of lund-mini at the test resolution, as `run_training` builds them.
fn lund_mini_inputs(
    model: &SparseModel,
) -> (
    Vec<glomesh::train::views::TrainingView>,
    TrackObservations,
    glomesh::splat::Gaussians,
) {
    let model = pinhole_model(model);
    let options = ViewOptions {
        downscale: DOWNSCALE,
        ..Default::default()
    };
    let views = load_views(&model, &fixture().join("images"), &options).unwrap();
    let tracks = TrackObservations::from_model(&scaled_model(&model, DOWNSCALE)).unwrap();
    let gaussians = initial_gaussians(&model, &Default::default()).unwrap();
    (views, tracks, gaussians)
}

/// Runs `trainer` until it fails (at most to step 10).
fn run_until_error(trainer: &mut Trainer<'_>) -> TrainingError {
    loop {
        match trainer.step() {
            Ok(()) => assert!(trainer.state.step < 10, "NaN never detected"),
            Err(e) => break e,
        }
    }
}

/// Two ways a NaN appears: in a log-scale (the MCMC scale regularizer's gradient turns NaN and
/// Adam's non-finite flags catch it at once), and in an SH coefficient above the degree in use
/// (no gradient at all: the renderer never reads it, so only the periodic scene scan finds it).
/// Either way the error names the step, the group and the Gaussian, a checkpoint is refused,
/// and the last good one still loads.
#[test]
fn nan_parameter_stops_training_and_keeps_the_last_good_checkpoint() {
    let ctx = GpuContext::new().expect("GPU");
    let dir = tempfile::tempdir().unwrap();
    let model = read_model(fixture().join("sparse/0")).unwrap();
    let (views, tracks, gaussians) = lund_mini_inputs(&model);
    let options = TrainOptions {
        steps: 10,
        finite_check_every: 2,
        ..Default::default()
    };
    let sh_stride = glomesh::splat::gpu::layout::SH_STRIDE;
    for (group, gaussian, element) in [("log_scales", 5, 1), ("sh", 7, 20)] {
        let stride = if group == "sh" { sh_stride } else { 3 };
        let mut trainer = Trainer::new(
            &ctx,
            options.clone(),
            views.clone(),
            tracks.clone(),
            &gaussians,
        )
        .unwrap();
        let path = dir.path().join(format!("{group}.ckpt"));
        for _ in 0..3 {
            trainer.step().unwrap();
        }
        trainer.save_checkpoint(&path).unwrap();
        assert!(trainer.set_parameter(group, stride * gaussian + element, f32::NAN));
        let error = run_until_error(&mut trainer);
        let message = error.to_string();
        eprintln!("{group}: {message}");
        match error {
            TrainingError::NonFinite {
                step,
                group: g,
                gaussian: i,
                ..
            } if group == "log_scales" => {
                assert_eq!((step, g, i as usize), (4, group, gaussian));
            }
            TrainingError::NonFiniteParameter {
                step,
                group: g,
                gaussian: i,
                ..
            } if group == "sh" => {
                assert_eq!((step, g, i as usize), (4, group, gaussian));
            }
            other => panic!("unexpected error for {group}: {other}"),
        }
        assert!(
            message.contains("step 4") && message.contains(group),
            "{message}"
        );
        assert!(message.contains("last good checkpoint"), "{message}");
        // Saving now is refused and leaves the good checkpoint in place.
        assert!(matches!(
            trainer.save_checkpoint(&path),
            Err(TrainingError::NonFiniteParameter { .. })
        ));
        let good = checkpoint::load(&path).unwrap();
        assert_eq!(good.step, 3);
        assert!(good
            .groups
            .iter()
            .all(|g| g.values.iter().all(|v| v.is_finite())));
    }
}

/// `--merge-tracks`: after every step the track points equal the means of their Gaussians, and
/// they move (L_BA and the photometric loss both act on them).
/// `PoseAdamOptions::start_step`: poses stay bit-identical up to that step (the track points
/// move meanwhile), and follow their gradients after it.
#[test]
fn poses_start_moving_after_the_start_step() {
    let ctx = GpuContext::new().expect("GPU");
    let model = read_model(fixture().join("sparse/0")).unwrap();
    let (views, tracks, gaussians) = lund_mini_inputs(&model);
    let initial_points = tracks.initial_points_world.clone();
    let mut options = TrainOptions {
        steps: 8,
        ..Default::default()
    };
    options.pose.start_step = 4;
    let mut trainer = Trainer::new(&ctx, options, views, tracks, &gaussians).unwrap();
    let initial_poses = trainer.state.cam_from_world.clone();
    for _ in 0..4 {
        trainer.step().unwrap();
    }
    assert_eq!(trainer.state.cam_from_world, initial_poses);
    assert_ne!(trainer.state.points_world, initial_points);
    trainer.step().unwrap();
    let moved = trainer
        .state
        .cam_from_world
        .iter()
        .zip(&initial_poses)
        .skip(1)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        moved,
        initial_poses.len() - 1,
        "every pose but the gauge moves"
    );
    assert_eq!(trainer.state.cam_from_world[0], initial_poses[0]);
}

#[test]
fn merged_tracks_are_the_gaussian_means() {
    let ctx = GpuContext::new().expect("GPU");
    let model = read_model(fixture().join("sparse/0")).unwrap();
    let (views, tracks, gaussians) = lund_mini_inputs(&model);
    let initial = tracks.initial_points_world.clone();
    let options = TrainOptions {
        steps: 6,
        merge_tracks: true,
        ..Default::default()
    };
    let mut trainer = Trainer::new(&ctx, options, views, tracks, &gaussians).unwrap();
    for _ in 0..6 {
        trainer.step().unwrap();
    }
    let scene = trainer.gaussians().unwrap();
    let mut moved: f64 = 0.0;
    for (k, x) in trainer.state.points_world.iter().enumerate() {
        let mean = scene.means[k];
        let d = (x - mean).norm();
        assert!(
            d <= 1e-6 * (1.0 + x.norm()),
            "track {k}: {x:?} vs mean {mean:?}"
        );
        moved = moved.max((x - initial[k]).norm());
    }
    eprintln!("merged: max track-point motion {moved:.3e}");
    assert!(moved > 0.0);

    // Control: kept apart (the default), the track points do not follow the means.
    let (views, tracks, gaussians) = lund_mini_inputs(&model);
    let options = TrainOptions {
        steps: 6,
        ..Default::default()
    };
    let mut trainer = Trainer::new(&ctx, options, views, tracks, &gaussians).unwrap();
    for _ in 0..6 {
        trainer.step().unwrap();
    }
    let scene = trainer.gaussians().unwrap();
    let apart = trainer
        .state
        .points_world
        .iter()
        .zip(&scene.means)
        .map(|(x, m)| (x - m).norm())
        .fold(0.0, f64::max);
    eprintln!("separate: max |X_k − mean_k| {apart:.3e}");
    assert!(apart > 1e-3);
}

/// The model (made pinhole) with every keypoint of a track replaced by the exact projection of
/// its 3D point, observations nearer than 0.5 units or outside the image dropped, and points
/// seen fewer than twice removed. lund-mini's own keypoints are not at a BA optimum of its poses
/// (mean Huber loss 5.8 px² at downscale 8, points at depth 2e-4), so BA on them would pull the
/// poses elsewhere; with exact tracks the model's poses are THE optimum (loss 2e-29).
fn consistent(model: &SparseModel) -> SparseModel {
    let mut out = glomesh::train::views::pinhole_model(model);
    let mut keep: std::collections::BTreeMap<
        glomesh::ids::Point3DId,
        Vec<(glomesh::ids::ImageId, u32)>,
    > = Default::default();
    let points = out.points.clone();
    for image in out.images.values_mut() {
        let camera = &out.cameras[&image.camera_id];
        let (fx, fy, cx, cy) = (
            camera.params[0],
            camera.params[1],
            camera.params[2],
            camera.params[3],
        );
        for (i, p) in image.points2d.iter_mut().enumerate() {
            let Some(id) = p.point3d_id else { continue };
            let x = image.cam_from_world * nalgebra::Point3::from(points[&id].xyz);
            let xy = nalgebra::Vector2::new(fx * x.x / x.z + cx, fy * x.y / x.z + cy);
            if x.z > 0.5
                && xy.x > 0.0
                && xy.y > 0.0
                && xy.x < camera.width as f64
                && xy.y < camera.height as f64
            {
                p.xy = xy;
                keep.entry(id).or_default().push((image.id, i as u32));
            } else {
                p.point3d_id = None;
            }
        }
    }
    for image in out.images.values_mut() {
        for p in &mut image.points2d {
            if p.point3d_id
                .is_some_and(|id| keep.get(&id).map_or(0, |t| t.len()) < 2)
            {
                p.point3d_id = None;
            }
        }
    }
    out.points
        .retain(|id, _| keep.get(id).map_or(0, |t| t.len()) >= 2);
    for (id, point) in out.points.iter_mut() {
        point.track = keep[id].clone();
    }
    out
}

/// `model` with `fraction` of its tracked keypoints moved 10–30 px (mislocated features, as a
/// real matcher leaves in its tracks).
fn displaced(model: &SparseModel, fraction: f64, seed: u64) -> SparseModel {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = model.clone();
    for image in out.images.values_mut() {
        for p in image.points2d.iter_mut().filter(|p| p.point3d_id.is_some()) {
            if rng.gen_bool(fraction) {
                let (r, a) = (
                    rng.gen_range(10.0..30.0),
                    rng.gen_range(0.0..std::f64::consts::TAU),
                );
                p.xy += nalgebra::Vector2::new(r * f64::cos(a), r * f64::sin(a));
            }
        }
    }
    out
}

/// The model with every pose but the first perturbed by 1–2° about a random axis and its centre
/// moved by 2% of the scene extent in a random direction.
fn perturbed(model: &SparseModel, seed: u64) -> SparseModel {
    let poses: Vec<Isometry3<f64>> = model.images.values().map(|i| i.cam_from_world).collect();
    let extent = scene_extent(&poses);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = model.clone();
    for image in out.images.values_mut().skip(1) {
        let axis = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0f64),
        )
        .normalize();
        let angle = rng.gen_range(1.0..2.0f64).to_radians();
        let dir = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0f64),
        )
        .normalize();
        let pose = image.cam_from_world;
        let centre = pose.inverse().translation.vector + dir * 0.02 * extent;
        let rotation = UnitQuaternion::from_scaled_axis(axis * angle) * pose.rotation;
        image.cam_from_world =
            Isometry3::from_parts(Translation3::from(-(rotation * centre)), rotation);
    }
    out
}

/// The CI-size acceptance of issue 6: lund-mini's tracks made exact ([`consistent`]), then 5% of
/// the keypoints displaced 10–30 px ([`displaced`]), every pose but the first
/// perturbed by 1–2° and 2% of the scene, 80 steps at 64×48 with the default options; joint
/// training (which starts with the Ceres bundle adjustment and its 4 px filtering,
/// `train::pre_bundle`) ends below 0.2° mean rotation error and an ATE of 0.5% of the scene
/// extent, better than `--no-joint-ba` and `--freeze-poses` on the same seed.
#[test]
fn joint_ba_beats_both_ablations_on_perturbed_poses() {
    let ctx = GpuContext::new().expect("GPU");
    let dir = tempfile::tempdir().unwrap();
    let model = consistent(&read_model(fixture().join("sparse/0")).unwrap());
    let poses: Vec<Isometry3<f64>> = model.images.values().map(|i| i.cam_from_world).collect();
    let extent = scene_extent(&poses);
    let noisy_dir = dir.path().join("perturbed");
    let start = perturbed(&displaced(&model, 0.05, 11), 3);
    write_model(&noisy_dir, &start, ModelFormat::Binary).unwrap();
    let steps = 80;
    let mut results = Vec::new();
    for variant in ["joint", "no-joint-ba", "freeze-poses"] {
        let mut run = base_run(&dir.path().join(variant), steps);
        run.model = noisy_dir.clone();
        run.ground_truth = Some(fixture().join("sparse/0"));
        match variant {
            "no-joint-ba" => run.options.joint_ba_enabled = false,
            "freeze-poses" => run.options.pose.freeze_all = true,
            _ => {}
        }
        let start = std::time::Instant::now();
        let report = run_training(&ctx, &run).unwrap();
        let poses = report.poses_vs_ground_truth.clone().unwrap();
        if variant == "joint" {
            let pre = report
                .pre_bundle
                .as_ref()
                .expect("joint runs bundle-adjust first");
            eprintln!(
                "  before training: {:?} {pre:?}",
                report
                    .poses_vs_ground_truth_at_start
                    .as_ref()
                    .unwrap()
                    .rotation_error_deg
            );
            assert!(pre.rounds[0].dropped > 0, "{pre:?}");
        } else {
            assert!(report.pre_bundle.is_none());
        }
        eprintln!(
            "{variant}: rotation error mean {:.4}° max {:.4}°, ATE {:.5} ({:.3}% of extent \
             {extent:.3}), PSNR {:.3} dB, {:.1} s",
            poses.rotation_error_deg.mean,
            poses.rotation_error_deg.max,
            poses.ate,
            100.0 * poses.ate / extent,
            report.held_out.mean_psnr,
            start.elapsed().as_secs_f64()
        );
        results.push(poses);
    }
    let (joint, rest) = results.split_first().unwrap();
    for other in rest {
        assert!(joint.rotation_error_deg.mean < other.rotation_error_deg.mean);
        assert!(joint.ate < other.ate);
    }
    // Issue 6's thresholds. Measured on lavapipe: the bundle adjustment drops the 46 displaced
    // observations (7 points lose their track) and ends 0.017° from the truth; joint training
    // ends at 0.010° mean (0.019° max) / ATE 0.001% of the extent; `--no-joint-ba` 1.985° /
    // 1.80% and `--freeze-poses` 1.986° / 1.80% (the default pose rates, 1e-5, barely move a
    // pose in 80 steps). No keypoint noise on top: with only 820 observations in 12 images, 0.5
    // px of noise alone puts this scene's BA optimum 1.18° from the true poses (measured), so
    // the thresholds would test the fixture, not the pipeline.
    assert!(
        joint.rotation_error_deg.mean < 0.2,
        "{:?}",
        joint.rotation_error_deg
    );
    assert!(
        joint.ate < 0.005 * extent,
        "ATE {} = {:.3}% of the extent",
        joint.ate,
        100.0 * joint.ate / extent
    );
}
