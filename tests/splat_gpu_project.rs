//! GPU projection kernels (forward and backward) against the f64 reference, on lavapipe.
//!
//! Every scene is rounded to f32 first (`SceneArrays` round trip), so the reference sees exactly
//! the parameters the GPU sees; the remaining differences are f32 arithmetic (and the f32
//! rounding of the pose's rotation matrix).
//!
//! Tolerances (forward, per field, `|gpu − ref| ≤ rel·|ref| + abs`):
//! - mean2d: rel 1e-5, abs 3e-6·f/z px: x_cam = W μ + t in f32 is off by ~1e-7·(|μ| + |t|)
//!   (≤ 2e-6 for these scenes, |μ| ≲ 12), which moves the 2D mean by that times f/z.
//! - depth rel 1e-5 + 1e-5; opacity rel 1e-4 + 1e-7; colour rel 1e-4 + 1e-5; normal 1e-5 abs;
//!   extent rel 1e-4 + 1e-5 px; conic 1e-4 of its largest entry (the rasterizer uses dᵀQd, so
//!   the error that matters is relative to the matrix, not to a near-zero off-diagonal).
//!   The tests print the largest error/tolerance ratio per field (run with `--nocapture`).
//! - Culled sets identical except Gaussians within a margin of a cut: |z − near| ≤ 1e-5 or
//!   |2 ln(o/α_min)| ≤ 1e-4 (m² bound at 0); normals compared up to sign where
//!   |n·x_cam| ≤ 1e-5 |x_cam| (the facing rule's cut).
//!
//! Backward: ‖g_gpu − g_ref‖ / ‖g_ref‖ per parameter group and for ρ and φ of the pose, < 1e-4.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::splat::gpu::layout::{proj_grad, ProjectedGpu, SceneArrays, SH_STRIDE};
use glomesh::splat::gpu::project::{
    project_backward_on_gpu, project_on_gpu, sh_split_granularity, ProjectKernels, POSE_GRAD_LEN,
};
use glomesh::splat::gpu::SplatGpuError;
use glomesh::splat::reference::project::{
    project_all, project_backward, project_gaussian, PoseGradAccum, Projected, ProjectedGrads,
};
use glomesh::splat::reference::{Pinhole, RenderError, RenderOptions};
use glomesh::splat::sh::num_coeffs;
use glomesh::splat::Gaussians;
use nalgebra::{Isometry3, Matrix2, Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

fn camera() -> Pinhole {
    Pinhole {
        fx: 400.0,
        fy: 380.0,
        cx: 160.5,
        cy: 120.25,
        width: 320,
        height: 240,
    }
}

fn pose() -> Isometry3<f64> {
    Isometry3::new(Vector3::new(0.3, -0.2, 0.5), Vector3::new(0.1, -0.2, 0.05))
}

/// The scene as the GPU sees it (f32), widened back to f64.
fn rounded(g: &Gaussians) -> Gaussians {
    SceneArrays::from_gaussians(g).to_gaussians(g.sh_degree)
}

/// Gaussians around and in front of the camera: ~10% behind it or nearly at it, some outside
/// the image, scales from 0.7 px to ~100 px with a third of them flat (one axis 20–400× shorter),
/// random unnormalized rotations, opacities on both sides of α_min, colours that clamp at 0.
/// SH coefficients are filled up to `coeff_degree` (which may exceed the degree in use).
fn random_scene(rng: &mut ChaCha8Rng, n: usize, degree: usize, coeff_degree: usize) -> Gaussians {
    let world_from_cam = pose().inverse();
    let mut g = Gaussians::empty(degree);
    for _ in 0..n {
        let z: f64 = rng.gen_range(-1.0..10.0);
        let zz = z.abs().max(0.3);
        let mean_cam = Point3::new(
            rng.gen_range(-0.6..0.6) * zz,
            rng.gen_range(-0.5..0.5) * zz,
            z,
        );
        let mean = (world_from_cam * mean_cam).coords;
        let mut log_scale = Vector3::new(
            rng.gen_range(-5.0..-0.5),
            rng.gen_range(-5.0..-0.5),
            rng.gen_range(-5.0..-0.5),
        );
        if rng.gen_bool(0.33) {
            let axis = rng.gen_range(0..3);
            log_scale[axis] -= rng.gen_range(3.0..6.0);
        }
        let scale = rng.gen_range(0.5..2.0);
        let q = [0; 4].map(|_| rng.gen_range(-1.0..1.0) * scale);
        let mut sh = [[0.0; 3]; 16];
        for (k, coeff) in sh.iter_mut().enumerate().take(num_coeffs(coeff_degree)) {
            let amp = if k == 0 { 1.5 } else { 0.3 };
            *coeff = [0; 3].map(|_| rng.gen_range(-amp..amp));
        }
        g.push(mean, log_scale, q, rng.gen_range(-7.0..5.0), sh);
    }
    rounded(&g)
}

/// The reference projection of every Gaussian (None = culled), with its bounding extents.
fn reference_records(
    g: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> Vec<Option<(Projected, Vector2<f64>)>> {
    let mut out = vec![None; g.len()];
    for p in project_all(g, cam_from_world, cam, opts) {
        if let Some(extent) = p.bounding_half_extents(opts) {
            let i = p.index;
            out[i] = Some((p, extent));
        }
    }
    out
}

/// True when Gaussian `i` sits within the margin of a culling cut (module docs).
fn near_a_cut(
    g: &Gaussians,
    i: usize,
    cam_from_world: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> bool {
    let z = (cam_from_world * Point3::from(g.means[i])).z;
    if (z - opts.near).abs() <= 1e-5 {
        return true;
    }
    project_gaussian(g, i, cam_from_world, cam, opts)
        .is_some_and(|p| (2.0 * (p.opacity / opts.alpha_min).ln()).abs() <= 1e-4)
}

/// Largest observed error of each field, relative to its tolerance scale (for the report).
#[derive(Debug, Default)]
struct ForwardStats {
    compared: usize,
    culled: usize,
    margin: usize,
    max_err: [f64; 7],
}

const FIELDS: [&str; 7] = [
    "mean2d",
    "depth",
    "opacity",
    "conic",
    "color",
    "normal",
    "extent and m2_max",
];

fn check_close(
    stats: &mut ForwardStats,
    field: usize,
    i: usize,
    gpu: f32,
    reference: f64,
    rel: f64,
    abs: f64,
) {
    let err = (gpu as f64 - reference).abs();
    let tol = rel * reference.abs() + abs;
    stats.max_err[field] = stats.max_err[field].max(err / tol);
    assert!(
        err <= tol,
        "Gaussian {i}: {} gpu {gpu} ref {reference} (err {err:e}, tol {tol:e})",
        FIELDS[field]
    );
}

fn check_record(
    stats: &mut ForwardStats,
    i: usize,
    gpu: &ProjectedGpu,
    p: &Projected,
    extent: &Vector2<f64>,
    cam: &Pinhole,
) {
    // x_cam = W μ + t in f32 is off by ~1e-7·(|μ| + |t|) ≤ 2e-6 here; the 2D mean moves by that
    // times f/z.
    let z = p.mean_cam.z;
    for a in 0..2 {
        let f = if a == 0 { cam.fx } else { cam.fy };
        check_close(stats, 0, i, gpu.mean2d[a], p.mean2d[a], 1e-5, 3e-6 * f / z);
    }
    check_close(stats, 1, i, gpu.depth, z, 1e-5, 1e-5);
    check_close(stats, 2, i, gpu.opacity, p.opacity, 1e-4, 1e-7);
    let conic_ref = [p.conic[(0, 0)], p.conic[(0, 1)], p.conic[(1, 1)]];
    let conic_scale = conic_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, &r) in conic_ref.iter().enumerate() {
        check_close(stats, 3, i, gpu.conic[k], r, 0.0, 1e-4 * conic_scale);
    }
    for c in 0..3 {
        check_close(stats, 4, i, gpu.color[c], p.color[c], 1e-4, 1e-5);
    }
    let tangent = p.normal.dot(&p.mean_cam).abs() <= 1e-5 * p.mean_cam.norm();
    let flip = if tangent && (gpu.normal[0] as f64) * p.normal.x < 0.0 {
        -1.0
    } else {
        1.0
    };
    for c in 0..3 {
        check_close(stats, 5, i, gpu.normal[c], flip * p.normal[c], 0.0, 1e-5);
    }
    for a in 0..2 {
        check_close(stats, 6, i, gpu.extent[a], extent[a], 1e-4, 1e-5);
    }
    // extent.x = sqrt(m2_max Σ2D₀₀), so this is the reference's m2_max.
    let m2_max = extent.x * extent.x / p.cov2d[(0, 0)];
    check_close(stats, 6, i, gpu.m2_max, m2_max, 1e-4, 1e-5);
    let padding = [gpu._pad0, gpu._pad1, gpu._pad2, gpu._pad3];
    assert!(padding.iter().all(|&v| v == 0.0), "Gaussian {i}: padding");
}

/// Compares every GPU record with the reference; returns the error statistics.
fn compare_forward(
    gpu: &[ProjectedGpu],
    g: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> ForwardStats {
    assert_eq!(gpu.len(), g.len());
    let reference = reference_records(g, cam_from_world, cam, opts);
    let mut stats = ForwardStats::default();
    for (i, (record, expected)) in gpu.iter().zip(&reference).enumerate() {
        let fields = [
            &record.mean2d[..],
            &[record.depth, record.opacity],
            &record.conic,
            &record.color,
            &record.normal,
            &record.extent,
        ];
        assert!(
            fields.iter().all(|f| f.iter().all(|v| v.is_finite())),
            "Gaussian {i}: non-finite record {record:?}"
        );
        match (expected, record.is_culled()) {
            (None, true) => {
                assert_eq!(
                    *record,
                    ProjectedGpu::default(),
                    "Gaussian {i}: culled not zero"
                );
                stats.culled += 1;
            }
            (Some((p, extent)), false) => {
                check_record(&mut stats, i, record, p, extent, cam);
                stats.compared += 1;
            }
            _ if near_a_cut(g, i, cam_from_world, cam, opts) => stats.margin += 1,
            _ => panic!(
                "Gaussian {i}: gpu culled {} but reference {:?}",
                record.is_culled(),
                expected
            ),
        }
    }
    stats
}

fn option_sets() -> Vec<(&'static str, RenderOptions)> {
    vec![
        ("default", RenderOptions::default()),
        (
            "antialiased",
            RenderOptions {
                antialiased: true,
                ..Default::default()
            },
        ),
    ]
}

/// The defaults plus one set where every option differs (near plane, blur, α rules, 2σ cutoff).
fn random_option_sets() -> Vec<(&'static str, RenderOptions)> {
    let mut sets = option_sets();
    sets.push((
        "non-default",
        RenderOptions {
            near: 0.8,
            eps2d: 0.1,
            antialiased: true,
            alpha_min: 0.0,
            alpha_max: 0.999,
            max_mahalanobis_sq: 4.0,
            ..Default::default()
        },
    ));
    sets
}

#[test]
fn forward_matches_reference_on_random_scenes() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let cam = camera();
    let cam_from_world = pose();
    for degree in 0..=3 {
        for (name, opts) in random_option_sets() {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + degree as u64);
            let g = random_scene(&mut rng, 300, degree, degree);
            let gpu = kernels
                .project(&ctx, &g, &cam_from_world, &cam, &opts)
                .expect("projection");
            let stats = compare_forward(&gpu, &g, &cam_from_world, &cam, &opts);
            eprintln!("degree {degree} {name}: {stats:?} (max err / tol, fields {FIELDS:?})");
            assert!(stats.compared > 100 && stats.culled > 20, "{stats:?}");
        }
    }
}

/// SH above the degree in use (`max_sh_degree` below the scene's) is neither read for the
/// colour nor checked for finiteness.
#[test]
fn forward_uses_only_the_sh_degree_in_use() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let (cam, cam_from_world) = (camera(), pose());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut g = random_scene(&mut rng, 200, 3, 3);
    g.sh[0][9][1] = f64::NAN;
    for max_sh_degree in 0..=2 {
        let opts = RenderOptions {
            max_sh_degree,
            ..Default::default()
        };
        let gpu = kernels
            .project(&ctx, &g, &cam_from_world, &cam, &opts)
            .unwrap();
        let stats = compare_forward(&gpu, &g, &cam_from_world, &cam, &opts);
        assert!(stats.compared > 80, "{stats:?}");
    }
}

