//! The GPU mesh rasterizer (forward and backward) against the f64 reference, on lavapipe.
//!
//! The reference runs on the GPU's own f32 inputs widened to f64 (positions, intrinsics), so
//! the two differ only in arithmetic precision. Pixels where the per-pixel rule is within a
//! relative margin of a discontinuity — a triangle whose normalized edge function is within
//! `EDGE_MARGIN` of 0 (edge ties), a grazing ray, a hit depth within `DEPTH_MARGIN` of the near
//! plane or of another triangle's hit — are left out of the id comparison and get zero
//! cotangents in the backward; the tests assert that such pixels are few.
//!
//! Tolerances, about 4× the maxima measured on lavapipe (Mesa 22.3.6, both visibility paths
//! alike): depth relative 1e-5 (measured 2.2e-6, the near-plane soup), normal components 1e-5
//! absolute (1.0e-6, the sphere), vertex gradients 2e-5 of the largest reference gradient
//! component (2.8e-6, the sphere; both atomics modes alike).

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::mesh::raster::gpu::{
    rasterize_backward_on_gpu, rasterize_on_gpu, AtomicsMode, BackwardMode, BackwardOptions,
    MeshImagesGpu, MeshRasterKernels, MeshView, UploadedMesh, Visibility,
};
use glomesh::mesh::raster::reference::{edge_functions, face_corners, pixel_ray, vertices_cam};
use glomesh::mesh::raster::shapes::{cube, jittered_sphere};
use glomesh::mesh::raster::{
    rasterize, rasterize_backward, MeshRasterOptions, Pinhole, RasterOutput, NO_TRIANGLE,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EDGE_MARGIN: f64 = 2e-4;
const DEPTH_MARGIN: f64 = 1e-4;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let options = GpuOptions::from_env().expect("GLOMESH_ADAPTER / WGPU_BACKEND");
    GpuContext::with_options(&options).expect("an adapter (lavapipe)")
}

fn f32_round(v: f64) -> f64 {
    v as f32 as f64
}

/// A camera with f32-exact intrinsics.
fn camera(width: usize, height: usize) -> Pinhole {
    Pinhole {
        fx: f32_round(0.95 * width as f64),
        fy: f32_round(0.9 * width as f64),
        cx: f32_round(width as f64 * 0.5 + 0.37),
        cy: f32_round(height as f64 * 0.5 - 0.21),
        width,
        height,
    }
}

struct Case {
    name: &'static str,
    positions: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
    pose: Isometry3<f64>,
    options: MeshRasterOptions,
}

impl Case {
    fn new(
        name: &'static str,
        positions: Vec<[f64; 3]>,
        faces: Vec<[u32; 3]>,
        pose: Isometry3<f64>,
        options: MeshRasterOptions,
    ) -> Self {
        Self {
            name,
            positions: positions.iter().map(|p| p.map(f32_round)).collect(),
            faces,
            pose,
            options,
        }
    }
}

fn pose(rng: &mut ChaCha8Rng, depth: f64) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.gen_range(-0.5..0.5),
        rng.gen_range(-0.5..0.5),
        rng.gen_range(-0.5..0.5),
    );
    Isometry3::new(
        Vector3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), depth),
        axis,
    )
}

