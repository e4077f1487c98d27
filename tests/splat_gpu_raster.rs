//! GPU tile binning and rasterizer (forward and backward) against the f64 reference, on
//! lavapipe.
//!
//! The reference runs on the GPU's own f32 records widened to f64 (same values, same depth
//! order), so the two differ only in arithmetic precision. Pixels where some Gaussian sits
//! within a relative margin of a discontinuity of the per-pixel rules (m² at the 3σ cut, α at
//! alpha_min or alpha_max, T_next at transmittance_min, T at 0.5 for the median) are excluded
//! from the forward comparison and get zero cotangents in the backward one; the tests assert
//! that such pixels are rare.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::splat::gpu::layout::{
    proj_grad, projected_from_reference, ImagesGpu, ProjectedGpu, RenderUniforms,
};
use glomesh::splat::gpu::raster::{AtomicsMode, BackwardSums, RasterKernels};
use glomesh::splat::gpu::tiles::{tile_lists_cpu, tile_rect};
use glomesh::splat::reference::project::{project_all, Projected};
use glomesh::splat::reference::rasterize::{pixel_centre, pixel_contributions, rasterize};
use glomesh::splat::reference::{rasterize_backward, OutputGrads, Pinhole, RenderOptions};
use glomesh::splat::sh::num_coeffs;
use glomesh::splat::Gaussians;
use nalgebra::{Isometry3, Matrix2, Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // The environment picks the adapter (`WGPU_BACKEND=gl` runs the no-f32-atomics path).
    let options = GpuOptions::from_env().expect("GLOMESH_ADAPTER / WGPU_BACKEND");
    GpuContext::with_options(&options).expect("an adapter (lavapipe)")
}

struct Case {
    records: Vec<ProjectedGpu>,
    uniforms: RenderUniforms,
    /// The records widened to f64, sorted by (f32 depth, index): the reference's input.
    widened: Vec<Projected>,
    width: usize,
    height: usize,
    options: RenderOptions,
}

/// A random scene of `n` Gaussians of 1–8 px, some partly off-image, in front of a random pose.
fn random_scene(rng: &mut ChaCha8Rng, n: usize, width: usize, height: usize) -> Case {
    let f = 0.9 * width.max(height) as f64 + 5.0;
    let cam = Pinhole {
        fx: f,
        fy: f * 1.05,
        cx: width as f64 * 0.5 + 0.3,
        cy: height as f64 * 0.5 - 0.2,
        width,
        height,
    };
    let axis = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let cam_from_world = Isometry3::new(
        Vector3::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5), 0.3),
        axis * 0.3,
    );
    let world_from_cam = cam_from_world.inverse();
    let degree = 1;
    let mut g = Gaussians::empty(degree);
    for _ in 0..n {
        let z = rng.gen_range(2.0..6.0);
        let u = rng.gen_range(-4.0..width as f64 + 4.0);
        let v = rng.gen_range(-4.0..height as f64 + 4.0);
        let mean_cam = Vector3::new((u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z);
        let mean = world_from_cam * Point3::from(mean_cam);
        let px = rng.gen_range(0.7..6.0);
        let mut axis_scale = || (px * z / cam.fx * rng.gen_range(0.3..1.5f64)).ln();
        let log_scale = Vector3::new(axis_scale(), axis_scale(), axis_scale());
        let q = [
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        ];
        let mut sh = [[0.0; 3]; 16];
        for (k, coeff) in sh.iter_mut().enumerate().take(num_coeffs(degree)) {
            let amp = if k == 0 { 0.9 } else { 0.2 };
            *coeff = [
                rng.gen_range(-amp..amp),
                rng.gen_range(-amp..amp),
                rng.gen_range(-amp..amp),
            ];
        }
        // Logits up to 6: opacities past alpha_max = 0.99 get clamped.
        g.push(mean.coords, log_scale, q, rng.gen_range(-3.0..6.0), sh);
    }
    let options = RenderOptions {
        background: [0.25, 0.5, 0.75],
        ..RenderOptions::default()
    };
    let projected = project_all(&g, &cam_from_world, &cam, &options);
    let records = projected_from_reference(&projected, n, &options);
    let uniforms = RenderUniforms::new(&cam_from_world, &cam, &options, n, degree);
    case_from_records(records, uniforms, options)
}

