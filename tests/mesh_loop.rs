//! The mesh in the loop end to end on a fixture scene: `glomesh train --mesh` on spot-mini (24
//! renders, GT poses, 100×100 views, 2,000 steps on lavapipe, at most 20,000 Gaussians), then
//! `glomesh mesh` and `glomesh eval-mesh` against the exact GT surface: a clean mesh, closed but
//! for a few edges (few needles and caps, no self-intersections), one component, within a
//! stated Chamfer distance (measured 0.60% of the GT diagonal, F-score 0.84; the bound leaves
//! room for lavapipe's thread-order float sums). The phase's report is in metrics.json, its
//! learned SDF in pivot_sdf.bin, and a later run without `--mesh` removes that file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn glomesh(args: &[&str]) -> Output {
    let runtime = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .env("XDG_RUNTIME_DIR", runtime.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "glomesh {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/spot-mini")
        .join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn train_with_the_mesh_phase_then_mesh_is_closed_and_near_the_gt() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let (model, images) = (fixture("sparse_gt"), fixture("images"));
    glomesh(&[
        "train",
        "--model",
        s(&model),
        "--images",
        s(&images),
        "--output",
        s(&run),
        "--steps",
        "2000",
        "--downscale",
        "4",
        "--white-background",
        "--freeze-poses",
        "--eval-every",
        "0",
        // 41,572 Gaussians uncapped; the mesh takes 30,000 of them (the pivot budget) either
        // way: capped, the same accuracy (0.60% against 0.58% Chamfer) in 9.2 min, not 11.1.
        "--max-gaussians",
        "20000",
        "--mesh",
    ]);
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("metrics.json")).unwrap()).unwrap();
    let mesh = &metrics["terms"]["mesh"];
    // From ceil(2000 · 8/18) = 889 on, every step.
    assert_eq!(mesh["mesh_steps"], 1112, "{mesh}");
    assert!(mesh["delaunays"].as_u64().unwrap() >= 2, "{mesh}");
    assert_eq!(
        mesh["sdf_resets"], 3,
        "at 889, 1389 and 1889 (resets run to the end): {mesh}"
    );
    assert!(mesh["faces"].as_u64().unwrap() > 1000, "{mesh}");
    let n = metrics["num_gaussians"].as_u64().unwrap() as usize;
    let sdf = std::fs::read(run.join("pivot_sdf.bin")).unwrap();
    assert_eq!(
        sdf.len(),
        glomesh::surface::pivot_sdf::MAGIC.len() + 8 + 36 * n
    );

    let obj = dir.path().join("mesh.obj");
    glomesh(&[
        "mesh",
        "--run",
        s(&run),
        "--output",
        s(&obj),
        "--min-component-faces",
        "500",
    ]);
    let quality: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("mesh.obj.quality.json")).unwrap())
            .unwrap();
    let report = &quality["report"];
    // Closed but for a few edges: the edge filter's holes close when they are simple loops
    // of up to 32 edges, but a pinched or folded one stays open (0 boundary edges on six runs
    // here, 8 on one CI run).
    let boundary = report["boundary_edges"].as_u64().unwrap();
    assert!(boundary <= 16, "nearly closed: {report}");
    // 0 on six runs, 1 on one local run of the same command (lavapipe's float sums differ).
    let non_manifold = report["non_manifold_edges"].as_u64().unwrap();
    assert!(non_manifold <= 2, "{report}");
    assert_eq!(report["components"], 1, "{report}");
    // The default clean-up (simplified, needles and caps removed): measured 45–52k faces and
    // 0.23–0.27% needles and caps on six runs, against ~150k and 12–14% out of marching tets.
    let degenerate = report["degenerate"]["fraction"].as_f64().unwrap();
    assert!(degenerate < 0.01, "needles and caps: {report}");
    assert!(report["face_count"].as_u64().unwrap() < 100_000, "{report}");
    // The clean-up adds none; marching tets itself can make a few (0 on those six runs).
    let crossing = report["self_intersections"]["pairs"].as_u64().unwrap();
    assert!(crossing <= 4, "{report}");
    let eval = glomesh(&[
        "eval-mesh",
        s(&obj),
        "--gt",
        s(&fixture("gt_mesh.obj")),
        "--json",
        "--samples",
        "30000",
    ]);
    let eval: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
    let chamfer = eval["chamfer"].as_f64().unwrap();
    let f_score = eval["fscore"].as_f64().unwrap();
    assert!(
        chamfer < 0.015,
        "Chamfer {chamfer} of the GT diagonal: {eval}"
    );
    assert!(f_score > 0.6, "F-score {f_score}: {eval}");

    // The learned SDF extracts too (not the default: docs/benchmarks.md).
    let learned = dir.path().join("learned.ply");
    glomesh(&[
        "mesh",
        "--run",
        s(&run),
        "--output",
        s(&learned),
        "--learned-sdf",
    ]);
    assert!(glomesh::mesh::read_mesh(&learned).unwrap().faces.len() > 100);

    // A run without the phase into the same directory leaves no SDF for `glomesh mesh`.
    glomesh(&[
        "train",
        "--model",
        s(&model),
        "--images",
        s(&images),
        "--output",
        s(&run),
        "--steps",
        "3",
        "--downscale",
        "8",
        "--white-background",
        "--freeze-poses",
        "--force",
    ]);
    assert!(!run.join("pivot_sdf.bin").exists());
    let err = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args([
            "mesh",
            "--run",
            s(&run),
            "--output",
            s(&learned),
            "--learned-sdf",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&err.stderr);
    assert!(
        !err.status.success() && stderr.contains("pivot_sdf.bin"),
        "{stderr}"
    );
}
