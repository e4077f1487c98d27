//! `splat::reference`: forward values against closed forms, the compositing rules, robustness,
//! and analytic gradients against central finite differences (f64).

use glomesh::splat::gaussians::logit;
use glomesh::splat::reference::project::project_all;
use glomesh::splat::reference::rasterize::{pixel_centre, pixel_contributions, rasterize};
use glomesh::splat::reference::{
    rasterize_backward, render, render_backward, OutputGrads, Pinhole, RenderOptions, RenderOutput,
    SceneGrads,
};
use glomesh::splat::sh::{num_coeffs, rgb_to_dc, SH_C0};
use glomesh::splat::Gaussians;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ID: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn grey_sh(rgb: [f64; 3]) -> [[f64; 3]; 16] {
    let mut sh = [[0.0; 3]; 16];
    sh[0] = rgb.map(rgb_to_dc);
    sh
}

fn camera(width: usize, height: usize, f: f64) -> Pinhole {
    Pinhole {
        fx: f,
        fy: f,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        width,
        height,
    }
}

fn at(out: &RenderOutput, i: usize, j: usize) -> usize {
    j * out.width + i
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// An isotropic (in the image) Gaussian facing the camera, centre on pixel (8, 2) of a 17×5
/// image: peak α = opacity, neighbours follow exp(−½ d²/σ²), σ² = (f s/z)² + 0.3.
#[test]
fn single_gaussian_matches_closed_form() {
    let cam = camera(17, 5, 100.0); // cx = 8.5, cy = 2.5: the centre of pixel (8, 2)
    let (s, z, o): (f64, f64, f64) = (0.02, 4.0, 0.8);
    let rgb = [0.9, 0.4, 0.1];
    let mut g = Gaussians::empty(0);
    // The third axis is shorter: the normal is the camera axis, flipped to face the camera.
    g.push(
        Vector3::new(0.0, 0.0, z),
        Vector3::new(s.ln(), s.ln(), (s / 3.0).ln()),
        ID,
        logit(o),
        grey_sh(rgb),
    );
    let bg = [0.1, 0.2, 0.3];
    let opts = RenderOptions {
        background: bg,
        ..Default::default()
    };
    let out = render(&g, &Isometry3::identity(), &cam, &opts).unwrap();
    let sigma2 = (100.0 * s / z).powi(2) + 0.3;
    let p = at(&out, 8, 2);
    assert!(close(out.alpha[p], o, 1e-12), "{}", out.alpha[p]);
    for c in 0..3 {
        assert!(close(out.rgb[p][c], o * rgb[c] + (1.0 - o) * bg[c], 1e-12));
    }
    assert!(close(out.expected_depth[p], z, 1e-12) && close(out.median_depth[p], z, 1e-12));
    assert_eq!(out.normal[p][0], 0.0);
    assert!(close(out.normal[p][2], -o, 1e-12), "{:?}", out.normal[p]);
    for (i, j, d2) in [
        (9, 2, 1.0),
        (7, 2, 1.0),
        (8, 3, 1.0),
        (10, 2, 4.0),
        (9, 1, 2.0),
    ] {
        let expected = o * (-0.5 * d2 / sigma2).exp();
        let q = at(&out, i, j);
        assert!(
            close(out.alpha[q], expected, 1e-12),
            "({i},{j}) {} vs {expected}",
            out.alpha[q]
        );
    }
    // σ² = 0.55 px²: (10, 1) has m² = 5/0.55 ≈ 9.09 > 9, outside the 3σ ellipse.
    assert_eq!(out.alpha[at(&out, 10, 1)], 0.0);
    assert_eq!(out.alpha[at(&out, 11, 2)], 0.0);
    // Symmetric about the centre pixel: the COLMAP pixel-centre convention.
    assert_eq!(out.alpha[at(&out, 6, 2)], out.alpha[at(&out, 10, 2)]);
    assert_eq!(out.alpha[at(&out, 8, 1)], out.alpha[at(&out, 8, 3)]);

    // Anti-aliased: peak opacity times sqrt(det raw / det blurred) = σr²/(σr² + 0.3).
    let aa = RenderOptions {
        antialiased: true,
        ..Default::default()
    };
    let out = render(&g, &Isometry3::identity(), &cam, &aa).unwrap();
    let raw = (100.0 * s / z).powi(2);
    assert!(close(out.alpha[p], o * raw / (raw + 0.3), 1e-12));
}

/// SH degree 1: the colour depends on the view direction with the 3DGS sign convention.
#[test]
fn view_dependent_colour_uses_3dgs_basis() {
    let cam = camera(5, 5, 50.0);
    let mut sh = grey_sh([0.5, 0.5, 0.5]);
    sh[2] = [0.3, 0.0, -0.3]; // coefficient of +C1·z
    let mut g = Gaussians::empty(1);
    g.push(
        Vector3::new(0.0, 0.0, 3.0),
        Vector3::repeat(-3.0),
        ID,
        logit(0.5),
        sh,
    );
    let out = render(&g, &Isometry3::identity(), &cam, &RenderOptions::default()).unwrap();
    let c1 = 0.488_602_511_902_919_9;
    let p = at(&out, 2, 2);
    // Viewing direction is +z: colour = 0.5 + C1·(±0.3).
    assert!(close(out.rgb[p][0], 0.5 * (0.5 + c1 * 0.3), 1e-12));
    assert!(close(out.rgb[p][2], 0.5 * (0.5 - c1 * 0.3), 1e-12));
    // Restricting the degree drops the view dependence.
    let opts = RenderOptions {
        max_sh_degree: 0,
        ..Default::default()
    };
    let out = render(&g, &Isometry3::identity(), &cam, &opts).unwrap();
    assert!(close(out.rgb[p][0], 0.25, 1e-12) && close(out.rgb[p][2], 0.25, 1e-12));
    assert!(close(SH_C0 * rgb_to_dc(0.5), 0.0, 1e-15));
}

/// Two overlapping Gaussians composite by depth, whatever their order in the scene.
#[test]
fn compositing_follows_depth_not_input_order() {
    let cam = camera(7, 7, 40.0);
    let front = (Vector3::new(0.0, 0.0, 2.0), 0.6, [1.0, 0.0, 0.0]);
    let back = (Vector3::new(0.0, 0.0, 5.0), 0.7, [0.0, 1.0, 0.0]);
    let build = |order: [&(Vector3<f64>, f64, [f64; 3]); 2]| {
        let mut g = Gaussians::empty(0);
        for (mean, o, rgb) in order {
            g.push(
                *mean,
                Vector3::repeat((0.05 * mean.z).ln()),
                ID,
                logit(*o),
                grey_sh(*rgb),
            );
        }
        render(&g, &Isometry3::identity(), &cam, &RenderOptions::default()).unwrap()
    };
    let a = build([&front, &back]);
    let b = build([&back, &front]);
    assert_eq!(a, b);
    let p = at(&a, 3, 3);
    assert!(close(a.rgb[p][0], 0.6, 1e-12));
    assert!(close(a.rgb[p][1], 0.4 * 0.7, 1e-12));
    assert!(close(a.alpha[p], 1.0 - 0.4 * 0.3, 1e-12));
    let ed = (0.6 * 2.0 + 0.28 * 5.0) / 0.88;
    assert!(close(a.expected_depth[p], ed, 1e-12));
    // T before the back one is 0.4 ≤ 0.5: the median is the front one.
    assert_eq!(a.median_depth[p], 2.0);
}

/// A stack of Gaussians on one pixel, front to back at depths 1, 2, …, each with opacity `o`.
fn stack(opacities: &[f64]) -> Gaussians {
    let mut g = Gaussians::empty(0);
    for (k, &o) in opacities.iter().enumerate() {
        let z = 1.0 + k as f64;
        g.push(
            Vector3::new(0.0, 0.0, z),
            Vector3::repeat((0.01 * z).ln()),
            ID,
            logit(o),
            grey_sh([0.2, 0.4, 0.6]),
        );
    }
    g
}

#[test]
fn median_depth_is_where_transmittance_crosses_half() {
    let cam = camera(1, 1, 10.0);
    let opts = RenderOptions::default();
    // α = 0.3: T before = 1, 0.7, 0.49 → the second Gaussian takes T across 0.5.
    let out = render(
        &stack(&[0.3, 0.3, 0.3]),
        &Isometry3::identity(),
        &cam,
        &opts,
    )
    .unwrap();
    assert_eq!(out.median_depth[0], 2.0);
    // α = 0.6: the first one already does.
    let out = render(&stack(&[0.6, 0.6]), &Isometry3::identity(), &cam, &opts).unwrap();
    assert_eq!(out.median_depth[0], 1.0);
    // T never reaches 0.5: the last contributor.
    let out = render(
        &stack(&[0.1, 0.1, 0.1]),
        &Isometry3::identity(),
        &cam,
        &opts,
    )
    .unwrap();
    assert_eq!(out.median_depth[0], 3.0);
    assert!(close(out.alpha[0], 1.0 - 0.9f64.powi(3), 1e-12));
}

#[test]
fn transmittance_cutoff_stops_before_the_gaussian_that_crosses_it() {
    let cam = camera(1, 1, 10.0);
    let opts = RenderOptions {
        background: [1.0, 1.0, 1.0],
        ..Default::default()
    };
    // α = 0.95: T after 1, 2, 3 = 0.05, 0.0025, 1.25e-4; the 4th would give 6.25e-6 < 1e-4.
    let out = render(&stack(&[0.95; 6]), &Isometry3::identity(), &cam, &opts).unwrap();
    let t_final = 0.05f64.powi(3);
    assert!(close(out.alpha[0], 1.0 - t_final, 1e-12));
    let w = [0.95, 0.05 * 0.95, 0.0025 * 0.95];
    let ed = (w[0] * 1.0 + w[1] * 2.0 + w[2] * 3.0) / (1.0 - t_final);
    assert!(close(out.expected_depth[0], ed, 1e-12));
    assert!(close(out.rgb[0][0], 0.2 * (1.0 - t_final) + t_final, 1e-12));
}

#[test]
fn alpha_clamp_and_skip_thresholds() {
    let cam = camera(1, 1, 10.0);
    let opts = RenderOptions::default();
    let one = |o: f64| {
        render(&stack(&[o]), &Isometry3::identity(), &cam, &opts)
            .unwrap()
            .alpha[0]
    };
    assert_eq!(one(0.999), 0.99);
    assert!(close(one(0.5), 0.5, 1e-12));
    assert_eq!(one(1.0 / 255.0 * 0.999), 0.0);
    assert!(close(one(1.0 / 255.0 * 1.001), 1.0 / 255.0 * 1.001, 1e-12));
}

/// The 3σ rule: m² = 9 ± 0.01 at the pixel centre decides.
#[test]
fn mahalanobis_cutoff() {
    let cam = Pinhole {
        fx: 100.0,
        fy: 100.0,
        cx: 0.5,
        cy: 0.5,
        width: 1,
        height: 1,
    };
    let opts = RenderOptions {
        eps2d: 0.0,
        ..Default::default()
    };
    let z = 2.0;
    let render_offset = |m2: f64| {
        // σ_px = f·s/z = 1 on the optical axis; the principal point puts the pixel centre
        // sqrt(m²) px from the projected mean.
        let cam = Pinhole {
            cx: 0.5 - m2.sqrt(),
            ..cam
        };
        let mut g = Gaussians::empty(0);
        g.push(
            Vector3::new(0.0, 0.0, z),
            Vector3::repeat((z / 100.0f64).ln()),
            ID,
            logit(0.99),
            grey_sh([1.0; 3]),
        );
        render(&g, &Isometry3::identity(), &cam, &opts)
            .unwrap()
            .alpha[0]
    };
    assert_eq!(render_offset(9.01), 0.0);
    assert!(close(
        render_offset(8.99),
        0.99 * (-0.5 * 8.99f64).exp(),
        1e-9
    ));
}

fn scene_with_one_valid_gaussian() -> Gaussians {
    let mut g = Gaussians::empty(3);
    let mut sh = grey_sh([0.3, 0.6, 0.9]);
    sh[5] = [0.1, -0.2, 0.05];
    g.push(
        Vector3::new(0.1, -0.05, 3.0),
        Vector3::new(-2.5, -2.8, -3.5),
        [0.9, 0.1, -0.2, 0.3],
        0.5,
        sh,
    );
    g
}

/// NaN, Inf, zero-quaternion, overflowing, behind-camera and at-camera Gaussians are culled and
/// leave every pixel bit-identical to the scene without them.
#[test]
fn invalid_gaussians_are_culled_without_poisoning() {
    let cam = camera(9, 7, 30.0);
    let opts = RenderOptions {
        antialiased: true,
        background: [0.2, 0.1, 0.0],
        ..Default::default()
    };
    let clean = scene_with_one_valid_gaussian();
    let reference = render(&clean, &Isometry3::identity(), &cam, &opts).unwrap();
    assert!(reference.alpha.iter().any(|&a| a > 0.1));

    let mut dirty = clean.clone();
    let base = (
        Vector3::new(0.1, -0.05, 2.0),
        Vector3::repeat(-2.0),
        [1.0, 0.0, 0.0, 0.0],
        2.0,
    );
    let mut add =
        |mean: Vector3<f64>, ls: Vector3<f64>, q: [f64; 4], l: f64, sh: [[f64; 3]; 16]| {
            dirty.push(mean, ls, q, l, sh)
        };
    let sh = grey_sh([1.0, 0.0, 0.0]);
    add(Vector3::new(f64::NAN, 0.0, 2.0), base.1, base.2, base.3, sh);
    add(base.0, Vector3::new(0.0, f64::NAN, 0.0), base.2, base.3, sh);
    add(base.0, base.1, [f64::NAN, 0.0, 0.0, 1.0], base.3, sh);
    add(base.0, base.1, [0.0; 4], base.3, sh);
    add(base.0, base.1, base.2, f64::NAN, sh);
    add(base.0, base.1, base.2, f64::INFINITY, sh);
    let mut nan_sh = sh;
    nan_sh[15][1] = f64::NAN;
    add(base.0, base.1, base.2, base.3, nan_sh);
    add(base.0, Vector3::repeat(1000.0), base.2, base.3, sh); // exp overflows to inf
    add(Vector3::new(0.0, 0.0, -1.0), base.1, base.2, base.3, sh); // behind
    add(Vector3::new(0.0, 0.0, 0.0), base.1, base.2, base.3, sh); // at the camera centre
    add(Vector3::new(0.0, 0.0, 0.005), base.1, base.2, base.3, sh); // in front of the near plane
    let out = render(&dirty, &Isometry3::identity(), &cam, &opts).unwrap();
    assert_eq!(out, reference);

    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cot = random_cotangents(&mut rng, 9, 7);
    let g_clean = render_backward(&clean, &Isometry3::identity(), &cam, &opts, &cot).unwrap();
    let g_dirty = render_backward(&dirty, &Isometry3::identity(), &cam, &opts, &cot).unwrap();
    assert_eq!(g_dirty.means[0], g_clean.means[0]);
    assert_eq!(g_dirty.cam_from_world, g_clean.cam_from_world);
    assert!(g_dirty.means[1..].iter().all(|m| *m == Vector3::zeros()));
    assert!(g_dirty.opacity_logits[1..].iter().all(|&v| v == 0.0));
}

#[test]
fn empty_scene_tiny_images_huge_and_tiny_scales() {
    let opts = RenderOptions {
        background: [0.25, 0.5, 0.75],
        ..Default::default()
    };
    // Zero Gaussians: background everywhere.
    let cam = camera(17, 5, 20.0);
    let out = render(&Gaussians::empty(3), &Isometry3::identity(), &cam, &opts).unwrap();
    assert_eq!(out.rgb.len(), 85);
    assert!(out.rgb.iter().all(|c| *c == [0.25, 0.5, 0.75]) && out.alpha.iter().all(|&a| a == 0.0));
    let grads = render_backward(
        &Gaussians::empty(3),
        &Isometry3::identity(),
        &cam,
        &opts,
        &OutputGrads::zeros(17, 5),
    )
    .unwrap();
    assert_eq!(grads, SceneGrads::zeros(0));

    // 1×1 and 0×0 images.
    let g = scene_with_one_valid_gaussian();
    let out = render(&g, &Isometry3::identity(), &camera(1, 1, 30.0), &opts).unwrap();
    assert_eq!(out.alpha.len(), 1);
    assert!(out.alpha[0] > 0.0);
    let out = render(&g, &Isometry3::identity(), &camera(0, 0, 30.0), &opts).unwrap();
    assert!(out.rgb.is_empty());

    // Huge (finite) scale: opacity over the whole image.
    let mut huge = Gaussians::empty(0);
    huge.push(
        Vector3::new(0.0, 0.0, 5.0),
        Vector3::repeat(40.0),
        ID,
        logit(0.3),
        grey_sh([1.0; 3]),
    );
    let out = render(&huge, &Isometry3::identity(), &cam, &opts).unwrap();
    assert!(
        out.alpha.iter().all(|&a| close(a, 0.3, 1e-12)),
        "{:?}",
        &out.alpha[..3]
    );

    // Tiny scale: Σ2D = 0.3 I, the peak is the opacity; anti-aliasing removes it.
    let mut tiny = Gaussians::empty(0);
    tiny.push(
        Vector3::new(0.0, 0.0, 5.0),
        Vector3::repeat(-30.0),
        ID,
        logit(0.8),
        grey_sh([1.0; 3]),
    );
    let cam = camera(5, 5, 20.0);
    let out = render(
        &tiny,
        &Isometry3::identity(),
        &cam,
        &RenderOptions::default(),
    )
    .unwrap();
    assert!(close(out.alpha[at(&out, 2, 2)], 0.8, 1e-12));
    assert!(close(
        out.alpha[at(&out, 3, 2)],
        0.8 * (-0.5 / 0.3f64).exp(),
        1e-12
    ));
    let aa = RenderOptions {
        antialiased: true,
        ..Default::default()
    };
    let out = render(&tiny, &Isometry3::identity(), &cam, &aa).unwrap();
    assert!(out.alpha.iter().all(|&a| a == 0.0));
}

#[test]
fn bad_inputs_are_errors() {
    let g = scene_with_one_valid_gaussian();
    let mut cam = camera(4, 4, 10.0);
    cam.fx = 0.0;
    assert!(render(&g, &Isometry3::identity(), &cam, &RenderOptions::default()).is_err());
    let cam = camera(4, 4, 10.0);
    let mut short = g.clone();
    short.quats.clear();
    assert!(render(
        &short,
        &Isometry3::identity(),
        &cam,
        &RenderOptions::default()
    )
    .is_err());
    let nan_pose = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert_eq!(
        render(&g, &nan_pose, &cam, &RenderOptions::default()),
        Err(glomesh::splat::reference::RenderError::Pose)
    );
    let grads = OutputGrads::zeros(3, 4);
    assert!(render_backward(
        &g,
        &Isometry3::identity(),
        &cam,
        &RenderOptions::default(),
        &grads
    )
    .is_err());
}

// ---------------------------------------------------------------------------------------------
// Gradients by central finite differences.

fn random_cotangents(rng: &mut ChaCha8Rng, w: usize, h: usize) -> OutputGrads {
    let n = w * h;
    let mut r = || rng.gen_range(-1.0..1.0);
    OutputGrads {
        rgb: (0..n).map(|_| [r(), r(), r()]).collect(),
        alpha: (0..n).map(|_| r()).collect(),
        expected_depth: (0..n).map(|_| r()).collect(),
        median_depth: (0..n).map(|_| r()).collect(),
        normal: (0..n).map(|_| [r(), r(), r()]).collect(),
    }
}

fn loss(out: &RenderOutput, cot: &OutputGrads) -> f64 {
    let mut l = 0.0;
    for p in 0..out.alpha.len() {
        for c in 0..3 {
            l += out.rgb[p][c] * cot.rgb[p][c] + out.normal[p][c] * cot.normal[p][c];
        }
        l += out.alpha[p] * cot.alpha[p]
            + out.expected_depth[p] * cot.expected_depth[p]
            + out.median_depth[p] * cot.median_depth[p];
    }
    l
}

/// A random scene in front of a randomly posed camera, Gaussians of 1–3 px on a 12×9 image.
fn random_scene(
    rng: &mut ChaCha8Rng,
    n: usize,
    degree: usize,
    logits: std::ops::Range<f64>,
) -> (Gaussians, Isometry3<f64>, Pinhole) {
    let cam = Pinhole {
        fx: 11.0,
        fy: 10.0,
        cx: 6.1,
        cy: 4.4,
        width: 12,
        height: 9,
    };
    let axis = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let cam_from_world = Isometry3::new(
        Vector3::new(
            rng.gen_range(-0.5..0.5),
            rng.gen_range(-0.5..0.5),
            rng.gen_range(-0.5..0.5),
        ),
        axis * 0.3,
    );
    let world_from_cam = cam_from_world.inverse();
    let mut g = Gaussians::empty(degree);
    for _ in 0..n {
        let z = rng.gen_range(2.0..5.0);
        let u = rng.gen_range(1.0..11.0);
        let v = rng.gen_range(1.0..8.0);
        let mean_cam = Vector3::new((u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z);
        let mean = world_from_cam * nalgebra::Point3::from(mean_cam);
        let px = rng.gen_range(0.8..2.5);
        let log_scale = Vector3::new(
            (px * z / cam.fx * rng.gen_range(0.6..1.4f64)).ln(),
            (px * z / cam.fx * rng.gen_range(0.6..1.4f64)).ln(),
            (px * z / cam.fx * rng.gen_range(0.2..1.4f64)).ln(),
        );
        let q = [
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        ];
        let mut sh = [[0.0; 3]; 16];
        for (k, coeff) in sh.iter_mut().enumerate().take(num_coeffs(degree)) {
            let amp = if k == 0 { 0.8 } else { 0.15 };
            *coeff = [
                rng.gen_range(-amp..amp),
                rng.gen_range(-amp..amp),
                rng.gen_range(-amp..amp),
            ];
        }
        g.push(mean.coords, log_scale, q, rng.gen_range(logits.clone()), sh);
    }
    (g, cam_from_world, cam)
}

/// True when no pixel sits within `margin` of a discontinuity of the forward model (3σ edge,
/// α skip and clamp, T cutoff, median switch, colour clamp), so finite differences are valid.
fn away_from_discontinuities(
    g: &Gaussians,
    pose: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> bool {
    let margin = 1e-3;
    let projected = project_all(g, pose, cam, opts);
    if projected.len() != g.len() {
        return false;
    }
    if projected
        .iter()
        .any(|p| p.color.iter().any(|&c| c < margin) || p.normal.dot(&p.mean_cam).abs() < margin)
    {
        return false;
    }
    for j in 0..cam.height {
        for i in 0..cam.width {
            let pixel = pixel_centre(i, j);
            for p in &projected {
                let d = pixel - p.mean2d;
                let m2 = d.dot(&(p.conic * d));
                let a = p.opacity * (-0.5 * m2).exp();
                if (m2 - opts.max_mahalanobis_sq).abs() < margin
                    || (m2 <= opts.max_mahalanobis_sq
                        && ((a - opts.alpha_min).abs() < margin * opts.alpha_min
                            || (a - opts.alpha_max).abs() < margin))
                {
                    return false;
                }
            }
            let (list, t_final) = pixel_contributions(&projected, pixel, opts);
            for c in &list {
                let t_next = c.transmittance * (1.0 - c.alpha);
                if (c.transmittance - 0.5).abs() < margin
                    || (t_next - opts.transmittance_min).abs() < 1e-6
                {
                    return false;
                }
            }
            if (t_final - 0.5).abs() < margin {
                return false;
            }
        }
    }
    true
}

fn rel_err(analytic: &[f64], numeric: &[f64]) -> f64 {
    let diff: f64 = analytic
        .iter()
        .zip(numeric)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let scale: f64 = numeric.iter().map(|v| v * v).sum::<f64>().sqrt();
    diff / scale.max(1e-12)
}

/// Central differences of the loss for every parameter group, compared with `render_backward`.
/// How much of the compositing logic a scene exercises.
#[derive(Debug, Default)]
struct SceneStats {
    contributions: usize,
    clamped: usize,
    stopped_pixels: usize,
}

fn scene_stats(
    g: &Gaussians,
    pose: &Isometry3<f64>,
    cam: &Pinhole,
    opts: &RenderOptions,
) -> SceneStats {
    let projected = project_all(g, pose, cam, opts);
    let mut stats = SceneStats::default();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let pixel = pixel_centre(i, j);
            let (list, _) = pixel_contributions(&projected, pixel, opts);
            stats.contributions += list.len();
            stats.clamped += list.iter().filter(|c| c.clamped).count();
            // A Gaussian behind the last contributor that passes the 3σ and α tests was the stop.
            let after = list.last().map_or(projected.len(), |c| c.slot + 1);
            let passes = |p: &glomesh::splat::reference::project::Projected| {
                let d = pixel - p.mean2d;
                let m2 = d.dot(&(p.conic * d));
                m2 <= opts.max_mahalanobis_sq
                    && (p.opacity * (-0.5 * m2).exp()).min(opts.alpha_max) >= opts.alpha_min
            };
            if !list.is_empty() && projected[after..].iter().any(passes) {
                stats.stopped_pixels += 1;
            }
        }
    }
    stats
}

fn check_gradients(
    seed: u64,
    n: usize,
    degree: usize,
    logits: std::ops::Range<f64>,
    opts: &RenderOptions,
) -> SceneStats {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (g, pose, cam) = loop {
        let s = random_scene(&mut rng, n, degree, logits.clone());
        if away_from_discontinuities(&s.0, &s.1, &s.2, opts) {
            break s;
        }
    };
    let cot = random_cotangents(&mut rng, cam.width, cam.height);
    let base = render(&g, &pose, &cam, opts).unwrap();
    assert!(
        base.alpha.iter().filter(|&&a| a > 0.0).count() > 20,
        "scene covers too little"
    );
    let grads = render_backward(&g, &pose, &cam, opts, &cot).unwrap();
    let h = 1e-5;
    let fd = |perturb: &dyn Fn(&mut Gaussians, &mut Isometry3<f64>, f64)| {
        let eval = |eps: f64| {
            let (mut g2, mut p2) = (g.clone(), pose);
            perturb(&mut g2, &mut p2, eps);
            loss(&render(&g2, &p2, &cam, opts).unwrap(), &cot)
        };
        (eval(h) - eval(-h)) / (2.0 * h)
    };

    let mut report = Vec::new();
    let mut check = |name: &str, analytic: Vec<f64>, numeric: Vec<f64>| {
        let e = rel_err(&analytic, &numeric);
        report.push(format!(
            "{name}: rel err {e:.2e} (|g| {:.3e})",
            numeric.iter().map(|v| v * v).sum::<f64>().sqrt()
        ));
        assert!(
            e < 1e-5,
            "seed {seed} {name}: rel err {e:e}\nanalytic {analytic:?}\nnumeric  {numeric:?}"
        );
    };
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for i in 0..n {
        for k in 0..3 {
            a.push(grads.means[i][k]);
            f.push(fd(&|g2, _, e| g2.means[i][k] += e));
        }
    }
    check("means", a, f);
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for i in 0..n {
        for k in 0..3 {
            a.push(grads.log_scales[i][k]);
            f.push(fd(&|g2, _, e| g2.log_scales[i][k] += e));
        }
    }
    check("log_scales", a, f);
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for i in 0..n {
        for k in 0..4 {
            a.push(grads.quats[i][k]);
            f.push(fd(&|g2, _, e| g2.quats[i][k] += e));
        }
    }
    check("quats", a, f);
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for i in 0..n {
        a.push(grads.opacity_logits[i]);
        f.push(fd(&|g2, _, e| g2.opacity_logits[i] += e));
    }
    check("opacity_logits", a, f);
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for i in 0..n {
        for k in 0..num_coeffs(degree) {
            for c in 0..3 {
                a.push(grads.sh[i][k][c]);
                f.push(fd(&|g2, _, e| g2.sh[i][k][c] += e));
            }
        }
    }
    check("sh", a, f);
    let (mut a, mut f) = (Vec::new(), Vec::new());
    for k in 0..6 {
        a.push(grads.cam_from_world[k]);
        f.push(fd(&|_, p2, e| {
            let mut xi = [0.0; 6];
            xi[k] = e;
            let delta = Isometry3::new(
                Vector3::new(xi[0], xi[1], xi[2]),
                Vector3::new(xi[3], xi[4], xi[5]),
            );
            *p2 = delta * *p2;
        }));
    }
    check("cam_from_world", a, f);
    let stats = scene_stats(&g, &pose, &cam, opts);
    eprintln!(
        "seed {seed}, {n} Gaussians, degree {degree}, antialiased {}, {stats:?}:\n  {}",
        opts.antialiased,
        report.join("\n  ")
    );
    stats
}

#[test]
fn gradients_match_finite_differences_degree3() {
    check_gradients(1, 8, 3, -1.0..2.0, &RenderOptions::default());
}

#[test]
fn gradients_match_finite_differences_many_gaussians_background() {
    let opts = RenderOptions {
        background: [0.3, 0.6, 0.2],
        ..Default::default()
    };
    check_gradients(2, 20, 2, -1.0..2.0, &opts);
}

#[test]
fn gradients_match_finite_differences_antialiased() {
    let opts = RenderOptions {
        antialiased: true,
        background: [0.5, 0.1, 0.9],
        ..Default::default()
    };
    check_gradients(3, 12, 1, -1.0..2.0, &opts);
    check_gradients(4, 5, 0, -1.0..2.0, &opts);
}

/// Opaque Gaussians: clamped α (no gradient through α) and the transmittance stop, both away
/// from their thresholds, keep the analytic gradients exact.
#[test]
fn gradients_match_finite_differences_with_clamp_and_stop() {
    // A lower clamp (0.9) makes clamped pixels common; the stop keeps the 3DGS 1e-4.
    let opts = RenderOptions {
        background: [0.2, 0.2, 0.2],
        alpha_max: 0.9,
        ..Default::default()
    };
    let stats = check_gradients(5, 30, 3, 2.0..6.0, &opts);
    assert!(stats.clamped > 10 && stats.stopped_pixels > 10, "{stats:?}");
}

/// `means2d` is the gradient with respect to the projected mean: shifting `cx` moves the 2D
/// mean and nothing else (J and the view direction do not involve `cx`).
#[test]
fn means2d_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let opts = RenderOptions::default();
    let cam = Pinhole {
        fx: 11.0,
        fy: 10.0,
        cx: 6.1,
        cy: 4.4,
        width: 12,
        height: 9,
    };
    let mut g = Gaussians::empty(0);
    g.push(
        Vector3::new(0.2, -0.1, 3.0),
        Vector3::new(-1.2, -1.4, -1.3),
        ID,
        0.7,
        grey_sh([0.7, 0.5, 0.3]),
    );
    let cot = random_cotangents(&mut rng, 12, 9);
    let grads = render_backward(&g, &Isometry3::identity(), &cam, &opts, &cot).unwrap();
    let h = 1e-5;
    let eval = |dcx: f64| {
        let c2 = Pinhole {
            cx: cam.cx + dcx,
            ..cam
        };
        loss(
            &render(&g, &Isometry3::identity(), &c2, &opts).unwrap(),
            &cot,
        )
    };
    let fd = (eval(h) - eval(-h)) / (2.0 * h);
    assert!(
        (fd - grads.means2d[0][0]).abs() < 1e-6 * fd.abs().max(1.0),
        "{fd} vs {}",
        grads.means2d[0][0]
    );
}