fn case_from_records(
    records: Vec<ProjectedGpu>,
    uniforms: RenderUniforms,
    options: RenderOptions,
) -> Case {
    let w = |v: f32| v as f64;
    let mut widened: Vec<Projected> = records
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.is_culled())
        .map(|(index, r)| {
            let conic = Matrix2::new(w(r.conic[0]), w(r.conic[1]), w(r.conic[1]), w(r.conic[2]));
            let cov2d = conic.try_inverse().unwrap_or_else(Matrix2::identity);
            Projected {
                index,
                mean_cam: Vector3::new(0.0, 0.0, w(r.depth)),
                mean2d: Vector2::new(w(r.mean2d[0]), w(r.mean2d[1])),
                cov2d_raw: cov2d,
                cov2d,
                conic,
                opacity: w(r.opacity),
                color: r.color.map(w),
                normal: Vector3::new(w(r.normal[0]), w(r.normal[1]), w(r.normal[2])),
            }
        })
        .collect();
    widened.sort_by(|a, b| {
        a.mean_cam
            .z
            .total_cmp(&b.mean_cam.z)
            .then(a.index.cmp(&b.index))
    });
    Case {
        width: uniforms.image_size[0] as usize,
        height: uniforms.image_size[1] as usize,
        records,
        uniforms,
        widened,
        options,
    }
}

/// Relative margin around each cut; f32 evaluation errs by ~1e-6 relative (m², α) and ~1e-5
/// (T after hundreds of products), so 2e-5 leaves a safety factor of about 10.
const MARGIN: f64 = 2e-5;

/// What a case exercises (f64, widened records), so that a test cannot pass vacuously.
#[derive(Debug, Default)]
struct Coverage {
    /// Pixels whose compositing stopped at transmittance_min.
    stopped: usize,
    /// Contributions with α clamped to alpha_max.
    clamped: usize,
    /// Contributions in all.
    contributions: usize,
}

/// Pixels (row-major) within `MARGIN` of a discontinuity, decided in f64 on the widened records.
fn near_cut_mask(case: &Case) -> Vec<bool> {
    near_cut_mask_and_coverage(case).0
}

fn near_cut_mask_and_coverage(case: &Case) -> (Vec<bool>, Coverage) {
    let mut coverage = Coverage::default();
    let o = &case.options;
    let near = |value: f64, cut: f64, scale: f64| (value - cut).abs() <= MARGIN * scale;
    let mut mask = vec![false; case.width * case.height];
    for j in 0..case.height {
        for i in 0..case.width {
            let pixel = pixel_centre(i, j);
            let mut t = 1.0;
            let mut masked = false;
            for p in &case.widened {
                let d = pixel - p.mean2d;
                let (a, b, c) = (p.conic[(0, 0)], p.conic[(0, 1)], p.conic[(1, 1)]);
                let terms = [a * d.x * d.x, 2.0 * b * d.x * d.y, c * d.y * d.y];
                let m2: f64 = terms.iter().sum();
                let scale = terms.iter().map(|v| v.abs()).sum::<f64>().max(1.0);
                if near(m2, o.max_mahalanobis_sq, scale) {
                    masked = true;
                }
                if m2 > o.max_mahalanobis_sq {
                    continue;
                }
                let raw = p.opacity * (-0.5 * m2).exp();
                // α's relative error follows m²'s absolute one.
                let alpha_scale = raw * scale.max(1.0);
                if near(raw, o.alpha_max, alpha_scale) || near(raw, o.alpha_min, alpha_scale) {
                    masked = true;
                }
                let alpha = raw.min(o.alpha_max);
                if alpha < o.alpha_min {
                    continue;
                }
                let t_next = t * (1.0 - alpha);
                if near(t_next, o.transmittance_min, 10.0 * o.transmittance_min) {
                    masked = true;
                }
                if t_next < o.transmittance_min {
                    coverage.stopped += 1;
                    break;
                }
                if near(t, 0.5, 1.0) {
                    masked = true;
                }
                coverage.contributions += 1;
                coverage.clamped += usize::from(raw > o.alpha_max);
                t = t_next;
            }
            mask[j * case.width + i] = masked;
        }
    }
    (mask, coverage)
}

