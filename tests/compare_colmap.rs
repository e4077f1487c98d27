//! `compare_with_colmap` on the bundled scene: both mappers run, the table has both columns.
//! Skipped when COLMAP is not installed.

use std::path::{Path, PathBuf};

use glomesh::sfm::compare_colmap::{compare_with_colmap, CompareError, CompareOptions};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

#[test]
fn lund_mini_against_colmap_mapper() {
    // The options the fixture's README records: COLMAP's defaults find no initial pair here.
    let mapper_args = [
        "--Mapper.init_min_tri_angle=1",
        "--Mapper.init_min_num_inliers=30",
        "--Mapper.min_model_size=3",
        "--Mapper.abs_pose_min_num_inliers=15",
        "--Mapper.tri_min_angle=0.5",
        "--Mapper.filter_min_tri_angle=0.5",
    ];
    let work = tempfile::tempdir().unwrap();
    let options = CompareOptions {
        mapper_args: mapper_args.iter().map(|s| s.to_string()).collect(),
        work_dir: Some(work.path().to_path_buf()),
        ..Default::default()
    };
    let comparison = match compare_with_colmap(
        &fixture().join("database.db"),
        &fixture().join("images"),
        Some(&fixture().join("sparse/0")),
        &options,
    ) {
        Err(CompareError::Spawn { .. }) => {
            eprintln!("colmap not installed: skipped");
            return;
        }
        other => other.unwrap(),
    };
    eprintln!("{comparison}");
    assert!(comparison.ours.stats.registered_images >= 10);
    let colmap = comparison.colmap.as_ref().expect("COLMAP mapped the scene");
    assert!(colmap.stats.registered_images >= 3);
    assert!(comparison.colmap_failure.is_none());
    assert_eq!(
        comparison.ours_vs_colmap.as_ref().unwrap().matched_images,
        colmap
            .stats
            .registered_images
            .min(comparison.ours.stats.registered_images)
    );
    assert!(comparison.ours.wall_seconds > 0.0 && colmap.wall_seconds > 0.0);
    let table = comparison.to_string();
    assert!(table.contains("glomesh sfm") && table.contains("colmap mapper"));
    assert!(comparison.ours_vs_ground_truth.is_some());
    // The fixture's images carry GPS priors: both models are also measured against them.
    assert!(comparison.ours_vs_gps.is_some() && comparison.colmap_vs_gps.is_some());
    // The database copy went to the work dir; the fixture stays untouched.
    assert!(work.path().join("database.db").is_file());
}

/// A COLMAP that gives up (as 3.8 does on hard scenes) is recorded, and ours is still measured.
#[cfg(unix)]
#[test]
fn a_failing_colmap_still_reports_ours() {
    use std::os::unix::fs::PermissionsExt;
    let work = tempfile::tempdir().unwrap();
    let fake = work.path().join("fake-colmap");
    std::fs::write(
        &fake,
        "#!/bin/sh\necho 'Loading database'\necho 'No good initial image pair found.' >&2\nexit 1\n",
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let options = CompareOptions {
        colmap: fake,
        work_dir: Some(work.path().join("scratch")),
        ..Default::default()
    };
    let comparison = compare_with_colmap(
        &fixture().join("database.db"),
        &fixture().join("images"),
        Some(&fixture().join("sparse/0")),
        &options,
    )
    .unwrap();
    assert!(comparison.colmap.is_none() && comparison.ours_vs_colmap.is_none());
    let failure = comparison.colmap_failure.as_ref().unwrap();
    assert!(
        failure.reason.contains("No good initial image pair found"),
        "{}",
        failure.reason
    );
    assert!(comparison.ours.stats.registered_images >= 10);
    assert!(comparison.ours.stats.points > 0);
    let ours_vs_gt = comparison.ours_vs_ground_truth.as_ref().unwrap();
    assert_eq!(
        ours_vs_gt.matched_images,
        comparison.ours.stats.registered_images
    );
    assert!(comparison.colmap_vs_ground_truth.is_none());
    let table = comparison.to_string();
    assert!(table.contains("failed — "), "{table}");
    assert!(table.contains("ours vs ground truth") && !table.contains("ours vs colmap"));
}

#[test]
fn a_failing_glomesh_still_runs_colmap() {
    // A model check no model can pass makes ours fail; COLMAP's defaults fail on this fixture
    // too ("No good initial image pair"): the one error line says what each mapper did.
    let work = tempfile::tempdir().unwrap();
    let mut options = CompareOptions {
        work_dir: Some(work.path().to_path_buf()),
        ..Default::default()
    };
    options.sfm.sanity.min_points = 1_000_000;
    let error = compare_with_colmap(
        &fixture().join("database.db"),
        &fixture().join("images"),
        None,
        &options,
    )
    .unwrap_err();
    if matches!(error, CompareError::Spawn { .. }) {
        eprintln!("colmap not installed: skipped");
        return;
    }
    let message = error.to_string();
    assert!(
        matches!(error, CompareError::OursFailed { .. }),
        "{message}"
    );
    assert!(
        message.contains("model check") && message.contains("COLMAP's mapper on the same database"),
        "{message}"
    );
    assert_eq!(message.lines().count(), 1, "{message}");
}
