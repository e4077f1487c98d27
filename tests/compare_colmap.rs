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
    assert!(comparison.colmap.stats.registered_images >= 3);
    assert_eq!(
        comparison.ours_vs_colmap.matched_images,
        comparison
            .colmap
            .stats
            .registered_images
            .min(comparison.ours.stats.registered_images)
    );
    assert!(comparison.ours.wall_seconds > 0.0 && comparison.colmap.wall_seconds > 0.0);
    let table = comparison.to_string();
    assert!(table.contains("glomesh sfm") && table.contains("colmap mapper"));
    assert!(comparison.ours_vs_ground_truth.is_some());
    // The fixture's images carry GPS priors: both models are also measured against them.
    assert!(comparison.ours_vs_gps.is_some() && comparison.colmap_vs_gps.is_some());
    // The database copy went to the work dir; the fixture stays untouched.
    assert!(work.path().join("database.db").is_file());
}