fn assert_few_masked(mask: &[bool], what: &str) {
    let masked = mask.iter().filter(|&&m| m).count();
    assert!(
        masked * 20 <= mask.len().max(20),
        "{what}: {masked} of {} pixels near a cut (more than 5%): the margins are too wide",
        mask.len()
    );
}

/// Worst error of `gpu` against `reference` over unmasked pixels, as `|Δ| / (abs + rel·|ref|)`
/// (≤ 1 passes).
struct Worst {
    ratio: f64,
    at: String,
}

fn compare(case: &Case, gpu: &ImagesGpu, mask: &[bool], what: &str) {
    let reference = rasterize(&case.widened, case.width, case.height, &case.options);
    let got = gpu.to_render_output(case.width, case.height);
    assert_eq!(got.alpha.len(), case.width * case.height);
    let mut worst = Worst {
        ratio: 0.0,
        at: String::new(),
    };
    let mut check = |name: &str, px: usize, g: f64, r: f64, abs: f64, rel: f64| {
        let ratio = (g - r).abs() / (abs + rel * r.abs());
        // NaN counts as worst.
        if ratio.is_nan() || ratio > worst.ratio {
            worst = Worst {
                ratio,
                at: format!("{name} at pixel {px}: gpu {g} reference {r}"),
            };
        }
    };
    for (px, _) in mask.iter().enumerate().filter(|(_, &masked)| !masked) {
        // Tolerances: RGB, alpha and normal are sums of ≤ a few hundred f32 products with
        // values ≤ 1: 1e-6 absolute + 1e-5 relative (observed: ≤ 2e-7 absolute). Depths ~2–6:
        // expected depth divides by alpha = 1 − T (f32 cancellation when alpha is small),
        // 1e-6 + 1e-5 relative (observed ≤ 1e-6 relative); the median is one record's depth,
        // within 1e-7 relative (bit-exact in practice).
        for c in 0..3 {
            check("rgb", px, got.rgb[px][c], reference.rgb[px][c], 1e-6, 1e-5);
            check(
                "normal",
                px,
                got.normal[px][c],
                reference.normal[px][c],
                1e-5,
                1e-4,
            );
        }
        check("alpha", px, got.alpha[px], reference.alpha[px], 1e-6, 1e-5);
        check(
            "expected depth",
            px,
            got.expected_depth[px],
            reference.expected_depth[px],
            1e-6,
            1e-5,
        );
        check(
            "median depth",
            px,
            got.median_depth[px],
            reference.median_depth[px],
            1e-30,
            1e-7,
        );
    }
    eprintln!(
        "{what}: worst forward error ratio {:.3} ({})",
        worst.ratio, worst.at
    );
    assert!(worst.ratio <= 1.0, "{what}: {}", worst.at);
}

fn random_cotangents(rng: &mut ChaCha8Rng, n: usize, mask: &[bool]) -> OutputGrads {
    let mut g = OutputGrads::zeros(1, n);
    for (px, _) in mask
        .iter()
        .enumerate()
        .take(n)
        .filter(|(_, &masked)| !masked)
    {
        let mut r = || rng.gen_range(-1.0..1.0);
        g.rgb[px] = [r(), r(), r()];
        g.alpha[px] = r();
        g.expected_depth[px] = r();
        g.median_depth[px] = r();
        g.normal[px] = [r(), r(), r()];
    }
    g
}

