use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn camera() -> Pinhole {
    Pinhole {
        fx: 14.0,
        fy: 15.0,
        cx: 6.3,
        cy: 4.8,
        width: 12,
        height: 9,
    }
}

/// A smooth, tilted, bumpy depth map in [2, 4].
fn bumpy_depth(cam: &Pinhole, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let (a, b) = (rng.gen_range(-0.1..0.1), rng.gen_range(-0.1..0.1));
    (0..cam.width * cam.height)
        .map(|p| {
            let (i, j) = ((p % cam.width) as f64, (p / cam.width) as f64);
            3.0 + a * i
                + b * j
                + 0.2 * (0.7 * i).sin() * (0.5 * j).cos()
                + rng.gen_range(-0.02..0.02)
        })
        .collect()
}

fn unit(rng: &mut ChaCha8Rng) -> [f64; 3] {
    let v: Vector3<f64> = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let u = v / v.norm();
    [u.x, u.y, u.z]
}

fn fd_check(name: &str, analytic: &[f64], x: &[f64], f: impl Fn(&[f64]) -> f64) {
    let h = 1e-6;
    for k in 0..x.len() {
        let mut plus = x.to_vec();
        plus[k] += h;
        let mut minus = x.to_vec();
        minus[k] -= h;
        let fd = (f(&plus) - f(&minus)) / (2.0 * h);
        let err = (fd - analytic[k]).abs();
        assert!(
            err < 1e-7 + 1e-5 * fd.abs(),
            "{name}[{k}]: fd {fd:e} analytic {:e}",
            analytic[k]
        );
    }
}

#[test]
fn depth_loss_value_and_cotangents() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = 40;
    let options = MeshLossOptions {
        depth_scale: 2.5,
        ..Default::default()
    };
    let dm: Vec<f64> = (0..n).map(|_| rng.gen_range(1.0..3.0)).collect();
    let ds: Vec<f64> = (0..n).map(|_| rng.gen_range(1.0..3.0)).collect();
    let mask: Vec<bool> = (0..n).map(|k| k % 5 != 0).collect();
    let out = depth_loss(&dm, &ds, &mask, &options).unwrap();
    let direct: f64 = (0..n)
        .filter(|&p| mask[p])
        .map(|p| (1.0 + (dm[p] - ds[p]).abs() / 2.5).ln())
        .sum::<f64>()
        * 0.05
        / n as f64;
    assert!((out.value - direct).abs() < 1e-15);
    assert!(out
        .grad_mesh_depth
        .iter()
        .zip(&mask)
        .all(|(g, &m)| m || *g == 0.0));
    fd_check("dL/dDm", &out.grad_mesh_depth, &dm, |x| {
        depth_loss(x, &ds, &mask, &options).unwrap().value
    });
    fd_check("dL/dDs", &out.grad_splat_depth, &ds, |x| {
        depth_loss(&dm, x, &mask, &options).unwrap().value
    });
    assert!(depth_loss(&dm, &ds[1..], &mask, &options).is_err());
}

#[test]
fn normal_loss_value_and_cotangents() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let n = 30;
    let options = MeshLossOptions::default();
    let nm: Vec<[f64; 3]> = (0..n).map(|_| unit(&mut rng)).collect();
    let ns: Vec<[f64; 3]> = (0..n).map(|_| unit(&mut rng)).collect();
    let mask: Vec<bool> = (0..n).map(|k| k % 4 != 1).collect();
    let out = normal_loss(&nm, &ns, &mask, &options).unwrap();
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let direct: f64 = (0..n)
        .filter(|&p| mask[p])
        .map(|p| 1.0 - dot(&nm[p], &ns[p]).abs())
        .sum::<f64>()
        * 0.05
        / n as f64;
    assert!((out.value - direct).abs() < 1e-15);
    let flat = |v: &[[f64; 3]]| v.as_flattened().to_vec();
    let unflat = |x: &[f64]| {
        x.chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect::<Vec<_>>()
    };
    fd_check("dL/dNm", &flat(&out.grad_mesh_normal), &flat(&nm), |x| {
        normal_loss(&unflat(x), &ns, &mask, &options).unwrap().value
    });
    fd_check("dL/dNs", &flat(&out.grad_splat_normal), &flat(&ns), |x| {
        normal_loss(&nm, &unflat(x), &mask, &options).unwrap().value
    });
}

#[test]
fn depth_normals_of_a_plane_are_its_normal_facing_the_camera() {
    let cam = camera();
    // The plane n·X = d with n = (0.3, −0.2, −1) normalized (facing the camera), d = −3.
    let n = Vector3::new(0.3, -0.2, -1.0).normalize();
    let depth: Vec<f64> = (0..cam.width * cam.height)
        .map(|p| -3.0 / n.dot(&pixel_ray(&cam, p % cam.width, p / cam.width)))
        .collect();
    let normals = depth_normals(&depth, &cam).unwrap();
    for (i, j, p) in interior(&cam) {
        let got = Vector3::from(normals[p]);
        assert!((got - n).norm() < 1e-12, "pixel ({i}, {j}): {got:?}");
    }
    assert_eq!(normals[0], [0.0; 3]);
    assert_eq!(normals[cam.width * cam.height - 1], [0.0; 3]);
}

#[test]
fn depth_normals_vjp_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cam = camera();
    let depth = bumpy_depth(&cam, &mut rng);
    let g: Vec<[f64; 3]> = (0..depth.len())
        .map(|_| [0; 3].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    let grad = depth_normals_vjp(&depth, &cam, &g).unwrap();
    fd_check("dN/dD", &grad, &depth, |x| {
        let normals = depth_normals(x, &cam).unwrap();
        normals
            .iter()
            .zip(&g)
            .map(|(n, g)| n[0] * g[0] + n[1] * g[1] + n[2] * g[2])
            .sum()
    });
}

#[test]
fn normal_loss_through_depth_normals_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let cam = camera();
    let ds = bumpy_depth(&cam, &mut rng);
    let nm: Vec<[f64; 3]> = (0..ds.len()).map(|_| unit(&mut rng)).collect();
    let mask: Vec<bool> = (0..ds.len()).map(|p| p % 7 != 3).collect();
    let options = MeshLossOptions::default();
    let total = |d: &[f64]| {
        let ns = depth_normals(d, &cam).unwrap();
        normal_loss(&nm, &ns, &mask, &options).unwrap().value
    };
    let ns = depth_normals(&ds, &cam).unwrap();
    let out = normal_loss(&nm, &ns, &mask, &options).unwrap();
    let grad = depth_normals_vjp(&ds, &cam, &out.grad_splat_normal).unwrap();
    fd_check("dL_MN/dDs", &grad, &ds, total);
}
