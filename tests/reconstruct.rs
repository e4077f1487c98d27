//! `glomesh reconstruct`: photos to a mesh through COLMAP's features, our mapper, training and
//! the mesh stage; a rerun skips what is done; bad folders are one line before any work.

use std::path::Path;
use std::process::Command;

fn glomesh(args: &[&str], path_env: Option<&str>) -> std::process::Output {
    match path_env {
        Some(path) => glomesh_with(args, &[("PATH", path)]),
        None => glomesh_with(args, &[]),
    }
}

fn glomesh_with(args: &[&str], envs: &[(&str, &str)]) -> std::process::Output {
    let runtime = tempfile::tempdir().unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_glomesh"));
    command.args(args).env("XDG_RUNTIME_DIR", runtime.path());
    command.envs(envs.iter().copied());
    command.output().expect("glomesh runs")
}

/// The first `n` lund-mini photos copied into `dir`.
fn lund_photos(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    let mut sources: Vec<_> = std::fs::read_dir(fixture_images())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    sources.sort();
    for source in &sources[..n] {
        std::fs::copy(source, dir.join(source.file_name().unwrap())).unwrap();
    }
}

fn fixture_images() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/images")
}

fn one_line_error(out: &std::process::Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

#[test]
fn bad_folders_are_one_line_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    let p = photos.to_str().unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["0 photo(s)"],
    );
    let images: Vec<_> = std::fs::read_dir(fixture_images())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    std::fs::copy(&images[0], photos.join("a.jpg")).unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["1 photo(s)"],
    );
    std::fs::write(photos.join("b.jpg"), b"not a jpeg").unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["b.jpg", "not a readable image"],
    );
    let small = image::DynamicImage::new_rgb8(64, 48);
    small.save(photos.join("b.jpg")).unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["b.jpg", "64×48", "one size"],
    );
    assert!(!run.exists(), "a failed check created the run directory");
    // The output may not be the images folder or inside it.
    std::fs::copy(&images[1], photos.join("b.jpg")).unwrap();
    let inside = photos.join("run");
    let out = glomesh(
        &["reconstruct", p, "--output", inside.to_str().unwrap()],
        None,
    );
    one_line_error(&out, &["--output", "IMAGES_DIR"]);
    // Masks: a missing one, and masks with --gt-poses (which skips the features stage).
    let masks = dir.path().join("masks");
    std::fs::create_dir(&masks).unwrap();
    let m = masks.to_str().unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s, "--masks", m], None),
        &["no mask for a.jpg", "a.jpg.png", "a.png"],
    );
    image::GrayImage::new(10, 10)
        .save(masks.join("a.jpg.png"))
        .unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s, "--masks", m], None),
        &["a.jpg.png", "10×10, but its photo is"],
    );
    assert!(!run.exists(), "a wrong-size mask left a run directory");
    // A mask that keeps nothing is found before any work too, not half-way through the stage.
    let (w, h) = image::image_dimensions(photos.join("a.jpg")).unwrap();
    for name in ["a.jpg.png", "b.jpg.png"] {
        image::GrayImage::new(w, h).save(masks.join(name)).unwrap();
    }
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s, "--masks", m], None),
        &["a.jpg.png", "keeps no pixel"],
    );
    assert!(!run.exists(), "an empty mask left a run directory");
    let gt = spot().join("sparse_gt");
    let gt = gt.to_str().unwrap();
    one_line_error(
        &glomesh(
            &[
                "reconstruct",
                p,
                "--output",
                run_s,
                "--masks",
                m,
                "--gt-poses",
                gt,
            ],
            None,
        ),
        &["--masks", "--gt-poses"],
    );
    // Photos in a subfolder are not read (COLMAP gets the checked list).
    std::fs::create_dir(photos.join("sub")).unwrap();
    std::fs::write(photos.join("sub/c.jpg"), b"not a jpeg").unwrap();
    // No COLMAP on the PATH: named, with the install command.
    let out = glomesh(&["reconstruct", p, "--output", run_s], Some("/nonexistent"));
    one_line_error(&out, &["colmap", "apt-get install colmap"]);
    assert!(!run.exists(), "a missing COLMAP left a run directory");
}

