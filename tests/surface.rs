//! The mesh of a splat scene (`glomesh::surface`): a sphere of Gaussians, rendered by the f64
//! reference from cameras around it, meshed by pivots → Delaunay → TSDF → marching tets; and
//! `glomesh mesh` on a short training run of lund-mini.

use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;

use glomesh::mesh::read_mesh;
use glomesh::mesh::TriMesh;
use glomesh::splat::camera::{Pinhole, RenderOptions};
use glomesh::splat::render_views::CpuReference;
use glomesh::splat::sh::SH_COEFFS_MAX;
use glomesh::splat::Gaussians;
use glomesh::surface::{extract_surface, without_small_components, SurfaceOptions, SurfaceView};
use nalgebra::Vector3;

mod support;

/// `n` Gaussians on the unit sphere (Fibonacci points), isotropic σ, opaque, mid-grey.
fn sphere_scene(n: usize, sigma: f64) -> Gaussians {
    let mut g = Gaussians::empty(0);
    let golden = PI * (3.0 - 5f64.sqrt());
    for i in 0..n {
        let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - y * y).sqrt();
        let a = golden * i as f64;
        let mean = Vector3::new(r * a.cos(), y, r * a.sin());
        g.push(
            mean,
            Vector3::repeat(sigma.ln()),
            [1.0, 0.0, 0.0, 0.0],
            4.0,
            [[0.0; 3]; SH_COEFFS_MAX],
        );
    }
    g
}

/// Cameras on a ring of radius 3 (and two above and below), looking at the origin.
fn ring_views(size: usize) -> Vec<SurfaceView> {
    let camera = Pinhole {
        fx: size as f64,
        fy: size as f64,
        cx: size as f64 / 2.0,
        cy: size as f64 / 2.0,
        width: size,
        height: size,
    };
    let mut centres: Vec<Vector3<f64>> = (0..8)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / 8.0;
            Vector3::new(3.0 * a.cos(), 0.4 * (k as f64 - 3.5) / 3.5, 3.0 * a.sin())
        })
        .collect();
    centres.push(Vector3::new(0.3, 3.0, 0.2));
    centres.push(Vector3::new(-0.2, -3.0, 0.3));
    centres
        .iter()
        .enumerate()
        .map(|(k, c)| SurfaceView {
            name: format!("view{k}"),
            cam_from_world: support::look_at(*c, Vector3::zeros()),
            camera,
        })
        .collect()
}

#[test]
fn a_sphere_of_gaussians_meshes_to_the_sphere() {
    let gaussians = sphere_scene(300, 0.08);
    let views = ring_views(40);
    let options = SurfaceOptions::default();
    let (mesh, stats) = extract_surface(
        &gaussians,
        &views,
        &RenderOptions::default(),
        &mut CpuReference,
        &options,
    )
    .unwrap();
    eprintln!("{stats:?}");
    assert_eq!(stats.pivots, 9 * 300);
    assert!(stats.faces > 300, "{} faces", stats.faces);
    // The level set lies between a Gaussian's centre pivot (on the sphere) and its box corners
    // (3σ√3 ≈ 0.42 away), crossing where the fused SDF changes sign: near the surface.
    let mut radial: Vec<f64> = mesh
        .positions
        .iter()
        .map(|p| (Vector3::from(*p).norm() - 1.0).abs())
        .collect();
    radial.sort_by(f64::total_cmp);
    let median = radial[radial.len() / 2];
    let worst = radial[radial.len() - 1];
    eprintln!("|r − 1|: median {median:.4}, max {worst:.4}");
    assert!(median < 0.1, "median distance from the sphere {median}");
    assert!(worst < 0.45, "a vertex {worst} from the sphere");
    // Colours come from the Gaussians' base colour (SH DC 0: mid-grey).
    let colors = mesh.colors.as_ref().unwrap();
    assert!(colors
        .iter()
        .all(|c| c.iter().all(|&v| (v - 0.5).abs() < 1e-9)));
    assert!(mesh.validate().is_ok());
}

#[test]
fn small_components_go_and_the_rest_is_compacted() {
    let mut mesh = TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [5.0, 5.0, 5.0],
            [6.0, 5.0, 5.0],
            [5.0, 6.0, 5.0],
        ],
        vec![[0, 1, 2], [1, 3, 2], [4, 5, 6]],
    );
    mesh.colors = Some((0..7).map(|i| [i as f64 / 10.0; 3]).collect());
    let kept = without_small_components(&mesh, 2);
    assert_eq!(kept.faces, vec![[0, 1, 2], [1, 3, 2]]);
    assert_eq!(kept.positions, mesh.positions[..4].to_vec());
    assert_eq!(kept.colors.unwrap(), mesh.colors.unwrap()[..4].to_vec());
}

