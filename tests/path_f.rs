//! Path F end to end on the bundled spot-mini renders (exact poses): `glomesh features` writes a
//! COLMAP 3.8 database whose neighbouring views' inliers lie on the exact epipolar lines and that
//! COLMAP's own mapper and `glomesh sfm` both map; bad input is one clear error line.
//! Needs the weights (`bash scripts/fetch-xfeat-weights.sh`, which scripts/test.sh runs).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glomesh::geometry::essential::{essential_from_pose, squared_sampson_error, Correspondence};
use glomesh::ids::ImageId;
use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::sfm::compare_colmap::{compare_with_colmap, CompareError, CompareOptions};
use nalgebra::Vector2;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn features(args: &[&std::ffi::OsStr], env: Option<(&str, &str)>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_glomesh"));
    cmd.arg("features").args(args);
    if let Some((k, v)) = env {
        cmd.env(k, v);
    }
    cmd.output().expect("run glomesh")
}

/// Borrowed views of owned arguments, for [`features`].
fn os(args: &[std::ffi::OsString]) -> Vec<&std::ffi::OsStr> {
    args.iter().map(|a| a.as_os_str()).collect()
}

fn one_error_line(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "exit status 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    lines[0].to_string()
}

/// Median Sampson distance (px) of a pair's inlier matches to the exact epipolar geometry, and
/// the share within 4 px (COLMAP's verification threshold).
fn against_exact_geometry(
    database: &ColmapDatabase,
    gt: &glomesh::io::colmap_model::SparseModel,
    id1: ImageId,
    id2: ImageId,
    inliers: &[[u32; 2]],
) -> (f64, f64) {
    let images = database.images().unwrap();
    let pose = |id: ImageId| {
        let name = &images[&id].name;
        gt.images
            .values()
            .find(|i| &i.name == name)
            .unwrap()
            .cam_from_world
    };
    let camera = gt.cameras.values().next().unwrap();
    let e = essential_from_pose(&(pose(id2) * pose(id1).inverse()));
    let (k1, k2) = (
        database.keypoints(id1).unwrap().unwrap(),
        database.keypoints(id2).unwrap().unwrap(),
    );
    let normalized = |k: &glomesh::io::colmap_db::Keypoints, i: u32| {
        let [x, y] = k.xy(i as usize);
        camera.image_to_normalized(Vector2::new(x as f64, y as f64))
    };
    let mut d: Vec<f64> = inliers
        .iter()
        .map(|m| {
            let c = Correspondence {
                x1: normalized(&k1, m[0]),
                x2: normalized(&k2, m[1]),
            };
            squared_sampson_error(&e, &c).sqrt() * camera.mean_focal()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let within = d.iter().filter(|&&v| v < 4.0).count() as f64 / d.len().max(1) as f64;
    (d[d.len() / 2], within)
}

#[test]
fn spot_mini_renders_to_a_database_that_colmap_and_glomesh_map() {
    let work = tempfile::tempdir().unwrap();
    let db = work.path().join("f.db");
    let images = fixture("spot-mini").join("images");
    let out = features(
        &[
            "--images".as_ref(),
            images.as_os_str(),
            "--database".as_ref(),
            db.as_os_str(),
            "--k".as_ref(),
            "8".as_ref(),
            "--overlap".as_ref(),
            "8".as_ref(),
            "--json".as_ref(),
        ],
        None,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{report:#}");
    assert_eq!(report["images"], 24);
    assert_eq!(report["cameras"], 1);
    // Retrieval: at most k pairs per photo (8·24 = 192; pairs found from both sides count once),
    // plus the numbered names' sequential neighbours (--overlap 8 per photo).
    let pairs = report["pairs"].as_u64().unwrap();
    assert!((96..=276).contains(&pairs), "{pairs} pairs");
    assert!(report["keypoints_per_image"].as_f64().unwrap() > 150.0);
    assert!(report["verified_pairs"].as_u64().unwrap() >= 40, "{report}");
    for key in [
        "seconds_extract",
        "seconds_match",
        "seconds_verify",
        "ms_per_pair_match",
    ] {
        assert!(report[key].as_f64().unwrap() > 0.0, "{key}");
    }

    let database = ColmapDatabase::open(&db).unwrap();
    database.check_match_indices().unwrap();
    let counts = database.counts().unwrap();
    assert_eq!(counts.images, 24);
    let d = database.descriptors(ImageId(1)).unwrap().unwrap();
    assert_eq!(d.cols, 64);
    assert_eq!(
        d.len(),
        database.keypoints(ImageId(1)).unwrap().unwrap().len()
    );

    // Neighbouring views (15° apart): their inliers lie on the exact epipolar lines.
    let gt = glomesh::io::colmap_model::read_model(fixture("spot-mini").join("sparse_gt")).unwrap();
    let (mut checked, mut inliers, mut good) = (0, 0.0, 0.0);
    for g in database.two_view_geometries().unwrap() {
        if g.image_id2.0 != g.image_id1.0 + 1 || g.inlier_matches.len() < 15 {
            continue;
        }
        let (median, within) =
            against_exact_geometry(&database, &gt, g.image_id1, g.image_id2, &g.inlier_matches);
        eprintln!(
            "{}-{}: {} inliers, median {median:.2} px, {within:.2} within 4 px",
            g.image_id1.0,
            g.image_id2.0,
            g.inlier_matches.len()
        );
        // XFeat's keypoints are whole pixels: about 1 px from the exact lines.
        assert!(median < 3.0, "{}-{}", g.image_id1.0, g.image_id2.0);
        checked += 1;
        inliers += g.inlier_matches.len() as f64;
        good += within * g.inlier_matches.len() as f64;
    }
    assert!(checked >= 15, "{checked} neighbouring pairs verified");
    assert!(
        good / inliers > 0.85,
        "{:.3} of the inliers within 4 px",
        good / inliers
    );

    // COLMAP's mapper maps our database.
    let options = CompareOptions {
        work_dir: Some(work.path().join("compare")),
        ..Default::default()
    };
    let comparison = match compare_with_colmap(
        &db,
        &images,
        Some(&fixture("spot-mini").join("sparse_gt")),
        &options,
    ) {
        Err(CompareError::Spawn { .. }) if std::env::var_os("CI").is_none() => {
            eprintln!("colmap not installed: skipped");
            return;
        }
        other => other.unwrap(),
    };
    eprintln!("{comparison}");
    let colmap = comparison
        .colmap
        .as_ref()
        .expect("COLMAP mapped path F's database");
    assert!(
        colmap.stats.registered_images >= 12,
        "COLMAP registered {}",
        colmap.stats.registered_images
    );
    assert!(comparison.ours.stats.registered_images >= 12);
}

/// `--max-image-size`: photos above it are extracted scaled down and their keypoints scaled
/// back to the photo's pixels, so the inliers still lie on the exact epipolar lines at full size.
#[test]
fn large_photos_are_extracted_scaled_down_in_their_own_pixels() {
    let work = tempfile::tempdir().unwrap();
    let images = work.path().join("images");
    std::fs::create_dir(&images).unwrap();
    let mut views: Vec<PathBuf> = std::fs::read_dir(fixture("spot-mini").join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    views.sort();
    for view in &views[..8] {
        std::fs::copy(view, images.join(view.file_name().unwrap())).unwrap();
    }
    let db = work.path().join("f.db");
    let args = |size: &str| -> Vec<std::ffi::OsString> {
        vec![
            "--images".into(),
            images.clone().into(),
            "--database".into(),
            db.clone().into(),
            "--max-image-size".into(),
            size.into(),
        ]
    };
    let line = one_error_line(&features(&os(&args("16")), None));
    assert!(line.contains("--max-image-size"), "{line}");
    // The renders are 400²: extracted at 256².
    let out = features(&os(&args("256")), None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let database = ColmapDatabase::open(&db).unwrap();
    let mut largest = 0f32;
    // XFeat's whole pixels k of the 256² image, centre-aligned back to the photo in COLMAP's
    // convention: x = (k + ½)·400/256.
    let scale = 400.0 / 256.0;
    for &id in database.images().unwrap().keys() {
        let k = database.keypoints(id).unwrap().unwrap();
        for i in 0..k.len() {
            let [x, y] = k.xy(i);
            assert!((0.0..=400.0).contains(&x) && (0.0..=400.0).contains(&y));
            for v in [x, y] {
                let pixel = v / scale - 0.5;
                assert!(
                    (pixel - pixel.round()).abs() < 1e-3,
                    "{v} is not on the 256² grid"
                );
            }
            largest = largest.max(x.max(y));
        }
    }
    assert!(
        largest > 300.0,
        "keypoints not scaled back: largest {largest}"
    );
    let gt = glomesh::io::colmap_model::read_model(fixture("spot-mini").join("sparse_gt")).unwrap();
    let mut checked = 0;
    for g in database.two_view_geometries().unwrap() {
        if g.image_id2.0 != g.image_id1.0 + 1 || g.inlier_matches.len() < 15 {
            continue;
        }
        let (median, _) =
            against_exact_geometry(&database, &gt, g.image_id1, g.image_id2, &g.inlier_matches);
        eprintln!("{}-{}: median {median:.2} px", g.image_id1.0, g.image_id2.0);
        // Whole pixels at 0.64 of the size: about 1.5 px from the exact lines.
        assert!(median < 3.0, "{}-{}", g.image_id1.0, g.image_id2.0);
        checked += 1;
    }
    assert!(checked >= 4, "{checked} neighbouring pairs verified");
}

/// `--masks` (COLMAP's convention, `<photo name>.png`): keypoints only where the mask is not 0.
/// The masks keep the left half of each render, where spot's head is in some views and its
/// body in others: without them keypoints fall on both halves.
#[test]
fn masks_keep_only_the_keypoints_on_the_object() {
    let work = tempfile::tempdir().unwrap();
    let (images, masks) = (work.path().join("images"), work.path().join("masks"));
    std::fs::create_dir(&images).unwrap();
    std::fs::create_dir(&masks).unwrap();
    let mut views: Vec<PathBuf> = std::fs::read_dir(fixture("spot-mini").join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    views.sort();
    for view in &views[..3] {
        let name = view.file_name().unwrap().to_str().unwrap();
        std::fs::copy(view, images.join(name)).unwrap();
        let (w, h) = image::image_dimensions(view).unwrap();
        let left =
            image::GrayImage::from_fn(w, h, |x, _| image::Luma([if x < w / 2 { 255 } else { 0 }]));
        left.save(masks.join(format!("{name}.png"))).unwrap();
    }
    // Keypoints' largest x per run (COLMAP's convention: pixel centres at + ½).
    let run = |with_masks: bool| -> (f32, usize) {
        let db = work.path().join(format!("masked-{with_masks}.db"));
        let mut args: Vec<std::ffi::OsString> = vec![
            "--images".into(),
            images.clone().into(),
            "--database".into(),
            db.clone().into(),
            "--matcher".into(),
            "mnn".into(),
        ];
        if with_masks {
            args.extend(["--masks".into(), masks.clone().into()]);
        }
        let out = features(&os(&args), None);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let database = ColmapDatabase::open(&db).unwrap();
        let (mut largest, mut count) = (0f32, 0);
        for &id in database.images().unwrap().keys() {
            let k = database.keypoints(id).unwrap().unwrap();
            count += k.len();
            largest = (0..k.len()).map(|i| k.xy(i)[0]).fold(largest, f32::max);
        }
        (largest, count)
    };
    let (largest, all) = run(false);
    assert!(
        largest > 250.0,
        "the unmasked keypoints reach x = {largest} only"
    );
    let (largest, kept) = run(true);
    assert!(
        largest <= 200.5,
        "a keypoint at x = {largest}, on the masked-out half"
    );
    assert!(kept > 100 && kept < all, "{kept} of {all} keypoints kept");
}

/// Ctrl-C (SIGINT) while path F extracts: the temp database goes, no database is left, the
/// status is 130 and stderr says what was removed.
#[test]
fn interrupted_features_leave_no_temp_file() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let images = fixture("spot-mini").join("images");
    let mut child = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("features")
        .arg("--images")
        .arg(&images)
        .arg("--database")
        .arg(out.join("f.db"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The temp database appears once the networks are loaded, before the 24 photos' extraction.
    let start = std::time::Instant::now();
    let temp_exists = || {
        std::fs::read_dir(&out)
            .unwrap()
            .any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp"))
    };
    while !temp_exists() {
        assert!(
            start.elapsed().as_secs() < 60,
            "no temp database after 60 s"
        );
        assert!(child.try_wait().unwrap().is_none(), "features ended first");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn bad_input_is_one_clear_line() {
    let work = tempfile::tempdir().unwrap();
    let images = work.path().join("images");
    std::fs::create_dir(&images).unwrap();
    std::fs::copy(
        fixture("lund-mini").join("images/01.jpg"),
        images.join("01.jpg"),
    )
    .unwrap();
    let db = work.path().join("f.db");
    let run = |env: Option<(&str, &str)>| {
        features(
            &[
                "--images".as_ref(),
                images.as_os_str(),
                "--database".as_ref(),
                db.as_os_str(),
            ],
            env,
        )
    };

    let line = one_error_line(&run(None));
    assert!(
        line.contains("1 photo(s)") && line.contains("at least 2"),
        "{line}"
    );

    // A cut-short JPEG among good ones: the message names it.
    let bytes = std::fs::read(fixture("lund-mini").join("images/02.jpg")).unwrap();
    std::fs::write(images.join("02.jpg"), &bytes[..bytes.len() / 3]).unwrap();
    let line = one_error_line(&run(None));
    assert!(line.contains("02.jpg"), "{line}");

    // Smaller than the network's stride.
    image::RgbImage::from_pixel(20, 40, image::Rgb([90, 120, 200]))
        .save(images.join("02.jpg"))
        .unwrap();
    let line = one_error_line(&run(None));
    assert!(
        line.contains("02.jpg") && line.contains("20×40") && line.contains("32"),
        "{line}"
    );

    // A file name a COLMAP database cannot hold as text.
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let odd = images.join(std::ffi::OsStr::from_bytes(b"caf\xe9.jpg"));
        std::fs::copy(fixture("lund-mini").join("images/03.jpg"), &odd).unwrap();
        let line = one_error_line(&run(None));
        assert!(line.contains("not UTF-8"), "{line}");
        std::fs::remove_file(&odd).unwrap();
    }

    // No weights: the message names the fetch command.
    std::fs::copy(
        fixture("lund-mini").join("images/02.jpg"),
        images.join("02.jpg"),
    )
    .unwrap();
    let missing = work.path().join("no-weights");
    let line = one_error_line(&run(Some((
        "GLOMESH_XFEAT_WEIGHTS",
        missing.to_str().unwrap(),
    ))));
    assert!(line.contains("scripts/fetch-xfeat-weights.sh"), "{line}");
    assert!(!db.exists(), "nothing written on failure");
}