/// `--features xfeat`: what path F cannot do is one line before anything is written (weights
/// not fetched or unreadable, photos too small, COLMAP missing for a comparison).
#[test]
fn path_f_options_are_one_line_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let photos = dir.path().join("photos");
    lund_photos(&photos, 2);
    let p = photos.to_str().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let with = |extra: &[&'static str]| {
        let mut args = vec!["reconstruct", p, "--output", run_s];
        args.extend_from_slice(extra);
        args
    };
    // Weights not fetched: named with the command that fetches them, even without COLMAP.
    let empty = dir.path().join("weights");
    std::fs::create_dir(&empty).unwrap();
    let envs = [
        ("GLOMESH_XFEAT_WEIGHTS", empty.to_str().unwrap()),
        ("PATH", "/nonexistent"),
    ];
    one_line_error(
        &glomesh_with(&with(&["--features", "xfeat"]), &envs),
        &["xfeat.pt", "bash scripts/fetch-xfeat-weights.sh"],
    );
    // Unreadable weights are found before any work too.
    for name in ["xfeat.pt", "xfeat-lighterglue.pt"] {
        std::fs::write(empty.join(name), b"").unwrap();
    }
    let envs = [("GLOMESH_XFEAT_WEIGHTS", empty.to_str().unwrap())];
    one_line_error(
        &glomesh_with(&with(&["--features", "xfeat"]), &envs),
        &["xfeat.pt", "not a readable PyTorch weights file"],
    );
    // Photos too small for XFeat at the extraction size: both sizes named.
    let config = dir.path().join("small.toml");
    std::fs::write(
        &config,
        "[features]\nextractor = \"xfeat\"\n[features.xfeat.xfeat]\nmax_image_size = 40\n",
    )
    .unwrap();
    let small = [with(&["--config"]), vec![config.to_str().unwrap()]].concat();
    one_line_error(
        &glomesh(&small, None),
        &["512×384", "40×30", "max_image_size 40"],
    );
    // Path F needs no COLMAP, unless it is to be compared with COLMAP's mapper (checked after
    // the weights, which are the fetched ones here).
    let weights = glomesh::features::weights::weights_dir();
    let envs = [
        ("GLOMESH_XFEAT_WEIGHTS", weights.to_str().unwrap()),
        ("PATH", "/nonexistent"),
    ];
    let compare = with(&["--features", "xfeat", "--compare-colmap"]);
    one_line_error(
        &glomesh_with(&compare, &envs),
        &["colmap", "apt-get install colmap"],
    );
    // With exact poses there is no features stage to choose.
    let gt = spot().join("sparse_gt");
    let gt_poses = [
        with(&["--features", "xfeat", "--gt-poses"]),
        vec![gt.to_str().unwrap()],
    ];
    one_line_error(
        &glomesh(&gt_poses.concat(), None),
        &["--features", "--gt-poses"],
    );
    assert!(!run.exists(), "a refused option left a run directory");
}