fn glomesh(args: &[&str]) -> std::process::Output {
    let runtime = tempfile::tempdir().unwrap();
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .env("XDG_RUNTIME_DIR", runtime.path())
        .output()
        .expect("glomesh runs")
}

#[test]
fn glomesh_mesh_writes_a_mesh_and_its_report_from_a_run() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini");
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let (model, images) = (fixture.join("sparse/0"), fixture.join("images"));
    let out = glomesh(&[
        "train",
        "--model",
        model.to_str().unwrap(),
        "--images",
        images.to_str().unwrap(),
        "--output",
        run.to_str().unwrap(),
        "--steps",
        "30",
        "--downscale",
        "8",
        "--eval-every",
        "0",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for ext in ["obj", "glb", "ply"] {
        let mesh_path = dir.path().join(format!("mesh.{ext}"));
        let out = glomesh(&[
            "mesh",
            "--run",
            run.to_str().unwrap(),
            "--output",
            mesh_path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mesh = read_mesh(&mesh_path).unwrap();
        assert!(mesh.faces.len() > 100, "{ext}: {} faces", mesh.faces.len());
        let report = dir.path().join(format!("mesh.{ext}.quality.json"));
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
        assert!(report.to_string().contains("faces_per_gaussian"));
        assert!(dir
            .path()
            .join(format!("mesh.{ext}.quality.html"))
            .is_file());
    }
    // Holes of up to 64 edges closed: no more boundary edges than without.
    let open = dir.path().join("open.obj");
    let closed = dir.path().join("closed.obj");
    for (path, extra) in [(&open, "0"), (&closed, "64")] {
        let out = glomesh(&[
            "mesh",
            "--run",
            run.to_str().unwrap(),
            "--output",
            path.to_str().unwrap(),
            "--fill-holes",
            extra,
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let boundary = |p: &Path| {
        let mesh = read_mesh(p).unwrap();
        glomesh::mesh::trimesh::boundary_and_non_manifold_edges(&mesh.faces).0
    };
    assert!(
        boundary(&closed) <= boundary(&open),
        "{} > {}",
        boundary(&closed),
        boundary(&open)
    );
    // The mesh may not replace the run's own splats; a pivot budget below one Gaussian is refused.
    let splats = run.join("splats.ply");
    let out = glomesh(&[
        "mesh",
        "--run",
        run.to_str().unwrap(),
        "--output",
        splats.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--output"), "{err}");
    let out = glomesh(&[
        "mesh",
        "--run",
        run.to_str().unwrap(),
        "--output",
        "x.obj",
        "--max-pivots",
        "8",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("at least 9"), "{err}");
    // Every numeric option is range-checked, in one line naming it.
    for (flag, value, needle) in [
        ("--truncation", "50", "--truncation 50: must lie in (0, 1]"),
        (
            "--fill-holes",
            "2",
            "--fill-holes 2: must be 0 (none) or at least 3",
        ),
    ] {
        let out = glomesh(&[
            "mesh",
            "--run",
            run.to_str().unwrap(),
            "--output",
            "x.obj",
            flag,
            value,
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(needle), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    // Not a run directory: one line naming what is missing.
    let out = glomesh(&[
        "mesh",
        "--run",
        dir.path().to_str().unwrap(),
        "--output",
        "x.obj",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("splats.ply"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn random_points_fill_the_view_the_cameras_share() {
    use glomesh::splat::init::{random_points_in_view, InitOptions};
    let cameras: Vec<_> = ring_views(40)
        .into_iter()
        .map(|v| (v.cam_from_world, v.camera))
        .collect();
    let options = InitOptions {
        random_points: 500,
        ..Default::default()
    };
    let points = random_points_in_view(&cameras, &options, 4);
    assert_eq!(points.len(), 500);
    assert_eq!(points, random_points_in_view(&cameras, &options, 4));
    assert_ne!(points, random_points_in_view(&cameras, &options, 5));
    // The ring looks at the origin from 3 units with a half field of view of atan(0.5): the
    // shared volume is around the origin, within the box of half-size 3 × 0.5.
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    assert!(mean.norm() < 0.2, "mean {mean:?}");
    assert!(points.iter().all(|p| p.amax() <= 1.5));
    for p in &points {
        let seen = cameras
            .iter()
            .filter(|(pose, k)| {
                let x = pose * nalgebra::Point3::from(*p);
                let u = k.fx * x.x / x.z + k.cx;
                let v = k.fy * x.y / x.z + k.cy;
                x.z > 0.0 && (0.0..40.0).contains(&u) && (0.0..40.0).contains(&v)
            })
            .count();
        assert!(seen * 4 >= cameras.len() * 3, "{p:?} seen by {seen}");
    }
}