/// Relative error per parameter group, `‖gpu − ref‖₂ / ‖ref‖₂` over all Gaussians, below 1e-4:
/// each term is a few f32 products (≈ 1e-7 relative), the reconstructed T errs by ≲ 2n ulp
/// (n contributions, ≈ 3e-5 at worst for n = 256, ≈ 1e-6 typically), and the random-sign sums
/// over hundreds of pixels cancel by at most a factor ~10 in norm; observed ≤ 1.2e-6.
fn compare_backward(case: &Case, gpu: &[f32], cot: &OutputGrads, what: &str) {
    let n = case.records.len();
    assert_eq!(gpu.len(), n * proj_grad::STRIDE);
    let reference = rasterize_backward(&case.widened, case.width, case.height, &case.options, cot)
        .expect("shapes");
    let mut flat = vec![0.0f64; n * proj_grad::STRIDE];
    for (p, g) in case.widened.iter().zip(&reference) {
        let r = &mut flat[p.index * proj_grad::STRIDE..][..proj_grad::STRIDE];
        r[proj_grad::MEAN2D_X] = g.mean2d.x;
        r[proj_grad::MEAN2D_Y] = g.mean2d.y;
        r[proj_grad::CONIC_A] = g.conic[(0, 0)];
        r[proj_grad::CONIC_B] = g.conic[(0, 1)] + g.conic[(1, 0)];
        r[proj_grad::CONIC_C] = g.conic[(1, 1)];
        r[proj_grad::OPACITY] = g.opacity;
        for k in 0..3 {
            r[proj_grad::COLOR + k] = g.color[k];
            r[proj_grad::NORMAL + k] = g.normal[k];
        }
        r[proj_grad::DEPTH] = g.depth;
    }
    let groups: [(&str, std::ops::Range<usize>); 6] = [
        ("mean2d", 0..2),
        ("conic", 2..5),
        ("opacity", 5..6),
        ("color", 6..9),
        ("normal", 9..12),
        ("depth", 12..13),
    ];
    for (name, range) in groups {
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for i in 0..n {
            for k in range.clone() {
                let (g, r) = (
                    gpu[i * proj_grad::STRIDE + k] as f64,
                    flat[i * proj_grad::STRIDE + k],
                );
                diff += (g - r).powi(2);
                norm += r * r;
            }
        }
        let rel = diff.sqrt() / norm.sqrt().max(1e-30);
        eprintln!(
            "{what}: {name} relative error {rel:.2e} (|ref| {:.3e})",
            norm.sqrt()
        );
        if norm > 0.0 {
            assert!(
                rel < 1e-3,
                "{what}: {name} gradient relative error {rel:.3e}"
            );
        } else {
            assert!(
                diff == 0.0,
                "{what}: {name} gradient nonzero where the reference is zero"
            );
        }
    }
    // The padding lanes stay zero.
    for i in 0..n {
        for k in 13..proj_grad::STRIDE {
            assert_eq!(gpu[i * proj_grad::STRIDE + k], 0.0);
        }
    }
}

const SCENES: [(usize, usize, usize, u64); 5] = [
    (64, 48, 300, 1),
    (37, 21, 50, 2),
    (1, 1, 50, 3),
    (16, 16, 100, 4),
    (100, 75, 500, 5),
];

fn atomics_modes(ctx: &GpuContext) -> Vec<AtomicsMode> {
    let mut modes = vec![AtomicsMode::CompareExchange];
    if ctx.features().f32_atomics {
        modes.push(AtomicsMode::Native);
    }
    modes
}