/// Path A with retrieval: COLMAP's SIFT, our VLAD of it choosing the pairs, COLMAP's matcher
/// on exactly those pairs (`matches_importer`); a name COLMAP's pair list cannot hold is
/// refused before any work.
#[test]
fn colmap_retrieval_matches_only_the_retrieved_pairs() {
    use glomesh::io::colmap_db::ColmapDatabase;
    use glomesh::pipeline::features::{
        check_extractor, check_photos, extract_and_match, FeatureError, FeatureOptions, Matching,
        PATH_A_PAIRS,
    };
    let dir = tempfile::tempdir().unwrap();
    let photos_dir = dir.path().join("photos");
    lund_photos(&photos_dir, 8);
    // Unnumbered names: no sequential pairs, only the retrieved ones.
    for (i, entry) in check_photos(&photos_dir).unwrap().iter().enumerate() {
        let name = format!("photo-{}.jpg", (b'a' + i as u8) as char);
        std::fs::rename(&entry.0, photos_dir.join(name)).unwrap();
    }
    let photos = check_photos(&photos_dir).unwrap();
    let options = FeatureOptions {
        matching: Some(Matching::Retrieval),
        retrieval_k: 2,
        max_features: 1024,
        ..FeatureOptions::default()
    };
    check_extractor(&options, &photos, false).unwrap();
    let out = dir.path().join("01-features");
    std::fs::create_dir_all(&out).unwrap();
    let db = extract_and_match(&photos_dir, None, &out, &photos, &options, false).unwrap();
    let list = std::fs::read_to_string(out.join(PATH_A_PAIRS)).unwrap();
    let listed: std::collections::BTreeSet<(String, String)> = list
        .lines()
        .map(|l| {
            let (a, b) = l.split_once(' ').unwrap();
            (a.to_string(), b.to_string())
        })
        .collect();
    // 8 photos, k = 2: at most 16 of the 28 pairs (one found from both sides counts once).
    assert!((8..=16).contains(&listed.len()), "{} pairs", listed.len());
    let db = ColmapDatabase::open(&db).unwrap();
    let names = db.images().unwrap();
    let name = |id| names[&id].name.clone();
    let matched = db.matches().unwrap();
    assert_eq!(matched.len(), listed.len(), "COLMAP matched other pairs");
    for m in &matched {
        let (a, b) = (name(m.image_id1), name(m.image_id2));
        assert!(listed.contains(&(a.clone(), b.clone())) || listed.contains(&(b, a)));
    }
    let verified = db
        .two_view_geometries()
        .unwrap()
        .into_iter()
        .filter(|g| g.inlier_matches.len() >= 30)
        .count();
    assert!(verified >= 8, "{verified} pairs verified");
    let spaced = dir.path().join("spaced");
    std::fs::create_dir(&spaced).unwrap();
    for (i, (photo, _, _)) in photos.iter().take(4).enumerate() {
        std::fs::copy(photo, spaced.join(format!("photo {i}.jpg"))).unwrap();
    }
    let err = check_extractor(&options, &check_photos(&spaced).unwrap(), false).unwrap_err();
    assert!(
        matches!(err, FeatureError::NameUnfitForMatchList { .. }),
        "{err}"
    );
}