/// Gaussians that each hit one culling or precision edge, amid ordinary ones.
fn edge_case_scene() -> (Gaussians, Vec<(&'static str, usize)>) {
    let world_from_cam = pose().inverse();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut g = random_scene(&mut rng, 40, 3, 3);
    let mut names = Vec::new();
    let at = |x: f64, y: f64, z: f64| (world_from_cam * Point3::new(x, y, z)).coords;
    let q = [0.9, 0.3, -0.2, 0.1];
    let ls = Vector3::new(-2.0, -2.5, -3.0);
    let mut sh = [[0.1; 3]; 16];
    sh[0] = [0.5, -0.2, 0.3];
    let mut push = |g: &mut Gaussians, name, mean, log_scale, quat, logit| {
        names.push((name, g.len()));
        g.push(mean, log_scale, quat, logit, sh);
    };
    push(&mut g, "behind", at(0.1, 0.0, -2.0), ls, q, 2.0);
    push(&mut g, "at camera centre", at(0.0, 0.0, 0.0), ls, q, 2.0);
    push(&mut g, "inside near", at(0.0, 0.0, 0.005), ls, q, 2.0);
    push(&mut g, "close", at(0.001, 0.002, 0.02), ls, q, 2.0);
    push(
        &mut g,
        "zero quaternion",
        at(0.0, 0.0, 3.0),
        ls,
        [0.0; 4],
        2.0,
    );
    push(
        &mut g,
        "huge quaternion",
        at(0.2, 0.1, 3.0),
        ls,
        [1e30, -2e30, 5e29, 1e29],
        2.0,
    );
    push(
        &mut g,
        "tiny quaternion",
        at(0.2, 0.1, 3.0),
        ls,
        [1e-30, -2e-30, 5e-29, 1e-29],
        2.0,
    );
    let huge = Vector3::repeat(30.0);
    push(&mut g, "huge", at(0.3, -0.2, 5.0), huge, q, 1.0);
    push(
        &mut g,
        "huge disk",
        at(0.3, -0.2, 5.0),
        Vector3::new(30.0, 30.0, -30.0),
        q,
        1.0,
    );
    // (A needle of log-scales (30, −30, −30) is left out: det Σ2D ≈ 3e29 next to a·c ≈ 1e60
    // is below the f64 reference's own rounding of a·c − b².)
    push(
        &mut g,
        "needle",
        at(0.3, -0.2, 5.0),
        Vector3::new(3.0, -6.0, -6.0),
        q,
        1.0,
    );
    push(
        &mut g,
        "tiny",
        at(0.3, -0.2, 5.0),
        Vector3::repeat(-30.0),
        q,
        3.0,
    );
    push(&mut g, "opaque", at(-0.3, 0.2, 4.0), ls, q, 100.0);
    push(&mut g, "transparent", at(-0.3, 0.2, 4.0), ls, q, -100.0);
    push(
        &mut g,
        "far",
        at(1e4, -2e4, 1e6),
        Vector3::repeat(8.0),
        q,
        1.0,
    );
    // Edge-on disk, rolled in the image: its normal (local z, camera (cos, sin, 0)·) is
    // perpendicular to the ray and its ellipse is diagonal, the case where a·c − b² cancels.
    let edge_on_world = {
        use nalgebra::UnitQuaternion;
        let q_cam = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let q = pose().rotation.inverse() * q_cam;
        [q.w, q.i, q.j, q.k]
    };
    push(
        &mut g,
        "edge-on disk",
        at(0.0, 0.0, 2.0),
        Vector3::new(-0.5, -0.7, -9.0),
        edge_on_world,
        1.0,
    );
    for (field, bad) in [("NaN", f64::NAN), ("Inf", f64::INFINITY)] {
        let base = at(0.0, 0.1, 3.0);
        let mut mean = base;
        mean.x = bad;
        names.push((
            if field == "NaN" {
                "NaN mean"
            } else {
                "Inf mean"
            },
            g.len(),
        ));
        g.push(mean, ls, q, 2.0, sh);
        let mut s = ls;
        s.y = bad;
        names.push((
            if field == "NaN" {
                "NaN log-scale"
            } else {
                "Inf log-scale"
            },
            g.len(),
        ));
        g.push(base, s, q, 2.0, sh);
        let mut qq = q;
        qq[2] = bad;
        names.push((
            if field == "NaN" {
                "NaN quaternion"
            } else {
                "Inf quaternion"
            },
            g.len(),
        ));
        g.push(base, ls, qq, 2.0, sh);
        names.push((
            if field == "NaN" {
                "NaN opacity"
            } else {
                "Inf opacity"
            },
            g.len(),
        ));
        g.push(base, ls, q, bad, sh);
        let mut bad_sh = sh;
        bad_sh[0][1] = bad;
        names.push((
            if field == "NaN" {
                "NaN SH DC"
            } else {
                "Inf SH DC"
            },
            g.len(),
        ));
        g.push(base, ls, q, 2.0, bad_sh);
        let mut bad_sh = sh;
        bad_sh[15][2] = bad;
        names.push((
            if field == "NaN" {
                "NaN SH 15"
            } else {
                "Inf SH 15"
            },
            g.len(),
        ));
        g.push(base, ls, q, 2.0, bad_sh);
    }
    (rounded(&g), names)
}

#[test]
fn forward_edge_cases_match_reference() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let (cam, cam_from_world) = (camera(), pose());
    let (g, names) = edge_case_scene();
    let culled_everywhere = [
        "behind",
        "at camera centre",
        "inside near",
        "zero quaternion",
        "transparent",
        "NaN mean",
        "NaN log-scale",
        "NaN quaternion",
        "NaN opacity",
        "NaN SH DC",
        "NaN SH 15",
        "Inf mean",
        "Inf log-scale",
        "Inf quaternion",
        "Inf opacity",
        "Inf SH DC",
        "Inf SH 15",
    ];
    let kept_everywhere = [
        "close",
        "huge quaternion",
        "tiny quaternion",
        "huge",
        "huge disk",
        "needle",
        "opaque",
        "far",
        "edge-on disk",
    ];
    for (name, opts) in option_sets() {
        let gpu = kernels
            .project(&ctx, &g, &cam_from_world, &cam, &opts)
            .unwrap();
        let stats = compare_forward(&gpu, &g, &cam_from_world, &cam, &opts);
        eprintln!("edge cases {name}: {stats:?}");
        assert_eq!(stats.margin, 0);
        for &(case, i) in &names {
            if culled_everywhere.contains(&case) {
                assert!(gpu[i].is_culled(), "{name}: {case} not culled");
            }
            if kept_everywhere.contains(&case) {
                assert!(!gpu[i].is_culled(), "{name}: {case} culled");
            }
        }
        // A tiny Gaussian keeps its eps2d blur, unless the compensation takes its opacity.
        let tiny = names.iter().find(|(n, _)| *n == "tiny").unwrap().1;
        assert_eq!(gpu[tiny].is_culled(), opts.antialiased, "{name}: tiny");
    }
}