/// The rasterization stage alone: gradients with respect to each projected field (what a GPU
/// rasterizer kernel's backward produces) against central differences.
#[test]
fn rasterize_backward_matches_finite_differences_per_field() {
    let opts = RenderOptions {
        background: [0.4, 0.3, 0.2],
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (g, pose, cam) = loop {
        let s = random_scene(&mut rng, 10, 2, -1.0..2.0);
        if away_from_discontinuities(&s.0, &s.1, &s.2, &opts) {
            break s;
        }
    };
    let projected = project_all(&g, &pose, &cam, &opts);
    let cot = random_cotangents(&mut rng, cam.width, cam.height);
    let pg = rasterize_backward(&projected, cam.width, cam.height, &opts, &cot).unwrap();
    let h = 1e-6;
    type Field = fn(&mut glomesh::splat::reference::project::Projected, usize, f64);
    let fields: [(&str, usize, Field); 6] = [
        ("mean2d", 2, |p, k, e| p.mean2d[k] += e),
        ("conic", 4, |p, k, e| p.conic[(k / 2, k % 2)] += e),
        ("opacity", 1, |p, _, e| p.opacity += e),
        ("color", 3, |p, k, e| p.color[k] += e),
        ("normal", 3, |p, k, e| p.normal[k] += e),
        ("depth", 1, |p, _, e| p.mean_cam.z += e),
    ];
    for (name, dims, perturb) in fields {
        let (mut analytic, mut numeric) = (Vec::new(), Vec::new());
        for s in 0..projected.len() {
            for k in 0..dims {
                let eval = |e: f64| {
                    let mut p2 = projected.clone();
                    perturb(&mut p2[s], k, e);
                    loss(&rasterize(&p2, cam.width, cam.height, &opts), &cot)
                };
                numeric.push((eval(h) - eval(-h)) / (2.0 * h));
                analytic.push(match name {
                    "mean2d" => pg[s].mean2d[k],
                    "conic" => pg[s].conic[(k / 2, k % 2)],
                    "opacity" => pg[s].opacity,
                    "color" => pg[s].color[k],
                    "normal" => pg[s].normal[k],
                    _ => pg[s].depth,
                });
            }
        }
        let e = rel_err(&analytic, &numeric);
        assert!(e < 1e-5, "{name}: rel err {e:e}\n{analytic:?}\n{numeric:?}");
    }
    // Wrong cotangent shapes are an error, not a panic.
    let short = OutputGrads::zeros(cam.width, cam.height - 1);
    assert!(rasterize_backward(&projected, cam.width, cam.height, &opts, &short).is_err());
}

/// Every contribution lies inside `bounding_half_extents`, and the box is tight: the extreme
/// contributing pixel reaches at least half of it on scenes with many Gaussians.
#[test]
fn bounding_box_contains_every_contribution() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let opts = RenderOptions::default();
    let (g, pose, cam) = random_scene(&mut rng, 40, 0, -4.0..3.0);
    let projected = project_all(&g, &pose, &cam, &opts);
    let mut reach = vec![0.0f64; projected.len()];
    let mut checked = 0;
    for j in 0..cam.height {
        for i in 0..cam.width {
            let pixel = pixel_centre(i, j);
            // Look at every Gaussian that passes the per-pixel tests, not only those composited.
            for (s, p) in projected.iter().enumerate() {
                let d = pixel - p.mean2d;
                let m2 = d.dot(&(p.conic * d));
                let alpha = (p.opacity * (-0.5 * m2).exp()).min(opts.alpha_max);
                if m2 > opts.max_mahalanobis_sq || alpha < opts.alpha_min {
                    continue;
                }
                let ext = p
                    .bounding_half_extents(&opts)
                    .expect("a contributing Gaussian has a box");
                assert!(
                    d.x.abs() <= ext.x && d.y.abs() <= ext.y,
                    "slot {s}: d {d:?} outside {ext:?}"
                );
                reach[s] = reach[s].max(d.x.abs() / ext.x);
                checked += 1;
            }
        }
    }
    assert!(checked > 100);
    assert!(reach.iter().cloned().fold(0.0, f64::max) > 0.5);
    // Faint Gaussians reach nowhere.
    let mut faint = projected[0].clone();
    faint.opacity = opts.alpha_min * 0.9;
    assert!(faint.bounding_half_extents(&opts).is_none());
}