/// Path F as the features stage: a COLMAP database of every photo with XFeat keypoints and
/// verified pairs, and its report with the pairs it chose; a rerun replaces the database.
/// Needs the weights (`bash scripts/fetch-xfeat-weights.sh`, which scripts/test.sh runs).
#[test]
fn xfeat_features_stage_writes_a_database_and_its_report() {
    use glomesh::features::stage::Matcher;
    use glomesh::io::colmap_db::ColmapDatabase;
    use glomesh::pipeline::features::{
        check_photos, extract_and_match, Extractor, FeatureOptions, PATH_F_REPORT,
    };
    let dir = tempfile::tempdir().unwrap();
    let photos_dir = dir.path().join("photos");
    lund_photos(&photos_dir, 4);
    let photos = check_photos(&photos_dir).unwrap();
    let mut options = FeatureOptions {
        extractor: Extractor::Xfeat,
        ..FeatureOptions::default()
    };
    // MNN keeps the test quick; LighterGlue has its own tests against PyTorch.
    options.xfeat.matcher = Matcher::Mnn;
    options.xfeat.xfeat.max_keypoints = 1024;
    let out = dir.path().join("01-features");
    std::fs::create_dir_all(&out).unwrap();
    for _ in 0..2 {
        let db = extract_and_match(&photos_dir, None, &out, &photos, &options, false).unwrap();
        let db = ColmapDatabase::open(&db).unwrap();
        let images = db.images().unwrap();
        assert_eq!(images.len(), 4);
        for &id in images.keys() {
            let k = db.keypoints(id).unwrap().unwrap();
            let count = k.data.len() / k.cols;
            assert!((200..=1024).contains(&count), "{count} keypoints");
        }
        // Four photos of one facade: retrieval pairs all six, nearly all verified with many inliers.
        let verified: Vec<_> = db
            .two_view_geometries()
            .unwrap()
            .into_iter()
            .filter(|g| g.inlier_matches.len() >= 100)
            .collect();
        assert!(verified.len() >= 5, "{} verified pairs", verified.len());
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(PATH_F_REPORT)).unwrap()).unwrap();
        assert_eq!(report["images"], 4);
        assert_eq!(report["pairs"], 6);
        assert_eq!(report["options"]["pairs"]["mode"], "retrieval");
        assert_eq!(report["options"]["matcher"], "mnn");
    }
    // With masks (here in STEM.png naming, the left half of each photo): keypoints only there,
    // and the photos on white for training, as path A makes them.
    let masks = dir.path().join("masks");
    std::fs::create_dir(&masks).unwrap();
    for (photo, w, h) in &photos {
        let stem = photo.file_stem().unwrap().to_str().unwrap();
        let w = *w;
        image::GrayImage::from_fn(w, *h, |x, _| {
            image::Luma([if x < w / 2 { 200 } else { 20 }])
        })
        .save(masks.join(format!("{stem}.png")))
        .unwrap();
    }
    let db = extract_and_match(&photos_dir, Some(&masks), &out, &photos, &options, false).unwrap();
    let db = ColmapDatabase::open(&db).unwrap();
    let width = photos[0].1 as f32;
    for &id in db.images().unwrap().keys() {
        let k = db.keypoints(id).unwrap().unwrap();
        assert!(k.len() >= 50, "{} keypoints on the object half", k.len());
        assert!((0..k.len()).all(|i| k.xy(i)[0] <= width / 2.0 + 0.5));
    }
    let on_white = out.join(glomesh::pipeline::features::PHOTOS_ON_WHITE);
    assert_eq!(std::fs::read_dir(on_white).unwrap().count(), 4);
}

