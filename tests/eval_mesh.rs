//! Mesh accuracy (`glomesh eval-mesh`): a mesh against itself, a sphere against a scaled sphere
//! (distances bounded by the tessellation), fandisk against a moved and a decimated copy, parry's
//! distances against the brute-force f64 reference, the command line and its bad input.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glomesh::eval::mesh_accuracy::{bbox_diagonal, mesh_accuracy, sample_surface};
use glomesh::eval::MeshAccuracyOptions;
use glomesh::mesh::spatial::{distance_brute_force, SurfaceIndex};
use glomesh::mesh::{read_mesh, TriMesh};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn fandisk() -> TriMesh {
    read_mesh(fixture("fixtures/meshes/fandisk.off")).unwrap()
}

fn options(samples: usize, tau: f64) -> MeshAccuracyOptions {
    MeshAccuracyOptions {
        samples,
        tau,
        seed: 5,
    }
}

fn eval(
    mesh: &TriMesh,
    gt: &TriMesh,
    o: &MeshAccuracyOptions,
) -> glomesh::eval::MeshAccuracyReport {
    mesh_accuracy(mesh, Path::new("mesh"), gt, Path::new("gt"), o).unwrap()
}

#[test]
fn a_mesh_against_itself_scores_zero_and_f_one() {
    let m = fandisk();
    let r = eval(&m, &m, &options(20_000, 0.001));
    assert!(r.chamfer < 1e-14, "{}", r.chamfer);
    assert!(r.accuracy.fraction_of_diagonal.max < 1e-14);
    assert!(r.completeness.fraction_of_diagonal.max < 1e-14);
    assert_eq!((r.precision, r.recall, r.fscore), (1.0, 1.0, 1.0));
}