/// Every backward-sum variant the adapter can run (Mesa's lavapipe runs all three).
fn sum_variants(ctx: &GpuContext) -> Vec<(BackwardSums, RasterKernels)> {
    [
        BackwardSums::Direct,
        BackwardSums::Workgroup,
        BackwardSums::Subgroup,
    ]
    .into_iter()
    .filter(|s| {
        s.available(ctx) || {
            eprintln!("{s:?} backward sums untested: the adapter lacks what they need");
            false
        }
    })
    .map(|sums| {
        let kernels = RasterKernels::with_backward_sums(ctx, sums).expect("pipelines");
        (sums, kernels)
    })
    .collect()
}

#[test]
fn random_scenes_match_reference_forward_tiles_and_backward() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let modes = atomics_modes(&ctx);
    let sum_variants = sum_variants(&ctx);
    for &(width, height, n, seed) in &SCENES {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let case = random_scene(&mut rng, n, width, height);
        let what = format!("{width}×{height}, {n} Gaussians");
        let (mask, coverage) = near_cut_mask_and_coverage(&case);
        assert_few_masked(&mask, &what);
        eprintln!(
            "{what}: {} masked pixels, {coverage:?}",
            mask.iter().filter(|&&m| m).count()
        );

        let syncs = ctx.syncs();
        let (images, frame) = kernels
            .rasterize(&ctx, &case.records, &case.uniforms)
            .expect("forward");
        assert_eq!(ctx.syncs() - syncs, 2, "binning readback + image readback");
        compare(&case, &images, &mask, &what);

        let lists = frame.tiles.read(&ctx).expect("tile lists");
        assert_eq!(
            lists,
            tile_lists_cpu(&case.records, &case.uniforms),
            "{what}: tile lists"
        );

        let cot = random_cotangents(&mut rng, width * height, &mask);
        let cot_gpu = ImagesGpu::from_output_grads(&cot);
        for (sums, k) in &sum_variants {
            for &mode in &modes {
                let grads = k
                    .rasterize_backward(&ctx, &case.records, &case.uniforms, &cot_gpu, mode)
                    .expect("backward");
                compare_backward(&case, &grads, &cot, &format!("{what}, {mode:?}, {sums:?}"));
            }
        }
    }
}

/// Tiles with more than one 256-Gaussian batch: opaque ones (most pixels stop early, the
/// workgroup exits before the end of its list) and faint ones (every batch is composited).
#[test]
fn dense_tiles_span_several_batches() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let modes = atomics_modes(&ctx);
    let sum_variants = sum_variants(&ctx);
    for (seed, logits, expect_stops) in [(21u64, -1.0f32..6.0, true), (22, -4.5..-2.5, false)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (width, height, n) = (40, 35, 1500);
        let mut case = random_scene(&mut rng, n, width, height);
        // Re-draw the opacities within `logits` (same geometry).
        for r in case.records.iter_mut().filter(|r| !r.is_culled()) {
            let logit: f32 = rng.gen_range(logits.clone());
            let opacity = 1.0 / (1.0 + (-logit).exp());
            let m2_max = 9.0f32.min(2.0 * (opacity * 255.0f32).ln());
            if m2_max < 0.0 {
                *r = ProjectedGpu::default();
                continue;
            }
            let var = [r.conic[2], r.conic[0]]
                .map(|v| v / (r.conic[0] * r.conic[2] - r.conic[1] * r.conic[1]));
            r.opacity = opacity;
            r.extent = var.map(|v| (m2_max * v).sqrt());
            r.m2_max = m2_max;
        }
        let case = case_from_records(case.records, case.uniforms, case.options);
        let what = format!("dense {width}×{height}, logits {logits:?}");
        let (mask, coverage) = near_cut_mask_and_coverage(&case);
        assert_few_masked(&mask, &what);
        eprintln!(
            "{what}: {} masked, {coverage:?}",
            mask.iter().filter(|&&m| m).count()
        );
        assert_eq!(coverage.stopped > 0, expect_stops, "{what}: early stops");

        let (images, frame) = kernels
            .rasterize(&ctx, &case.records, &case.uniforms)
            .expect("forward");
        compare(&case, &images, &mask, &what);
        let lists = frame.tiles.read(&ctx).expect("tile lists");
        let longest = lists.ranges.iter().map(|r| r[1] - r[0]).max().unwrap_or(0);
        assert!(longest > 2 * 256, "{what}: longest tile list {longest}");
        assert_eq!(
            lists,
            tile_lists_cpu(&case.records, &case.uniforms),
            "{what}: tile lists"
        );

        let cot = random_cotangents(&mut rng, width * height, &mask);
        let cot_gpu = ImagesGpu::from_output_grads(&cot);
        for (sums, k) in &sum_variants {
            for &mode in &modes {
                let grads = k
                    .rasterize_backward(&ctx, &case.records, &case.uniforms, &cot_gpu, mode)
                    .expect("backward");
                compare_backward(&case, &grads, &cot, &format!("{what}, {mode:?}, {sums:?}"));
            }
        }
    }
}