/// Log-scales beyond f32's range (e^60 squared overflows) are culled on the GPU, without NaNs.
#[test]
fn forward_culls_f32_overflow() {
    let ctx = context();
    let mut g = Gaussians::empty(0);
    let mean = (pose().inverse() * Point3::new(0.0, 0.0, 4.0)).coords;
    g.push(
        mean,
        Vector3::repeat(60.0),
        [1.0, 0.0, 0.0, 0.0],
        1.0,
        [[0.2; 3]; 16],
    );
    g.push(
        mean,
        Vector3::repeat(-1.0),
        [1.0, 0.0, 0.0, 0.0],
        1.0,
        [[0.2; 3]; 16],
    );
    let gpu = project_on_gpu(&ctx, &g, &pose(), &camera(), &RenderOptions::default()).unwrap();
    assert_eq!(gpu[0], ProjectedGpu::default());
    assert!(!gpu[1].is_culled());
}

#[test]
fn empty_scene_and_bad_inputs() {
    let ctx = context();
    let g = Gaussians::empty(3);
    let opts = RenderOptions::default();
    let gpu = project_on_gpu(&ctx, &g, &pose(), &camera(), &opts).unwrap();
    assert!(gpu.is_empty());
    let (grads, pose_grad) =
        project_backward_on_gpu(&ctx, &g, &pose(), &camera(), &opts, &[]).unwrap();
    assert_eq!(grads, SceneArrays::default());
    assert_eq!(pose_grad, [0.0; POSE_GRAD_LEN]);

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let g = random_scene(&mut rng, 3, 0, 0);
    let short = vec![0.0; 3 * proj_grad::STRIDE - 1];
    let err = project_backward_on_gpu(&ctx, &g, &pose(), &camera(), &opts, &short).unwrap_err();
    assert!(matches!(
        err,
        SplatGpuError::ProjectedGradsLength {
            got: 47,
            expected: 48,
            ..
        }
    ));
    let mut bad_pose = pose();
    bad_pose.translation.vector.x = f64::NAN;
    let err = project_on_gpu(&ctx, &g, &bad_pose, &camera(), &opts).unwrap_err();
    assert!(
        matches!(err, SplatGpuError::Input(RenderError::Pose)),
        "{err}"
    );
    let mut bad_cam = camera();
    bad_cam.fx = 0.0;
    let err = project_on_gpu(&ctx, &g, &pose(), &bad_cam, &opts).unwrap_err();
    assert!(
        matches!(err, SplatGpuError::Input(RenderError::Intrinsics { .. })),
        "{err}"
    );
}