/// Distance of the plane of each face from the origin, smallest over the faces.
fn min_face_plane_distance(m: &TriMesh) -> f64 {
    (0..m.faces.len())
        .map(|f| {
            let n = m.face_normal_raw(f);
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let a = m.positions[m.faces[f][0] as usize];
            (a[0] * n[0] + a[1] * n[1] + a[2] * n[2]) / l
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_sphere_against_a_scaled_sphere_is_off_by_the_scale() {
    // For the convex polyhedron P and s > 1, every point of sP lies between (s−1)·h_min and
    // (s−1)·1 from P, and every point of P as far from sP (h: distances of the face planes from
    // the centre, 1: the vertices' radius). Both means must land in that window.
    let gt = support::icosphere(3);
    let s = 1.1;
    let mut scaled = gt.clone();
    for p in &mut scaled.positions {
        *p = p.map(|c| s * c);
    }
    let h_min = min_face_plane_distance(&gt);
    assert!(h_min > 0.99 && h_min < 1.0);
    let diag = bbox_diagonal(&gt);
    let (lo, hi) = ((s - 1.0) * h_min / diag, (s - 1.0) / diag);
    let r = eval(&scaled, &gt, &options(20_000, 1.0001 * hi));
    for d in [&r.accuracy, &r.completeness] {
        let f = &d.fraction_of_diagonal;
        assert!(
            f.mean >= lo - 1e-12 && f.mean <= hi + 1e-12,
            "{f:?} not in [{lo}, {hi}]"
        );
        assert!(f.max <= hi + 1e-12 && f.median >= lo - 1e-12);
    }
    assert!((r.chamfer - 0.1 / diag).abs() < 0.01 * 0.1 / diag);
    assert_eq!(r.fscore, 1.0);
    let tight = eval(&scaled, &gt, &options(20_000, 0.999 * lo));
    assert_eq!(
        (tight.precision, tight.recall, tight.fscore),
        (0.0, 0.0, 0.0)
    );
    // Same numbers whichever mesh is called the prediction, up to sampling noise.
    let swapped = eval(&gt, &scaled, &options(20_000, 0.01));
    let swapped_diag = bbox_diagonal(&scaled);
    assert!((swapped.chamfer * swapped_diag - r.chamfer * diag).abs() < 1e-3);
}

#[test]
fn fandisk_against_a_moved_copy_is_off_by_at_most_the_move() {
    let gt = fandisk();
    let diag = bbox_diagonal(&gt);
    let shift = [0.0012 * diag, -0.0009 * diag, 0.0016 * diag];
    let moved_by = (shift.iter().map(|c| c * c).sum::<f64>()).sqrt() / diag; // 0.2% of diag
    let mut moved = gt.clone();
    for p in &mut moved.positions {
        *p = [0, 1, 2].map(|k| p[k] + shift[k]);
    }
    let r = eval(&moved, &gt, &options(20_000, 0.0025));
    assert!(r.accuracy.fraction_of_diagonal.max <= moved_by + 1e-12);
    assert!(r.completeness.fraction_of_diagonal.max <= moved_by + 1e-12);
    assert!(
        r.chamfer > 0.2 * moved_by && r.chamfer < moved_by,
        "{}",
        r.chamfer
    );
    assert_eq!(r.fscore, 1.0);
    let tight = eval(&moved, &gt, &options(20_000, 0.0002));
    assert!(tight.fscore < 0.9, "{}", tight.fscore);

    // parry's BVH distances against visiting every face in f64.
    let index = SurfaceIndex::new(&gt).unwrap();
    for p in sample_surface(&moved, 300, 11, 0).unwrap() {
        let (fast, slow) = (index.distance(p), distance_brute_force(&gt, p));
        assert!(
            (fast - slow).abs() <= 1e-12 * diag,
            "{p:?}: parry {fast}, reference {slow}"
        );
    }
}

#[test]
fn a_decimated_copy_is_accurate_but_incomplete() {
    // Every fourth face dropped: the copy lies on the GT (accuracy 0, precision 1) but leaves a
    // quarter of it uncovered (completeness > 0, recall < 1).
    let gt = fandisk();
    let mut decimated = gt.clone();
    decimated.faces = gt
        .faces
        .iter()
        .enumerate()
        .filter(|(f, _)| f % 4 != 0)
        .map(|(_, t)| *t)
        .collect();
    let r = eval(&decimated, &gt, &options(20_000, 0.0005));
    assert!(r.accuracy.fraction_of_diagonal.max < 1e-14);
    assert_eq!(r.precision, 1.0);
    assert!(r.completeness.fraction_of_diagonal.mean > 1e-5);
    assert!(r.recall < 1.0 && r.recall > 0.75, "{}", r.recall);
    let swapped = eval(&gt, &decimated, &options(20_000, 0.0005));
    assert_eq!(swapped.recall, 1.0);
    assert!(swapped.precision < 1.0);
}

fn glomesh(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .output()
        .expect("run glomesh")
}

/// Exactly one line on stderr, `error: ...` naming `file` and saying `what`, no panic.
fn assert_one_error_line(out: &Output, file: &str, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(lines[0].contains(file), "does not name {file}: {stderr}");
    assert!(lines[0].contains(what), "does not say {what:?}: {stderr}");
}

#[test]
fn cli_reports_text_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let gt = fixture("fixtures/meshes/fandisk.off");
    let mut moved = fandisk();
    let diag = bbox_diagonal(&moved);
    for p in &mut moved.positions {
        p[2] += 0.003 * diag;
    }
    let moved_path = dir.path().join("moved.obj");
    glomesh::mesh::write_obj(&moved_path, &moved).unwrap();
    let (m, g) = (moved_path.to_str().unwrap(), gt.to_str().unwrap());
    let out = glomesh(&[
        "eval-mesh",
        m,
        "--gt",
        g,
        "--samples",
        "5000",
        "--tau",
        "0.005",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("% of the GT bounding-box diagonal"), "{text}");
    assert!(
        text.contains("chamfer") && text.contains("F-score"),
        "{text}"
    );
    let out = glomesh(&["eval-mesh", m, "--gt", g, "--samples", "5000", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["samples"], 5000);
    assert_eq!(v["tau"], 0.01);
    let acc = v["accuracy"]["fraction_of_diagonal"]["max"]
        .as_f64()
        .unwrap();
    assert!(acc > 0.0 && acc <= 0.003 + 1e-12, "{acc}");
    assert_eq!(v["fscore"], 1.0);
    // The same seed gives the same report.
    let again = glomesh(&["eval-mesh", m, "--gt", g, "--samples", "5000", "--json"]);
    assert_eq!(out.stdout, again.stdout);
}

#[test]
fn cli_bad_input_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let gt = fixture("fixtures/meshes/fandisk.off");
    let g = gt.to_str().unwrap();
    let empty = dir.path().join("empty.off");
    std::fs::write(&empty, "OFF\n0 0 0\n").unwrap();
    let nan = dir.path().join("nan.off");
    std::fs::write(&nan, "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n").unwrap();
    let missing = dir.path().join("missing.obj");
    let (e, n, m) = (
        empty.to_str().unwrap(),
        nan.to_str().unwrap(),
        missing.to_str().unwrap(),
    );
    assert_one_error_line(
        &glomesh(&["eval-mesh", e, "--gt", g]),
        "empty.off",
        "empty mesh",
    );
    assert_one_error_line(
        &glomesh(&["eval-mesh", g, "--gt", n]),
        "nan.off",
        "non-finite",
    );
    assert_one_error_line(&glomesh(&["eval-mesh", m, "--gt", g]), "missing.obj", "");
    assert_one_error_line(
        &glomesh(&["eval-mesh", g, "--gt", g, "--tau=-1"]),
        "--tau",
        "must be",
    );
    assert_one_error_line(
        &glomesh(&["eval-mesh", g, "--gt", g, "--samples", "0"]),
        "--samples",
        "at least 1",
    );
}
