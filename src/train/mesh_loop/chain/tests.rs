use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::*;
use crate::mesh::delaunay::tetrahedralize;
use crate::mesh::raster::{rasterize, rasterize_backward, MeshRasterOptions};

#[test]
fn the_logit_parametrization_inverts_and_differentiates() {
    for sdf in [-1.0, -0.4, 0.0, 0.3, 0.999] {
        assert!(
            (sdf_from_logit(logit_from_sdf(sdf)) - sdf).abs() < 1e-9,
            "{sdf}"
        );
    }
    assert!(
        (sdf_from_logit(logit_from_sdf(7.0)) - 1.0).abs() < 1e-9,
        "clamped to the band"
    );
    for x in [-3.0, -0.2, 0.0, 1.5] {
        let h = 1e-6;
        let fd = (sdf_from_logit(x + h) - sdf_from_logit(x - h)) / (2.0 * h);
        assert!((fd - sdf_from_logit_derivative(x)).abs() < 1e-8);
    }
    assert!(sdf_from_logit(-2.0) > 0.0, "a low occupancy is free space");
}

#[test]
fn the_most_opaque_are_used_in_index_order() {
    assert_eq!(select_used(&[0.1, 3.0, -1.0, 2.0], 2), vec![1, 3]);
    assert_eq!(select_used(&[0.1, 3.0], 5), vec![0, 1]);
}

/// A small scene: Gaussians spread in front of a camera, each with its centre inside and its
/// corners outside, and a tilted plane as the splats' depth.
struct Scene {
    means: Vec<f32>,
    log_scales: Vec<f32>,
    quats: Vec<f32>,
    sdf_logits: Vec<f32>,
    camera: Pinhole,
    cam_from_world: Isometry3<f64>,
    views: Vec<SurfaceView>,
    splat_depth: Vec<f64>,
}

fn scene() -> Scene {
    let centres = [
        [0.0, 0.0, 0.0],
        [0.35, 0.05, 0.1],
        [-0.3, 0.2, -0.05],
        [0.1, -0.32, 0.05],
    ];
    let mut s = Scene {
        means: centres.iter().flatten().map(|&v| v as f32).collect(),
        log_scales: vec![],
        quats: vec![],
        sdf_logits: vec![],
        camera: Pinhole {
            fx: 40.0,
            fy: 40.0,
            cx: 16.0,
            cy: 16.0,
            width: 32,
            height: 32,
        },
        cam_from_world: Isometry3::from_parts(
            Translation3::new(0.05, -0.02, 3.0),
            UnitQuaternion::from_euler_angles(0.1, -0.15, 0.05),
        ),
        views: vec![],
        splat_depth: vec![],
    };
    for k in 0..centres.len() {
        let f = k as f32;
        s.log_scales.extend([
            (0.1 + 0.02 * f).ln(),
            (0.08 + 0.01 * f).ln(),
            (0.12f32).ln(),
        ]);
        let q = UnitQuaternion::from_euler_angles(0.2 * f64::from(f), 0.3, -0.1);
        s.quats
            .extend([q.w, q.i, q.j, q.k].map(|v| (v * 1.3) as f32));
        for j in 0..9 {
            let inside = j == 0;
            let wobble = 0.3 * ((k * 9 + j) as f32 * 0.7).sin();
            s.sdf_logits
                .push(if inside { 2.0 + wobble } else { -1.5 + wobble });
        }
    }
    s.views.push(SurfaceView {
        name: "v".into(),
        cam_from_world: s.cam_from_world,
        camera: s.camera,
    });
    s.splat_depth = (0..32 * 32)
        .map(|p| 2.9 + 0.004 * (p % 32) as f64 + 0.002 * (p / 32) as f64)
        .collect();
    s
}

