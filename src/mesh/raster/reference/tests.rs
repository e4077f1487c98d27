use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::mesh::raster::shapes::{cube, jittered_sphere};

fn camera(width: usize, height: usize) -> Pinhole {
    Pinhole {
        fx: 0.9 * width as f64,
        fy: 0.95 * width as f64,
        cx: width as f64 * 0.5 + 0.3,
        cy: height as f64 * 0.5 - 0.2,
        width,
        height,
    }
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.gen_range(-0.3..0.3),
        rng.gen_range(-0.3..0.3),
        rng.gen_range(-0.3..0.3),
    );
    Isometry3::new(
        Vector3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), 0.0),
        axis,
    )
}

/// Random triangles of 0.2–1.5 units around the camera's view axis at z ∈ [−1, 6] in the camera
/// frame (some behind the camera, some crossing the near plane, some off-image).
fn random_soup(
    rng: &mut ChaCha8Rng,
    n: usize,
    pose: &Isometry3<f64>,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let world_from_cam = pose.inverse();
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for t in 0..n {
        let c = Vector3::new(
            rng.gen_range(-2.5..2.5),
            rng.gen_range(-2.5..2.5),
            rng.gen_range(-1.0..6.0),
        );
        let size = rng.gen_range(0.2..1.5);
        for _ in 0..3 {
            let d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let p = world_from_cam * nalgebra::Point3::from(c + d * size);
            positions.push([p.x, p.y, p.z]);
        }
        let b = 3 * t as u32;
        faces.push([b, b + 1, b + 2]);
    }
    (positions, faces)
}

#[test]
fn boxes_match_brute_force_on_soups_crossing_the_near_plane() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cam = camera(40, 30);
    let options = MeshRasterOptions {
        near: 0.05,
        far: 5.5,
    };
    let mut crossing = 0;
    for _ in 0..4 {
        let pose = random_pose(&mut rng);
        let (p, f) = random_soup(&mut rng, 60, &pose);
        let vertices = vertices_cam(&p, &pose);
        crossing += f
            .iter()
            .filter(|face| {
                let z = face.map(|v| vertices[v as usize].z);
                z.iter().any(|&z| z < options.near) && z.iter().any(|&z| z > options.near)
            })
            .count();
        let boxed = rasterize(&p, &f, &cam, &pose, &options).unwrap();
        let brute = rasterize_brute_force(&p, &f, &cam, &pose, &options).unwrap();
        assert_eq!(boxed, brute);
        let hits = boxed.triangle.iter().filter(|&&t| t != NO_TRIANGLE).count();
        assert!(hits > cam.width * cam.height / 8, "{hits} hits");
    }
    assert!(
        crossing > 10,
        "only {crossing} triangles cross the near plane"
    );
}

#[test]
fn depth_is_the_perspective_correct_interpolation_and_the_plane_depth() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cam = camera(24, 20);
    let options = MeshRasterOptions::default();
    let pose = random_pose(&mut rng);
    let (p, f) = random_soup(&mut rng, 30, &pose);
    let out = rasterize(&p, &f, &cam, &pose, &options).unwrap();
    let vertices = vertices_cam(&p, &pose);
    let mut checked = 0;
    let mut screen = 0;
    for j in 0..cam.height {
        for i in 0..cam.width {
            let px = j * cam.width + i;
            if !out.is_hit(px) {
                continue;
            }
            let tri = face_corners(&vertices, &f[out.triangle[px] as usize]);
            let ray = pixel_ray(&cam, i, j);
            let hit = ray_hit(&tri, &ray, &options).unwrap();
            let b = hit.barycentric;
            // 3D barycentrics: the hit point, and its z the interpolated vertex z.
            let point = tri[0] * b[0] + tri[1] * b[1] + tri[2] * b[2];
            assert!((point - ray * out.depth[px]).norm() < 1e-9 * (1.0 + point.norm()));
            if tri.iter().all(|p| p.z > 0.0) {
                // Screen-space weights w_k = b_k z_k / z sum to 1, interpolate the projected
                // corners to the pixel centre and 1/z linearly: perspective-correct.
                let z = out.depth[px];
                let w: Vec<f64> = (0..3).map(|k| b[k] * tri[k].z / z).collect();
                assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                let inv_z: f64 = (0..3).map(|k| w[k] / tri[k].z).sum();
                assert!((1.0 / inv_z - z).abs() < 1e-9 * z);
                let centre: Vector3<f64> = (0..3).map(|k| tri[k] / tri[k].z * w[k]).sum();
                assert!((centre - ray).norm() < 1e-9 * (1.0 + ray.norm()));
                screen += 1;
            }
            assert!(out.depth[px] > options.near);
            checked += 1;
        }
    }
    assert!(checked > 50 && screen > 20, "{checked} {screen}");
}

#[test]
fn cube_front_face_depth_and_normal() {
    let cam = camera(32, 32);
    let (p, f) = cube([0.0, 0.0, 5.0], 1.0);
    let out = rasterize(
        &p,
        &f,
        &cam,
        &Isometry3::identity(),
        &MeshRasterOptions::default(),
    )
    .unwrap();
    // The pixel nearest the principal point sees the −z face at depth 4, normal (0, 0, −1).
    let centre = 16 * 32 + 15;
    assert!(out.is_hit(centre));
    assert!((out.depth[centre] - 4.0).abs() < 1e-12);
    assert_eq!(out.normal[centre], [0.0, 0.0, -1.0]);
    assert!([8, 9].contains(&out.triangle[centre]));
    // The cube spans ±1/4 of the focal around the axis: the corner pixel is empty.
    assert!(!out.is_hit(0));
    // Near plane beyond the front face: the pixel sees the back (+z) face from inside.
    let inside = rasterize(
        &p,
        &f,
        &cam,
        &Isometry3::identity(),
        &MeshRasterOptions {
            near: 4.5,
            far: 100.0,
        },
    )
    .unwrap();
    assert!((inside.depth[centre] - 6.0).abs() < 1e-12);
    assert_eq!(inside.normal[centre], [0.0, 0.0, 1.0]);
}