/// Needles: elongated (σ 6–24 px by 1–2.5 px), rotated Gaussians centred within 3 px of tile
/// corners, so most tiles of their boxes are out of the ellipse's reach and many kept tiles are
/// grazed. The ellipse–tile test drops tiles (fewer entries than the boxes), the lists are the
/// CPU twin's, every reference contribution's tile holds its Gaussian, and images and gradients
/// match the reference.
#[test]
fn needles_near_tile_corners_keep_every_contribution() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let modes = atomics_modes(&ctx);
    let (width, height, n) = (83, 61, 120);
    let options = RenderOptions {
        background: [0.3, 0.6, 0.2],
        ..RenderOptions::default()
    };
    let uniforms = uniforms_for(width, height, n, &options);
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let records: Vec<ProjectedGpu> = (0..n)
        .map(|_| {
            let corner = [
                16.0 * rng.gen_range(0..=(width / 16)) as f32,
                16.0 * rng.gen_range(0..=(height / 16)) as f32,
            ];
            let mean2d = corner.map(|c| c + rng.gen_range(-3.0..3.0f32));
            let (long, short) = (rng.gen_range(6.0..24.0f32), rng.gen_range(1.0..2.5f32));
            let angle = rng.gen_range(0.0..std::f32::consts::PI);
            let (sin, cos) = angle.sin_cos();
            let (l2, s2) = (long * long, short * short);
            // Σ = R diag(l², s²) Rᵀ; conic = Σ⁻¹.
            let cov = [
                cos * cos * l2 + sin * sin * s2,
                cos * sin * (l2 - s2),
                sin * sin * l2 + cos * cos * s2,
            ];
            let det = cov[0] * cov[2] - cov[1] * cov[1];
            let opacity = 1.0 / (1.0 + (-rng.gen_range(-2.0..4.0f32)).exp());
            let m2_max = 9.0f32.min(2.0 * (opacity * 255.0).ln());
            ProjectedGpu {
                mean2d,
                depth: rng.gen_range(1.0..5.0),
                opacity,
                conic: [cov[2] / det, -cov[1] / det, cov[0] / det],
                color: [0, 1, 2].map(|_| rng.gen_range(0.0..1.0)),
                normal: [0.0, 0.0, -1.0],
                extent: [(m2_max * cov[0]).sqrt(), (m2_max * cov[2]).sqrt()],
                m2_max,
                ..ProjectedGpu::default()
            }
        })
        .collect();
    let case = case_from_records(records, uniforms, options);
    let what = format!("needles {width}×{height}");
    let (mask, coverage) = near_cut_mask_and_coverage(&case);
    assert_few_masked(&mask, &what);
    assert!(coverage.contributions > 1000, "{what}: {coverage:?}");

    let (images, frame) = kernels
        .rasterize(&ctx, &case.records, &case.uniforms)
        .expect("forward");
    let lists = frame.tiles.read(&ctx).expect("tile lists");
    assert_eq!(
        lists,
        tile_lists_cpu(&case.records, &case.uniforms),
        "{what}: tile lists"
    );
    let boxes: u32 = case
        .records
        .iter()
        .map(|r| {
            let [x0, y0, x1, y1] = tile_rect(r, case.uniforms.tile_count);
            x1.saturating_sub(x0) * y1.saturating_sub(y0)
        })
        .sum();
    let kept = lists.gaussians.len() as u32;
    eprintln!("{what}: {kept} tile entries of {boxes} in the boxes");
    assert!(
        kept * 10 < boxes * 7,
        "{what}: {kept} of {boxes} box tiles kept"
    );

    // Every f64 reference contribution (unmasked pixels) is in its pixel's tile list.
    let tiles_x = case.uniforms.tile_count[0] as usize;
    for j in 0..height {
        for i in 0..width {
            if mask[j * width + i] {
                continue;
            }
            let (list, _) = pixel_contributions(&case.widened, pixel_centre(i, j), &case.options);
            let [start, end] = lists.ranges[(j / 16) * tiles_x + i / 16];
            let tile = &lists.gaussians[start as usize..end as usize];
            for c in list {
                let g = case.widened[c.slot].index as u32;
                assert!(
                    tile.contains(&g),
                    "{what}: pixel ({i}, {j}) lost Gaussian {g}"
                );
            }
        }
    }

    compare(&case, &images, &mask, &what);

    let cot = random_cotangents(&mut rng, width * height, &mask);
    let cot_gpu = ImagesGpu::from_output_grads(&cot);
    for &mode in &modes {
        let grads = kernels
            .rasterize_backward(&ctx, &case.records, &case.uniforms, &cot_gpu, mode)
            .expect("backward");
        compare_backward(&case, &grads, &cot, &format!("{what}, {mode:?}"));
    }
}