/// Random triangles in the camera frame around the view axis at z ∈ [−1.5, 5]: many cross the
/// near plane, some lie behind the camera or off-image.
fn near_plane_soup(
    rng: &mut ChaCha8Rng,
    n: usize,
    pose: &Isometry3<f64>,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let world_from_cam = pose.inverse();
    let mut positions = Vec::new();
    for _ in 0..n {
        let c = Vector3::new(
            rng.gen_range(-3.0..3.0),
            rng.gen_range(-3.0..3.0),
            rng.gen_range(-1.5..5.0),
        );
        let size = rng.gen_range(0.3..2.0);
        for _ in 0..3 {
            let d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let p = world_from_cam * Point3::from(c + d * size);
            positions.push([p.x, p.y, p.z]);
        }
    }
    let faces = (0..n as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    (positions, faces)
}

fn cases() -> Vec<Case> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (cube_p, cube_f) = cube([0.0, 0.0, 0.0], 1.0);
    let cube_pose = glomesh_look_at(Vector3::new(2.5, -2.0, -3.5), Vector3::zeros());
    let (sphere_p, sphere_f) = jittered_sphere([0.1, -0.1, 0.0], 1.2, 14, 22, 0.12, 3);
    let sphere_pose = pose(&mut rng, 3.2);
    let soup_pose = pose(&mut rng, 0.0);
    let (soup_p, soup_f) = near_plane_soup(&mut rng, 90, &soup_pose);
    let z: Vec<[f64; 3]> = soup_f
        .iter()
        .map(|f| f.map(|v| vertices_cam(&soup_p[v as usize..=v as usize], &soup_pose)[0].z))
        .collect();
    let crossing = z
        .iter()
        .filter(|z| z.iter().any(|&z| z < 0.05) && z.iter().any(|&z| z > 0.05))
        .count();
    let behind = z.iter().filter(|z| z.iter().all(|&z| z < 0.0)).count();
    assert!(
        crossing >= 15 && behind >= 3,
        "soup: {crossing} crossing, {behind} behind"
    );
    vec![
        Case::new(
            "cube",
            cube_p,
            cube_f,
            cube_pose,
            MeshRasterOptions::default(),
        ),
        Case::new(
            "sphere",
            sphere_p,
            sphere_f,
            sphere_pose,
            MeshRasterOptions::default(),
        ),
        Case::new(
            "near-plane soup",
            soup_p,
            soup_f,
            soup_pose,
            MeshRasterOptions {
                near: 0.05,
                far: 4.5,
            },
        ),
    ]
}

/// `cam_from_world` of a camera at `centre` looking at `target`.
fn glomesh_look_at(centre: Vector3<f64>, target: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - centre).normalize();
    let x = Vector3::y().cross(&z).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]));
    let rotation = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
    Isometry3::from_parts((rotation * -centre).into(), rotation)
}

/// Pixels where the rule is within the margins of a discontinuity (module docs).
fn ambiguous_pixels(case: &Case, cam: &Pinhole) -> Vec<bool> {
    let vertices = vertices_cam(&case.positions, &case.pose);
    let tris: Vec<_> = case
        .faces
        .iter()
        .map(|f| face_corners(&vertices, f))
        .collect();
    (0..cam.width * cam.height)
        .map(|p| {
            let ray = pixel_ray(cam, p % cam.width, p / cam.width);
            let mut depths = Vec::new();
            for tri in &tris {
                let a = edge_functions(tri, &ray);
                let scale = a.iter().map(|x| x.abs()).sum::<f64>();
                if scale == 0.0 {
                    continue;
                }
                let sum = a.iter().sum::<f64>();
                let clear_miss = a
                    .iter()
                    .any(|&x| x * sum < -EDGE_MARGIN * scale * sum.abs());
                if clear_miss {
                    continue;
                }
                if a.iter().any(|&x| x.abs() < EDGE_MARGIN * scale)
                    || sum.abs() < EDGE_MARGIN * scale
                {
                    return true;
                }
                let n = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
                let z = n.dot(&tri[0]) / n.dot(&ray);
                let (near, far) = (case.options.near, case.options.far);
                if (z - near).abs() < DEPTH_MARGIN * near.max(z.abs())
                    || (z - far).abs() < DEPTH_MARGIN * far
                {
                    return true;
                }
                if z > near && z < far {
                    depths.push(z);
                }
            }
            depths.sort_by(f64::total_cmp);
            depths.windows(2).any(|w| w[1] - w[0] < DEPTH_MARGIN * w[0])
        })
        .collect()
}

struct Errors {
    depth_rel: f64,
    normal: f64,
    compared_hits: usize,
}

fn compare_forward(
    case: &Case,
    reference: &RasterOutput,
    gpu: &MeshImagesGpu,
    ambiguous: &[bool],
    what: &str,
) -> Errors {
    let mut errors = Errors {
        depth_rel: 0.0,
        normal: 0.0,
        compared_hits: 0,
    };
    for (p, _) in ambiguous.iter().enumerate().filter(|(_, &a)| !a) {
        assert_eq!(
            gpu.triangle[p], reference.triangle[p],
            "{} {what}: pixel {p} triangle",
            case.name
        );
        if reference.triangle[p] == NO_TRIANGLE {
            assert_eq!(
                (gpu.depth[p], gpu.normal[p]),
                (0.0, [0.0; 4]),
                "{} {what}: pixel {p} empty",
                case.name
            );
            continue;
        }
        errors.compared_hits += 1;
        let z = reference.depth[p];
        errors.depth_rel = errors
            .depth_rel
            .max((f64::from(gpu.depth[p]) - z).abs() / z);
        for k in 0..3 {
            errors.normal = errors
                .normal
                .max((f64::from(gpu.normal[p][k]) - reference.normal[p][k]).abs());
        }
        assert_eq!(gpu.normal[p][3], 0.0);
    }
    errors
}