/// Random cotangents for every Gaussian (culled ones too: the GPU must ignore them), zero for
/// Gaussians near a cut. Conic cotangents are scaled by the Gaussian's 2D variance, as the
/// rasterizer's `−½ d dᵀ ∂L/∂power` would be, so that no Gaussian size dominates.
fn random_cotangents(
    rng: &mut ChaCha8Rng,
    g: &Gaussians,
    reference: &[Option<(Projected, Vector2<f64>)>],
    cam_from_world: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> Vec<f32> {
    let mut flat = vec![0.0f32; g.len() * proj_grad::STRIDE];
    for (i, record) in flat.chunks_mut(proj_grad::STRIDE).enumerate() {
        if near_a_cut(g, i, cam_from_world, cam, opts) {
            continue;
        }
        let variance = reference[i]
            .as_ref()
            .map_or(1.0, |(p, _)| 0.5 * (p.cov2d[(0, 0)] + p.cov2d[(1, 1)]));
        for (k, v) in record.iter_mut().enumerate().take(13) {
            let conic = (proj_grad::CONIC_A..=proj_grad::CONIC_C).contains(&k);
            let scale = if conic { variance } else { 1.0 };
            *v = (rng.gen_range(-1.0..1.0) * scale) as f32;
        }
    }
    flat
}

fn projected_grads_of(flat: &[f32], i: usize) -> ProjectedGrads {
    let r = |k: usize| flat[i * proj_grad::STRIDE + k] as f64;
    let b = r(proj_grad::CONIC_B);
    ProjectedGrads {
        mean2d: Vector2::new(r(proj_grad::MEAN2D_X), r(proj_grad::MEAN2D_Y)),
        // Any full matrix with G₀₁ + G₁₀ = b; the reference depends on its symmetric part only.
        conic: Matrix2::new(
            r(proj_grad::CONIC_A),
            0.3 * b,
            0.7 * b,
            r(proj_grad::CONIC_C),
        ),
        opacity: r(proj_grad::OPACITY),
        color: [0, 1, 2].map(|c| r(proj_grad::COLOR + c)),
        normal: Vector3::new(
            r(proj_grad::NORMAL),
            r(proj_grad::NORMAL + 1),
            r(proj_grad::NORMAL + 2),
        ),
        depth: r(proj_grad::DEPTH),
    }
}

/// The reference gradients in the flat GPU layout, summed as `render_backward` sums them over
/// the Gaussians that reach a pixel (extents `Some`), and the pose tangent.
fn reference_backward(
    g: &Gaussians,
    reference: &[Option<(Projected, Vector2<f64>)>],
    flat: &[f32],
    cam_from_world: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> ([Vec<f64>; 5], [f64; 6]) {
    let n = g.len();
    let mut out = [
        vec![0.0; 3 * n],
        vec![0.0; 3 * n],
        vec![0.0; 4 * n],
        vec![0.0; n],
        vec![0.0; SH_STRIDE * n],
    ];
    let mut pose = PoseGradAccum::default();
    for (i, record) in reference.iter().enumerate() {
        let Some((p, _)) = record else { continue };
        let pg = projected_grads_of(flat, i);
        let gg = project_backward(g, p, &pg, cam_from_world, cam, opts, &mut pose);
        out[0][3 * i..3 * i + 3].copy_from_slice(gg.mean.as_slice());
        out[1][3 * i..3 * i + 3].copy_from_slice(gg.log_scale.as_slice());
        out[2][4 * i..4 * i + 4].copy_from_slice(&gg.quat);
        out[3][i] = gg.opacity_logit;
        for k in 0..16 {
            for c in 0..3 {
                out[4][SH_STRIDE * i + 3 * k + c] = gg.sh[k][c];
            }
        }
    }
    (out, pose.to_tangent(cam_from_world))
}

fn rel_err(gpu: &[f32], reference: &[f64]) -> f64 {
    assert_eq!(gpu.len(), reference.len());
    let diff: f64 = gpu
        .iter()
        .zip(reference)
        .map(|(&a, &b)| (a as f64 - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let scale: f64 = reference.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(scale > 0.0, "reference gradient is zero");
    diff / scale
}

fn format_errs(errs: &[f64; 7]) -> String {
    let names = [
        "means",
        "log_scales",
        "quats",
        "opacity",
        "sh",
        "rho",
        "phi",
    ];
    let parts: Vec<String> = names
        .iter()
        .zip(errs)
        .map(|(n, e)| format!("{n} {e:.1e}"))
        .collect();
    format!("relative errors: {}", parts.join(", "))
}

const GROUPS: [&str; 5] = ["means", "log_scales", "quats", "opacity_logits", "sh"];

/// Runs one backward comparison; returns the relative errors of the 5 groups, ρ and φ.
fn check_backward(
    kernels: &ProjectKernels,
    ctx: &GpuContext,
    g: &Gaussians,
    opts: &RenderOptions,
    seed: u64,
    tolerance: f64,
) -> [f64; 7] {
    let (cam, cam_from_world) = (camera(), pose());
    let reference = reference_records(g, &cam_from_world, &cam, opts);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let flat = random_cotangents(&mut rng, g, &reference, &cam_from_world, &cam, opts);
    let (gpu, gpu_pose) = kernels
        .project_backward(ctx, g, &cam_from_world, &cam, opts, &flat)
        .expect("backward");
    let (expected, expected_pose) =
        reference_backward(g, &reference, &flat, &cam_from_world, &cam, opts);
    let groups = [
        &gpu.means,
        &gpu.log_scales,
        &gpu.quats,
        &gpu.opacity_logits,
        &gpu.sh,
    ];
    let mut errs = [0.0; 7];
    for (k, (got, want)) in groups.iter().zip(&expected).enumerate() {
        assert!(
            got.iter().all(|v| v.is_finite()),
            "{}: non-finite",
            GROUPS[k]
        );
        // Culled Gaussians and SH above the degree in use get exact zeros.
        for (j, (&a, &b)) in got.iter().zip(want).enumerate() {
            assert!(
                b != 0.0 || a == 0.0,
                "{}[{j}] = {a}, reference 0",
                GROUPS[k]
            );
        }
        errs[k] = rel_err(got, want);
    }
    errs[5] = rel_err(&gpu_pose[..3], &expected_pose[..3]);
    errs[6] = rel_err(&gpu_pose[3..], &expected_pose[3..]);
    for (k, &e) in errs.iter().enumerate() {
        let name = [
            "means",
            "log_scales",
            "quats",
            "opacity",
            "sh",
            "rho",
            "phi",
        ][k];
        assert!(
            e < tolerance,
            "{name}: relative error {e:e} (errors {errs:?})"
        );
    }
    errs
}

#[test]
fn backward_matches_reference_on_random_scenes() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    for degree in 0..=3 {
        for (name, opts) in random_option_sets() {
            let mut rng = ChaCha8Rng::seed_from_u64(200 + degree as u64);
            let g = random_scene(&mut rng, 300, degree, degree);
            let errs = check_backward(&kernels, &ctx, &g, &opts, 300 + degree as u64, 1e-4);
            eprintln!("backward degree {degree} {name}: {}", format_errs(&errs));
        }
    }
    // The degree in use below the scene's: SH gradients above it are zero.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let g = random_scene(&mut rng, 200, 3, 3);
    let opts = RenderOptions {
        max_sh_degree: 1,
        ..Default::default()
    };
    check_backward(&kernels, &ctx, &g, &opts, 10, 1e-4);
}

#[test]
fn backward_edge_cases_match_reference() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let (g, _) = edge_case_scene();
    for (name, opts) in option_sets() {
        let errs = check_backward(&kernels, &ctx, &g, &opts, 11, 1e-4);
        eprintln!("backward edge cases {name}: {}", format_errs(&errs));
    }
}

/// The GPU pose tangent against central differences of the f64 reference projection under the
/// left perturbation exp(ξ)·cam_from_world, for L = Σ_i ⟨cotangent_i, projected_i⟩.
#[test]
fn pose_gradient_matches_finite_differences() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let (cam, cam_from_world) = (camera(), pose());
    let opts = RenderOptions {
        antialiased: true,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let g = random_scene(&mut rng, 120, 3, 3);
    let reference = reference_records(&g, &cam_from_world, &cam, &opts);
    let flat = random_cotangents(&mut rng, &g, &reference, &cam_from_world, &cam, &opts);
    let (_, gpu_pose) = kernels
        .project_backward(&ctx, &g, &cam_from_world, &cam, &opts, &flat)
        .unwrap();
    let kept: Vec<usize> = (0..g.len()).filter(|&i| reference[i].is_some()).collect();
    let loss = |pose: &Isometry3<f64>| -> f64 {
        kept.iter()
            .map(|&i| {
                let p = project_gaussian(&g, i, pose, &cam, &opts).expect("stays projected");
                let pg = projected_grads_of(&flat, i);
                pg.mean2d.dot(&p.mean2d)
                    + pg.conic.component_mul(&p.conic).sum()
                    + pg.opacity * p.opacity
                    + (0..3).map(|c| pg.color[c] * p.color[c]).sum::<f64>()
                    + pg.normal.dot(&p.normal)
                    + pg.depth * p.mean_cam.z
            })
            .sum()
    };
    let h = 1e-6;
    let mut fd = [0.0; 6];
    for (k, out) in fd.iter_mut().enumerate() {
        let step = |sign: f64| {
            let mut xi = [0.0; 6];
            xi[k] = sign * h;
            let delta = Isometry3::new(
                Vector3::new(xi[0], xi[1], xi[2]),
                Vector3::new(xi[3], xi[4], xi[5]),
            );
            loss(&(delta * cam_from_world))
        };
        *out = (step(1.0) - step(-1.0)) / (2.0 * h);
    }
    let rho = rel_err(&gpu_pose[..3], &fd[..3]);
    let phi = rel_err(&gpu_pose[3..], &fd[3..]);
    eprintln!(
        "pose vs finite differences: rho {rho:.2e} phi {phi:.2e}; gpu {gpu_pose:?} fd {fd:?}"
    );
    assert!(rho < 1e-4 && phi < 1e-4, "rho {rho:e} phi {phi:e}");
}

/// The folded 2-D grid (forced with a tiny per-dimension limit) gives bit-identical records and
/// gradients, including an empty trailing workgroup; encoding into caller-owned buffers with a
/// reused scratch over two frames gives what the convenience gives.
#[test]
fn folded_grid_and_reused_buffers_give_identical_bits() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let folded = ProjectKernels::new(&ctx)
        .expect("pipelines")
        .with_max_workgroups_per_dimension(3);
    let (cam, opts) = (camera(), RenderOptions::default());
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    // 1100 Gaussians = 5 workgroups, folded into 3 × 2 (the last one empty).
    let g = random_scene(&mut rng, 1100, 2, 2);
    let reference = reference_records(&g, &pose(), &cam, &opts);
    let flat = random_cotangents(&mut rng, &g, &reference, &pose(), &cam, &opts);

    let plain = kernels.project(&ctx, &g, &pose(), &cam, &opts).unwrap();
    assert_eq!(
        folded.project(&ctx, &g, &pose(), &cam, &opts).unwrap(),
        plain
    );
    let expected = kernels
        .project_backward(&ctx, &g, &pose(), &cam, &opts, &flat)
        .unwrap();
    assert_eq!(
        folded
            .project_backward(&ctx, &g, &pose(), &cam, &opts, &flat)
            .unwrap(),
        expected
    );
    assert!(expected.1.iter().any(|&v| v != 0.0));

    use glomesh::splat::gpu::layout::{RenderUniforms, SceneBuffers};
    use glomesh::splat::gpu::project::uniform_buffer;
    let n = g.len();
    let scene = SceneBuffers::upload(&ctx, "scene", &SceneArrays::from_gaussians(&g));
    let grads = SceneBuffers::zeroed(&ctx, "grads", n);
    let projected = ctx.storage_buffer_zeroed(
        "projected",
        (n * std::mem::size_of::<ProjectedGpu>()) as u64,
        wgpu::BufferUsages::empty(),
    );
    let cotangents = ctx.storage_buffer_from_slice("cot", &flat, wgpu::BufferUsages::empty());
    let pose_grad = ctx.storage_buffer_zeroed("pose", 24, wgpu::BufferUsages::empty());
    let scratch = kernels.scratch(&ctx, n);
    let uniforms = uniform_buffer(&ctx, &RenderUniforms::default());
    let other_pose = Isometry3::new(Vector3::new(-0.2, 0.1, 0.3), Vector3::new(0.0, 0.3, 0.1));
    for cam_from_world in [other_pose, pose()] {
        let u = RenderUniforms::new(&cam_from_world, &cam, &opts, n, g.sh_degree);
        ctx.queue()
            .write_buffer(&uniforms, 0, bytemuck::bytes_of(&u));
        let mut encoder = ctx.encoder("frame");
        kernels
            .encode_forward(&ctx, &mut encoder, &scene, &uniforms, &projected)
            .unwrap();
        kernels
            .encode_backward(
                &ctx,
                &mut encoder,
                &scene,
                &uniforms,
                &projected,
                &cotangents,
                &grads,
                &pose_grad,
                &scratch,
            )
            .unwrap();
        ctx.submit_and_wait(encoder).unwrap();
    }
    let arrays = grads.download(&ctx).unwrap();
    let pose_read = ctx.read_buffer::<f32>(&pose_grad, 6).unwrap();
    assert_eq!(arrays, expected.0);
    assert_eq!(pose_read[..], expected.1[..]);
    let records = ctx
        .read_buffer::<ProjectedGpu>(&projected, n as u64)
        .unwrap();
    assert_eq!(records, plain);
}

/// The SH buffers cut into two bindings (forced on a small scene, at several places: inside the
/// first workgroup, mid-scene off a workgroup boundary, at 0 and at the end) give bit-identical
/// records and gradients to the uncut binding, for a degree-3 scene whose every coefficient is
/// in use.
#[test]
fn split_sh_bindings_give_identical_bits() {
    let ctx = context();
    let kernels = ProjectKernels::new(&ctx).expect("pipelines");
    let (cam, opts) = (camera(), RenderOptions::default());
    let mut rng = ChaCha8Rng::seed_from_u64(47);
    let g = random_scene(&mut rng, 1100, 3, 3);
    let reference = reference_records(&g, &pose(), &cam, &opts);
    let flat = random_cotangents(&mut rng, &g, &reference, &pose(), &cam, &opts);
    let plain = kernels.project(&ctx, &g, &pose(), &cam, &opts).unwrap();
    let expected = kernels
        .project_backward(&ctx, &g, &pose(), &cam, &opts, &flat)
        .unwrap();
    assert!(plain.iter().filter(|r| r.opacity > 0.0).count() > 100);
    assert!(expected.0.sh.iter().any(|&v| v != 0.0));

    let granularity = sh_split_granularity(ctx.limits().min_storage_buffer_offset_alignment);
    for wanted in [granularity, 550, 0, g.len()] {
        let split = wanted / granularity * granularity;
        let cut = ProjectKernels::new(&ctx)
            .expect("pipelines")
            .with_sh_split_for_tests(wanted);
        assert_eq!(
            cut.project(&ctx, &g, &pose(), &cam, &opts).unwrap(),
            plain,
            "forward, split at {split}"
        );
        let got = cut
            .project_backward(&ctx, &g, &pose(), &cam, &opts, &flat)
            .unwrap();
        assert_eq!(got, expected, "backward, split at {split}");
    }
}