/// The chain's loss (L_MD + L_MN through the f64 reference rasterizer) and its gradients.
fn loss_and_grads(
    s: &Scene,
    tets: &[[u32; 4]],
    used: &[usize],
    intervals: &[f64],
) -> (f64, GaussianGrads) {
    let geometry = Geometry {
        means: &s.means,
        log_scales: &s.log_scales,
        quats: &s.quats,
    };
    let pivots = pivot_set(&geometry, used, intervals);
    let sdf = used_sdf(&s.sdf_logits, used);
    let surface = extract(&pivots, &sdf, tets, false).unwrap();
    let mesh = &surface.mesh;
    let options = MeshRasterOptions::default();
    let raster = rasterize(
        &mesh.positions,
        &mesh.faces,
        &s.camera,
        &s.cam_from_world,
        &options,
    )
    .unwrap();
    let losses = image_losses(
        &raster.triangle,
        &raster.depth,
        &raster.normal,
        &s.splat_depth,
        &s.camera,
        &MeshLossOptions {
            depth_scale: 0.5,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(losses.covered > 20, "the mesh is seen: {}", losses.covered);
    let d_vertices = rasterize_backward(
        &mesh.positions,
        &mesh.faces,
        &s.camera,
        &s.cam_from_world,
        &raster,
        &losses.grad_mesh_depth,
        &losses.grad_mesh_normal,
    )
    .unwrap();
    let grads = backward(
        &geometry,
        &s.sdf_logits,
        used,
        &pivots,
        &surface,
        &d_vertices,
    )
    .unwrap();
    (losses.depth + losses.normal, grads)
}

#[test]
fn the_chain_matches_finite_differences() {
    let s = scene();
    let used = vec![0, 1, 3];
    let geometry = Geometry {
        means: &s.means,
        log_scales: &s.log_scales,
        quats: &s.quats,
    };
    let intervals = filter_intervals(&geometry, &used, &s.views, 0.2);
    assert!(intervals.iter().all(|&i| i > 0.0));
    let pivots = pivot_set(&geometry, &used, &intervals);
    let tets = tetrahedralize(&pivots.positions).unwrap().tets;
    let (_, grads) = loss_and_grads(&s, &tets, &used, &intervals);
    assert!(
        grads.means[6..9].iter().all(|&g| g == 0.0),
        "Gaussian 2 is not used"
    );
    // The loss jumps where a pixel changes triangle (no gradient there, as in nvdiffrast
    // without antialiasing), so a small step keeps most differences on one smooth piece; an
    // entry whose step crossed a jump disagrees, the rest must agree.
    let h = 2e-5f32;
    let (mut checked, mut agreed, mut nonzero) = (0, 0, 0);
    type Pick = fn(&mut Scene) -> &mut Vec<f32>;
    let groups: [(&str, Pick, &Vec<f64>); 4] = [
        ("means", |s| &mut s.means, &grads.means),
        ("log_scales", |s| &mut s.log_scales, &grads.log_scales),
        ("quats", |s| &mut s.quats, &grads.quats),
        ("sdf_logits", |s| &mut s.sdf_logits, &grads.sdf_logits),
    ];
    let mut worst = Vec::new();
    for (name, pick, analytic) in groups {
        let len = pick(&mut scene()).len();
        for e in (0..len).filter(|&e| !(6..9).contains(&e) || name != "means") {
            let mut plus = scene();
            pick(&mut plus)[e] += h;
            let mut minus = scene();
            pick(&mut minus)[e] -= h;
            let step = f64::from(pick(&mut plus)[e]) - f64::from(pick(&mut minus)[e]);
            let fd = (loss_and_grads(&plus, &tets, &used, &intervals).0
                - loss_and_grads(&minus, &tets, &used, &intervals).0)
                / step;
            let a = analytic[e];
            checked += 1;
            if (a - fd).abs() <= 1e-3 * a.abs().max(fd.abs()) + 1e-7 {
                agreed += 1;
            } else {
                worst.push(format!("{name}[{e}]: analytic {a:e}, fd {fd:e}"));
            }
            nonzero += usize::from(a.abs() > 1e-6);
        }
    }
    assert!(
        agreed * 100 >= checked * 97,
        "{agreed} of {checked} agree; {worst:#?}"
    );
    assert!(
        nonzero * 2 > checked,
        "{nonzero} of {checked} gradients are nonzero"
    );
}
