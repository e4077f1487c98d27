//! The global mapper on the bundled real scene (12 photos, COLMAP 3.8 SIFT + exhaustive matching).

use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::io::colmap_model::read_model;
use glomesh::sfm::output::{colour_points, write_sfm_output};
use glomesh::sfm::{run_global_sfm, Progress, SfmOptions};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

#[test]
fn lund_mini_registers_most_images_with_subpixel_error() {
    let database = ColmapDatabase::open(fixture().join("database.db")).unwrap();
    let mut result = run_global_sfm(&database, &SfmOptions::default(), Progress::Hidden).unwrap();
    let stats = &result.stats;
    eprintln!("{}", serde_json::to_string_pretty(stats).unwrap());
    assert!(
        stats.registered_images >= 10,
        "{} registered",
        stats.registered_images
    );
    assert!(stats.points >= 100, "{} points", stats.points);
    assert!(
        stats.mean_reprojection_error_px < 1.0,
        "mean reprojection error {} px",
        stats.mean_reprojection_error_px
    );

    colour_points(&mut result.model, &fixture().join("images")).unwrap();
    let grey = result
        .model
        .points
        .values()
        .filter(|p| p.rgb == [128, 128, 128])
        .count();
    assert!(
        grey < result.model.points.len() / 10,
        "{grey} points still grey"
    );

    let out = tempfile::tempdir().unwrap();
    let paths = write_sfm_output(out.path(), &result, true).unwrap();
    let back = read_model(&paths.model).unwrap();
    assert_eq!(back.images.len(), stats.registered_images);
    assert_eq!(back.points.len(), stats.points);
    assert_eq!(back.num_observations(), stats.observations);
    let text = read_model(paths.text_model.as_ref().unwrap()).unwrap();
    assert_eq!(text.points.len(), stats.points);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&paths.stats).unwrap()).unwrap();
    assert_eq!(json["registered_images"], stats.registered_images);

    // COLMAP itself must accept the model.
    let analyzer = Command::new("colmap")
        .args(["model_analyzer", "--path"])
        .arg(&paths.model)
        .env("QT_QPA_PLATFORM", "offscreen")
        .output();
    match analyzer {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!("colmap not installed: model_analyzer check skipped");
        }
        Err(e) => panic!("running colmap: {e}"),
        Ok(out) => {
            let log = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(out.status.success(), "model_analyzer failed: {log}");
            let registered = format!("Registered images: {}", stats.registered_images);
            let points = format!("Points: {}", stats.points);
            assert!(log.contains(&registered) && log.contains(&points), "{log}");
        }
    }
}