#[test]
fn forward_matches_reference_on_cube_sphere_and_near_plane_soup() {
    let ctx = context();
    let kernels = MeshRasterKernels::new(&ctx).unwrap();
    let cam = camera(72, 54);
    let mut modes = vec![Visibility::TwoPass32];
    if ctx.features().u64_atomic_min_max {
        modes.push(Visibility::U64Atomic);
    }
    for case in cases() {
        let reference = rasterize(
            &case.positions,
            &case.faces,
            &cam,
            &case.pose,
            &case.options,
        )
        .unwrap();
        let ambiguous = ambiguous_pixels(&case, &cam);
        let excluded = ambiguous.iter().filter(|&&a| a).count();
        let hits = reference
            .triangle
            .iter()
            .filter(|&&t| t != NO_TRIANGLE)
            .count();
        let distinct: std::collections::HashSet<_> = reference.triangle.iter().collect();
        assert!(
            excluded * 10 < hits,
            "{}: {excluded} ambiguous pixels of {hits} hits",
            case.name
        );
        assert!(
            hits > cam.width * cam.height / 5 && distinct.len() > 6,
            "{}: {hits} hits, {} ids",
            case.name,
            distinct.len()
        );
        let mesh = UploadedMesh::new(&ctx, &case.positions, &case.faces).unwrap();
        for &mode in &modes {
            let gpu =
                rasterize_on_gpu(&ctx, &kernels, &mesh, &cam, &case.pose, &case.options, mode)
                    .unwrap();
            let e = compare_forward(&case, &reference, &gpu, &ambiguous, &format!("{mode:?}"));
            println!(
                "{} {mode:?}: {} hits compared, {excluded} ambiguous; max depth rel err {:.2e}, normal {:.2e}",
                case.name, e.compared_hits, e.depth_rel, e.normal
            );
            assert!(
                e.depth_rel < 1e-5,
                "{} {mode:?}: depth rel err {:e}",
                case.name,
                e.depth_rel
            );
            assert!(
                e.normal < 1e-5,
                "{} {mode:?}: normal err {:e}",
                case.name,
                e.normal
            );
        }
    }
}

fn random_cotangents(
    rng: &mut ChaCha8Rng,
    reference: &RasterOutput,
    ambiguous: &[bool],
) -> (Vec<f64>, Vec<[f64; 3]>) {
    let live = |p: usize| reference.triangle[p] != NO_TRIANGLE && !ambiguous[p];
    let n = reference.triangle.len();
    let depth = (0..n)
        .map(|p| {
            if live(p) {
                rng.gen_range(-1.0..1.0)
            } else {
                0.0
            }
        })
        .collect();
    let normal = (0..n)
        .map(|p| {
            if live(p) {
                [0; 3].map(|_| rng.gen_range(-1.0..1.0))
            } else {
                [0.0; 3]
            }
        })
        .collect();
    (depth, normal)
}