#[test]
fn photos_to_a_mesh_and_a_rerun_skips_every_stage() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let images = fixture_images();
    let args = [
        "reconstruct",
        images.to_str().unwrap(),
        "--output",
        run.to_str().unwrap(),
        "--quality",
        "preview",
        "--steps",
        "40",
        "--compare-colmap",
    ];
    let out = glomesh(&args, None);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in [
        "mesh.obj",
        "mesh.glb",
        "config.toml",
        "01-features/database.db",
        "02-sfm/0/images.bin",
    ] {
        assert!(run.join(file).is_file(), "{file} missing\n{stdout}");
    }
    let mesh = glomesh::mesh::read_mesh(run.join("mesh.obj")).unwrap();
    assert!(mesh.faces.len() > 100, "{} faces", mesh.faces.len());
    assert!(stdout.contains("of 12 photos registered"), "{stdout}");
    // --compare-colmap: COLMAP's mapper on the same database, compared, and in the report.
    let comparison: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("02-sfm/compare-colmap.json")).unwrap())
            .unwrap();
    let model = glomesh::io::colmap_model::read_model(run.join("02-sfm/0")).unwrap();
    assert_eq!(
        comparison["ours"]["stats"]["registered_images"],
        model.images.len(),
        "{comparison}"
    );
    assert!(
        comparison["colmap"].is_object() || comparison["colmap_failure"].is_object(),
        "{comparison}"
    );
    let report = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(report.contains(r#"<section id="colmap">"#));
    let again = glomesh(&args, None);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(stdout.matches("done before").count(), 4, "{stdout}");
    assert_eq!(
        glomesh::mesh::read_mesh(run.join("mesh.obj")).unwrap(),
        mesh
    );
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Killed (SIGKILL) after its first training checkpoint, the same command again resumes the
/// training from it and ends with the uninterrupted run's mesh, byte for byte: lavapipe on one
/// thread sums its float atomics in one order, and a resume restores every bit of the state.
/// The killed run reuses the uninterrupted run's features and SfM stages (their manifests
/// match), so COLMAP's own thread timing does not enter.
#[test]
fn killed_during_training_the_same_command_resumes_to_the_same_mesh() {
    // Inherited by every glomesh this test starts.
    std::env::set_var("LP_NUM_THREADS", "1");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("c.toml");
    std::fs::write(&config, "[train]\ncheckpoint_every = 20\n").unwrap();
    let images = fixture_images();
    let args = |run: &Path| -> Vec<String> {
        [
            "reconstruct",
            images.to_str().unwrap(),
            "--output",
            run.to_str().unwrap(),
            "--quality",
            "preview",
            "--steps",
            "160",
            "--config",
            config.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let whole = dir.path().join("whole");
    let a = args(&whole);
    let out = glomesh(&a.iter().map(String::as_str).collect::<Vec<_>>(), None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let killed = dir.path().join("killed");
    for stage in ["01-features", "02-sfm"] {
        copy_tree(&whole.join(stage), &killed.join(stage));
    }
    let runtime = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args(&killed))
        .env("XDG_RUNTIME_DIR", runtime.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = killed.join("03-train/checkpoints/latest.ckpt");
    let start = std::time::Instant::now();
    while !checkpoint.exists() {
        assert!(
            start.elapsed().as_secs() < 120,
            "no checkpoint within 2 minutes"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before a checkpoint"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("mesh.obj").exists());
    let b = args(&killed);
    let again = glomesh(&b.iter().map(String::as_str).collect::<Vec<_>>(), None);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(stdout.matches("done before").count(), 2, "{stdout}");
    let metrics = std::fs::read_to_string(killed.join("03-train/metrics.json")).unwrap();
    assert!(
        !metrics.contains("\"resumed_from_step\": null"),
        "training did not resume"
    );
    assert_eq!(
        std::fs::read(killed.join("mesh.obj")).unwrap(),
        std::fs::read(whole.join("mesh.obj")).unwrap(),
        "the resumed run's mesh differs"
    );
}

fn spot() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/spot-mini")
}

fn stdout_of(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// The stages `ran` in a reconstruct summary, in order.
fn ran(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .filter(|l| l.contains(" ran "))
        .filter_map(|l| l.split_whitespace().next().map(String::from))
        .collect()
}

/// On spot-mini with its GT poses (no COLMAP), sized for a debug build: a config dumped by
/// `train --dump-config` is reconstruct's config as it is; config.toml records every effective
/// option; a changed option redoes its stage and the later ones; a stage whose file is gone is
/// redone; a bad value from the file is refused before anything is rewritten; `mesh` and
/// `report` take the reconstruct run directory as it is.
#[test]
fn options_and_files_decide_what_is_redone() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("train.toml");
    let dumped = glomesh(
        &[
            "train",
            "--dump-config",
            "--steps",
            "12",
            "--downscale",
            "8",
        ],
        None,
    );
    let mut text = stdout_of(&dumped);
    text.push_str("\n[surface]\nmax_pivots = 20000\n");
    let text = text.replace("random_points = 20000", "random_points = 1500");
    std::fs::write(&config, text).unwrap();
    let run = dir.path().join("run");
    let images = spot().join("images");
    let (gt_poses, gt_mesh) = (spot().join("sparse_gt"), spot().join("gt_mesh.obj"));
    let args = |extra: &[&str]| -> std::process::Output {
        let mut a = vec![
            "reconstruct",
            images.to_str().unwrap(),
            "--output",
            run.to_str().unwrap(),
            "--gt-poses",
            gt_poses.to_str().unwrap(),
            "--gt-mesh",
            gt_mesh.to_str().unwrap(),
            "--quality",
            "preview",
            "--white-background",
            "--config",
            config.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        glomesh(&a, None)
    };
    let first = stdout_of(&args(&[]));
    assert_eq!(ran(&first).len(), 5, "{first}");
    assert!(first.contains("Chamfer"), "{first}");
    let written = std::fs::read_to_string(run.join("config.toml")).unwrap();
    for line in [
        "quality = \"preview\"",
        "steps = 12",
        "downscale = 8",
        "freeze_all = true",
    ] {
        assert!(
            written.contains(line),
            "{line:?} not in config.toml:\n{written}"
        );
    }
    // The same run again from its own config.toml: nothing to do.
    let own = run.join("config.toml");
    let again = glomesh(
        &[
            "reconstruct",
            images.to_str().unwrap(),
            "--output",
            run.to_str().unwrap(),
            "--gt-poses",
            gt_poses.to_str().unwrap(),
            "--gt-mesh",
            gt_mesh.to_str().unwrap(),
            "--config",
            own.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(ran(&stdout_of(&again)), Vec::<String>::new());
    // More steps: training and what follows are redone, from scratch (no refused resume).
    let more = stdout_of(&args(&["--steps", "16"]));
    assert_eq!(ran(&more), ["03-train", "04-mesh", "05-eval"], "{more}");
    let metrics = std::fs::read_to_string(run.join("03-train/metrics.json")).unwrap();
    assert!(metrics.contains("\"steps\": 16"), "{metrics}");
    // A stage's file gone: that stage and the later ones are redone.
    std::fs::remove_file(run.join("04-mesh/mesh.glb")).unwrap();
    let healed = stdout_of(&args(&["--steps", "16"]));
    assert_eq!(ran(&healed), ["04-mesh", "05-eval"], "{healed}");
    assert!(run.join("04-mesh/mesh.glb").is_file());
    // A value from the file that the CLI would refuse: one line, nothing rewritten.
    let before = [
        std::fs::read(run.join("config.toml")).unwrap(),
        std::fs::read(run.join("04-mesh/manifest.json")).unwrap(),
    ];
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[surface]\ntruncation = 40.0\n").unwrap();
    let out = glomesh(
        &[
            "reconstruct",
            images.to_str().unwrap(),
            "--output",
            run.to_str().unwrap(),
            "--config",
            bad.to_str().unwrap(),
        ],
        None,
    );
    one_line_error(&out, &["surface.truncation = 40", "(0, 1]"]);
    let after = [
        std::fs::read(run.join("config.toml")).unwrap(),
        std::fs::read(run.join("04-mesh/manifest.json")).unwrap(),
    ];
    assert_eq!(before, after, "a refused run rewrote the run directory");
    // `mesh` meshes the run's 03-train; `report` finds the photos in the manifests.
    let mesh = dir.path().join("again.obj");
    let out = glomesh(
        &[
            "mesh",
            "--run",
            run.to_str().unwrap(),
            "--output",
            mesh.to_str().unwrap(),
        ],
        None,
    );
    stdout_of(&out);
    std::fs::remove_file(run.join("report.html")).unwrap();
    let out = glomesh(&["report", "--run", run.to_str().unwrap()], None);
    assert!(stdout_of(&out).contains("report.html"));
    assert!(run.join("report.html").is_file());
}

/// `reconstruct --dump-config` prints the effective options, --quality's downscale for the
/// photos included; a file in the old `[train.train]` layout and a TOML error are one line each.
#[test]
fn dump_config_and_config_errors() {
    let images = spot().join("images");
    let out = glomesh(
        &[
            "reconstruct",
            "--dump-config",
            images.to_str().unwrap(),
            "--quality",
            "preview",
        ],
        None,
    );
    let text = stdout_of(&out);
    // 400 px photos at preview's ≈ 200 px.
    assert!(
        text.contains("downscale = 2") && text.contains("steps = 2000"),
        "{text}"
    );
    let config: glomesh::pipeline::ReconstructConfig = toml::from_str(&text).unwrap();
    assert_eq!(config.views.downscale, 2);
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old.toml");
    std::fs::write(&old, "[train.train]\ncheckpoint_every = 20\n").unwrap();
    let out = glomesh(
        &[
            "reconstruct",
            "--dump-config",
            "--config",
            old.to_str().unwrap(),
        ],
        None,
    );
    one_line_error(&out, &["old.toml", "[train.train]", "[train]"]);
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "quality = \"preview\"\n\n[train]\nsteps = \"many\"\n").unwrap();
    for command in ["reconstruct", "train"] {
        let out = glomesh(
            &[command, "--dump-config", "--config", bad.to_str().unwrap()],
            None,
        );
        let needle = if command == "train" {
            // `quality` is reconstruct's: train names it first.
            "bad.toml:1:1: unknown field `quality`"
        } else {
            "bad.toml:4:9: invalid type: string \"many\""
        };
        one_line_error(&out, &[needle]);
    }
}

/// `--masks`: COLMAP's SIFT keeps features only where the mask shows the object (here the left
/// half of three lund-mini photos, masks named by stem as users keep them); without masks the
/// same photos have features on both halves.
#[test]
fn masks_keep_the_features_on_the_object() {
    use glomesh::io::colmap_db::ColmapDatabase;
    use glomesh::pipeline::features::{check_photos, extract_and_match, FeatureOptions};
    let dir = tempfile::tempdir().unwrap();
    let (photos_dir, masks) = (dir.path().join("photos"), dir.path().join("masks"));
    lund_photos(&photos_dir, 3);
    std::fs::create_dir_all(&masks).unwrap();
    let photos = check_photos(&photos_dir).unwrap();
    let (width, height) = (photos[0].1, photos[0].2);
    for (photo, _, _) in &photos {
        let stem = photo.file_stem().unwrap().to_str().unwrap();
        image::GrayImage::from_fn(width, height, |x, _| {
            image::Luma([if x < width / 2 { 255 } else { 0 }])
        })
        .save(masks.join(format!("{stem}.png")))
        .unwrap();
    }
    let options = FeatureOptions {
        max_features: 1024,
        ..FeatureOptions::default()
    };
    let largest_x = |masks: Option<&Path>, name: &str| -> Vec<(usize, f32)> {
        let out = dir.path().join(name);
        std::fs::create_dir_all(&out).unwrap();
        let db = extract_and_match(&photos_dir, masks, &out, &photos, &options, false).unwrap();
        let db = ColmapDatabase::open(&db).unwrap();
        db.images()
            .unwrap()
            .keys()
            .map(|&id| {
                let k = db.keypoints(id).unwrap().unwrap();
                let xs: Vec<f32> = k.data.chunks(k.cols).map(|row| row[0]).collect();
                (xs.len(), xs.iter().copied().fold(0.0, f32::max))
            })
            .collect()
    };
    let half = width as f32 / 2.0;
    let masked = largest_x(Some(&masks), "masked");
    assert_eq!(masked.len(), 3);
    for &(count, max_x) in &masked {
        assert!(count > 100, "{masked:?}");
        assert!(max_x <= half + 1.0, "{masked:?} beyond x = {half}");
    }
    let unmasked = largest_x(None, "unmasked");
    assert!(
        unmasked.iter().all(|&(_, x)| x > half + 50.0),
        "{unmasked:?}"
    );
    // The masks are written binarized in COLMAP's naming beside the database.
    assert!(dir.path().join("masked/masks/01.jpg.png").is_file());
    // And the photos composited onto white for training.
    let on_white = image::open(dir.path().join("masked/photos-on-white/01.jpg"))
        .unwrap()
        .into_rgb8();
    assert_eq!(on_white.dimensions(), (width, height));
    let right = on_white.get_pixel(width - 5, height / 2).0;
    assert!(right.iter().all(|&c| c >= 250), "{right:?}");
}