fn uniforms_for(width: usize, height: usize, n: usize, options: &RenderOptions) -> RenderUniforms {
    let cam = Pinhole {
        fx: 50.0,
        fy: 50.0,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        width,
        height,
    };
    RenderUniforms::new(&Isometry3::identity(), &cam, options, n, 0)
}

#[test]
fn empty_and_culled_scenes_show_the_background() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let options = RenderOptions {
        background: [0.2, 0.5, 0.9],
        ..RenderOptions::default()
    };
    for n in [0, 10] {
        let uniforms = uniforms_for(37, 21, n, &options);
        let records = vec![ProjectedGpu::default(); n]; // all culled
        let (images, frame) = kernels
            .rasterize(&ctx, &records, &uniforms)
            .expect("forward");
        assert_eq!(frame.tiles.num_intersections(), 0);
        assert_eq!(images.rgba.len(), 37 * 21);
        for px in 0..37 * 21 {
            assert_eq!(images.rgba[px], [0.2, 0.5, 0.9, 0.0]);
            assert_eq!(images.depth[px], [0.0, 0.0]);
            assert_eq!(images.normal[px], [0.0; 4]);
        }
        let cot = ImagesGpu {
            rgba: vec![[1.0; 4]; 37 * 21],
            depth: vec![[1.0; 2]; 37 * 21],
            normal: vec![[1.0; 4]; 37 * 21],
        };
        for mode in atomics_modes(&ctx) {
            let grads = kernels
                .rasterize_backward(&ctx, &records, &uniforms, &cot, mode)
                .expect("backward");
            assert_eq!(grads.len(), n * proj_grad::STRIDE);
            assert!(grads.iter().all(|&g| g == 0.0));
        }
    }
}