/// Pixels whose hit is at least `margin` (barycentric) inside its triangle and `margin` (depth)
/// in front of every other hit: a perturbation of the vertices by much less keeps the id.
fn interior_pixels(
    p: &[[f64; 3]],
    f: &[[u32; 3]],
    cam: &Pinhole,
    pose: &Isometry3<f64>,
    out: &RasterOutput,
    margin: f64,
) -> Vec<bool> {
    let vertices = vertices_cam(p, pose);
    let loose = MeshRasterOptions {
        near: 1e-9,
        far: f64::INFINITY,
    };
    (0..cam.width * cam.height)
        .map(|px| {
            if !out.is_hit(px) {
                return false;
            }
            let ray = pixel_ray(cam, px % cam.width, px / cam.width);
            let own = ray_hit(
                &face_corners(&vertices, &f[out.triangle[px] as usize]),
                &ray,
                &loose,
            )
            .unwrap();
            own.barycentric.iter().all(|&b| b > margin)
                && own.depth > 0.01 + margin
                && f.iter().enumerate().all(|(t, face)| {
                    t == out.triangle[px] as usize
                        || ray_hit(&face_corners(&vertices, face), &ray, &loose)
                            .is_none_or(|h| h.depth > own.depth + margin)
                })
        })
        .collect()
}

fn loss(
    p: &[[f64; 3]],
    f: &[[u32; 3]],
    cam: &Pinhole,
    pose: &Isometry3<f64>,
    gd: &[f64],
    gn: &[[f64; 3]],
    ids: &[u32],
) -> f64 {
    let out = rasterize(p, f, cam, pose, &MeshRasterOptions::default()).unwrap();
    (0..out.depth.len())
        .filter(|&px| gd[px] != 0.0 || gn[px] != [0.0; 3])
        .map(|px| {
            assert_eq!(
                out.triangle[px], ids[px],
                "the perturbation changed visibility"
            );
            gd[px] * out.depth[px] + (0..3).map(|k| gn[px][k] * out.normal[px][k]).sum::<f64>()
        })
        .sum()
}

#[test]
fn backward_matches_finite_differences_on_random_meshes() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cam = camera(28, 22);
    for (trial, (p, f)) in [
        jittered_sphere([0.1, -0.2, 4.0], 1.3, 5, 7, 0.15, 1),
        jittered_sphere([0.0, 0.1, 3.0], 1.0, 4, 6, 0.3, 2),
    ]
    .into_iter()
    .enumerate()
    {
        let pose = random_pose(&mut rng);
        let out = rasterize(&p, &f, &cam, &pose, &MeshRasterOptions::default()).unwrap();
        let keep = interior_pixels(&p, &f, &cam, &pose, &out, 1e-3);
        let kept = keep.iter().filter(|&&k| k).count();
        assert!(kept > 100, "trial {trial}: only {kept} interior pixels");
        let gd: Vec<f64> = keep
            .iter()
            .map(|&k| if k { rng.gen_range(-1.0..1.0) } else { 0.0 })
            .collect();
        let gn: Vec<[f64; 3]> = keep
            .iter()
            .map(|&k| {
                if k {
                    [0; 3].map(|_| rng.gen_range(-1.0..1.0))
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        let grads = rasterize_backward(&p, &f, &cam, &pose, &out, &gd, &gn).unwrap();
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for v in 0..p.len() {
            for c in 0..3 {
                let mut plus = p.clone();
                plus[v][c] += h;
                let mut minus = p.clone();
                minus[v][c] -= h;
                let fd = (loss(&plus, &f, &cam, &pose, &gd, &gn, &out.triangle)
                    - loss(&minus, &f, &cam, &pose, &gd, &gn, &out.triangle))
                    / (2.0 * h);
                let err = (fd - grads[v][c]).abs() / (1.0 + fd.abs());
                worst = worst.max(err);
            }
        }
        assert!(
            worst < 1e-5,
            "trial {trial}: worst relative FD error {worst:e}"
        );
    }
}

#[test]
fn bad_inputs_are_errors() {
    let cam = camera(8, 8);
    let pose = Isometry3::identity();
    let options = MeshRasterOptions::default();
    let tri = vec![[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]];
    assert!(matches!(
        rasterize(&tri, &[[0, 1, 3]], &cam, &pose, &options),
        Err(MeshRasterError::FaceIndex {
            face: 0,
            vertex: 3,
            ..
        })
    ));
    let mut nan = tri.clone();
    nan[1][2] = f64::NAN;
    assert!(matches!(
        rasterize(&nan, &[[0, 1, 2]], &cam, &pose, &options),
        Err(MeshRasterError::NonFiniteVertex { vertex: 1, .. })
    ));
    let bad = MeshRasterOptions {
        near: 0.0,
        far: 1.0,
    };
    assert!(rasterize(&tri, &[[0, 1, 2]], &cam, &pose, &bad).is_err());
    let out = rasterize(&tri, &[[0, 1, 2]], &cam, &pose, &options).unwrap();
    assert!(matches!(
        rasterize_backward(
            &tri,
            &[[0, 1, 2]],
            &cam,
            &pose,
            &out,
            &[0.0; 3],
            &[[0.0; 3]; 64]
        ),
        Err(MeshRasterError::Shape { .. })
    ));
}