#[test]
fn backward_matches_reference_on_random_cotangents() {
    let ctx = context();
    let kernels = MeshRasterKernels::new(&ctx).unwrap();
    let cam = camera(64, 48);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut atomics = vec![AtomicsMode::CompareExchange];
    if ctx.features().f32_atomics {
        atomics.push(AtomicsMode::Native);
    }
    let modes: Vec<BackwardOptions> = [BackwardMode::TriangleGather, BackwardMode::PixelAtomics]
        .into_iter()
        .flat_map(|mode| {
            atomics
                .iter()
                .map(move |&atomics| BackwardOptions { mode, atomics })
        })
        .collect();
    for case in cases() {
        let reference = rasterize(
            &case.positions,
            &case.faces,
            &cam,
            &case.pose,
            &case.options,
        )
        .unwrap();
        let ambiguous = ambiguous_pixels(&case, &cam);
        let (gd, gn) = random_cotangents(&mut rng, &reference, &ambiguous);
        let expected = rasterize_backward(
            &case.positions,
            &case.faces,
            &cam,
            &case.pose,
            &reference,
            &gd,
            &gn,
        )
        .unwrap();
        let scale = expected
            .iter()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0, "{}: no gradient", case.name);
        let mesh = UploadedMesh::new(&ctx, &case.positions, &case.faces).unwrap();
        let gd32: Vec<f32> = gd.iter().map(|&v| v as f32).collect();
        let gn32: Vec<[f32; 3]> = gn.iter().map(|g| g.map(|v| v as f32)).collect();
        for &mode in &modes {
            let (_, grads) = rasterize_backward_on_gpu(
                &ctx,
                &kernels,
                &mesh,
                &cam,
                &case.pose,
                &case.options,
                &gd32,
                &gn32,
                mode,
            )
            .unwrap();
            let worst = grads
                .iter()
                .zip(&expected)
                .flat_map(|(g, e)| (0..3).map(move |k| (f64::from(g[k]) - e[k]).abs()))
                .fold(0.0f64, f64::max);
            println!(
                "{} {:?}/{:?}: max |Δgrad| {:.2e} of max |grad| {scale:.3e}",
                case.name, mode.mode, mode.atomics, worst
            );
            assert!(
                worst < 2e-5 * scale,
                "{} {mode:?}: gradient error {worst:e} (scale {scale:e})",
                case.name
            );
        }
    }
}

#[test]
fn frames_are_reused_empty_meshes_and_bad_inputs() {
    let ctx = context();
    let kernels = MeshRasterKernels::new(&ctx).unwrap();
    let (p, f) = cube([0.0, 0.0, 4.0], 1.0);
    let mesh = UploadedMesh::new(&ctx, &p, &f).unwrap();
    let options = MeshRasterOptions::default();
    let mut frame = kernels.frame(&ctx);
    // Small, then larger, then small again through one frame: each matches the reference.
    for size in [(16, 12), (40, 30), (16, 12)] {
        let cam = camera(size.0, size.1);
        let mut encoder = ctx.encoder("reuse");
        kernels
            .encode_forward(
                &ctx,
                &mut encoder,
                &mut frame,
                mesh.buffers(),
                MeshView {
                    camera: &cam,
                    cam_from_world: &Isometry3::identity(),
                    options: &options,
                },
                Visibility::best_for(&ctx),
            )
            .unwrap();
        let gpu = kernels.read_images(&ctx, encoder, &frame).unwrap();
        let reference = rasterize(&p, &f, &cam, &Isometry3::identity(), &options).unwrap();
        let centre = (size.1 / 2) * size.0 + size.0 / 2;
        assert_eq!(gpu.triangle.len(), size.0 * size.1);
        assert_eq!(gpu.triangle[centre], reference.triangle[centre]);
        assert!((f64::from(gpu.depth[centre]) - 3.0).abs() < 1e-6);
    }
    let empty = UploadedMesh::new(&ctx, &p, &[]).unwrap();
    let cam = camera(8, 8);
    let gpu = rasterize_on_gpu(
        &ctx,
        &kernels,
        &empty,
        &cam,
        &Isometry3::identity(),
        &options,
        Visibility::TwoPass32,
    )
    .unwrap();
    assert!(gpu.triangle.iter().all(|&t| t == NO_TRIANGLE));
    assert!(UploadedMesh::new(&ctx, &p, &[[0, 1, 8]]).is_err());
    let bad = MeshRasterOptions {
        near: -1.0,
        far: 1.0,
    };
    assert!(rasterize_on_gpu(
        &ctx,
        &kernels,
        &mesh,
        &cam,
        &Isometry3::identity(),
        &bad,
        Visibility::TwoPass32
    )
    .is_err());
    let short = vec![0.0f32; 3];
    assert!(rasterize_backward_on_gpu(
        &ctx,
        &kernels,
        &mesh,
        &cam,
        &Isometry3::identity(),
        &options,
        &short,
        &[[0.0; 3]; 64],
        BackwardOptions::best_for(&ctx)
    )
    .is_err());
}