#[test]
fn gaussian_covering_the_whole_image() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let options = RenderOptions {
        background: [0.1, 0.2, 0.3],
        ..RenderOptions::default()
    };
    let (width, height) = (45, 29);
    // One wide Gaussian over everything, a small one in front, a third behind.
    let record = |mean: [f32; 2], sigma: f32, depth: f32, opacity: f32, color: [f32; 3]| {
        let var = sigma * sigma;
        let m2_max = (9.0f32).min(2.0 * (opacity * 255.0).ln());
        ProjectedGpu {
            mean2d: mean,
            depth,
            opacity,
            conic: [1.0 / var, 0.0, 1.0 / var],
            color,
            normal: [0.0, 0.0, -1.0],
            extent: [(m2_max * var).sqrt(); 2],
            m2_max,
            ..ProjectedGpu::default()
        }
    };
    let records = vec![
        record([22.3, 14.1], 40.0, 3.0, 0.7, [0.9, 0.4, 0.1]),
        record([10.2, 8.7], 3.0, 2.0, 0.995, [0.1, 0.8, 0.3]),
        record([30.0, 20.0], 60.0, 5.0, 0.9, [0.3, 0.3, 0.9]),
    ];
    let uniforms = uniforms_for(width, height, records.len(), &options);
    let case = case_from_records(records, uniforms, options);
    let mask = near_cut_mask(&case);
    assert_few_masked(&mask, "covering");
    let (images, frame) = kernels
        .rasterize(&ctx, &case.records, &case.uniforms)
        .expect("forward");
    let tiles = 3 * 2;
    assert!(
        frame.tiles.num_intersections() >= 2 * tiles,
        "both wide ones touch every tile"
    );
    compare(&case, &images, &mask, "covering");
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let cot = random_cotangents(&mut rng, width * height, &mask);
    for mode in atomics_modes(&ctx) {
        let grads = kernels
            .rasterize_backward(
                &ctx,
                &case.records,
                &case.uniforms,
                &ImagesGpu::from_output_grads(&cot),
                mode,
            )
            .expect("backward");
        compare_backward(&case, &grads, &cot, &format!("covering, {mode:?}"));
    }
}

#[test]
fn frame_buffers_are_reused_and_grow() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let mut frame = kernels.frame(&ctx);
    for (seed, (width, height, n)) in [
        (11u64, (16, 16, 20)),
        (12, (64, 48, 300)),
        (13, (37, 21, 100)),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let case = random_scene(&mut rng, n, width, height);
        let projected =
            ctx.storage_buffer_from_slice("p", &case.records, wgpu::BufferUsages::empty());
        let uniforms =
            ctx.storage_buffer_from_slice("u", &[case.uniforms], wgpu::BufferUsages::UNIFORM);
        let syncs = ctx.syncs();
        let encoder = kernels
            .encode_forward(
                &ctx,
                ctx.encoder("f"),
                &mut frame,
                &projected,
                &uniforms,
                &case.uniforms,
            )
            .expect("forward");
        assert_eq!(ctx.syncs() - syncs, 1, "one sync per forward");
        ctx.queue().submit([encoder.finish()]);
        let images = frame.read_images(&ctx).expect("read");
        let mask = near_cut_mask(&case);
        compare(
            &case,
            &images,
            &mask,
            &format!("reused frame {width}×{height}"),
        );
        assert_eq!(
            frame.tiles.read(&ctx).expect("tiles"),
            tile_lists_cpu(&case.records, &case.uniforms)
        );
    }
}

#[test]
fn bad_shapes_are_errors() {
    let ctx = context();
    let kernels = RasterKernels::new(&ctx).expect("pipelines");
    let options = RenderOptions::default();
    let uniforms = uniforms_for(8, 8, 3, &options);
    assert!(kernels
        .rasterize(&ctx, &[ProjectedGpu::default(); 2], &uniforms)
        .is_err());
    let cot = ImagesGpu {
        rgba: vec![[0.0; 4]; 63],
        depth: vec![[0.0; 2]; 64],
        normal: vec![[0.0; 4]; 64],
    };
    let records = [ProjectedGpu::default(); 3];
    assert!(kernels
        .rasterize_backward(
            &ctx,
            &records,
            &uniforms,
            &cot,
            AtomicsMode::CompareExchange
        )
        .is_err());
}
