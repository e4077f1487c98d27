//! The later stages: `features` (one photo, a cut JPEG, a bad option, an existing database),
//! `mesh` (a run directory missing its splats or with bad ones, bad options,
//! an output over its input), `reconstruct` (too few photos, photos of two sizes, a cut JPEG,
//! an output inside the photos, a bad config) and `report` (no reconstruct run). Each fails
//! before any GPU or COLMAP work.

use super::harness::{lund, noise, root, Case, Scratch};
use crate::args;

fn mesh_cases(s: &Scratch) -> Vec<Case> {
    // A run directory as `glomesh train` leaves it, but for the file a case breaks.
    let run = s.path("mesh-run");
    let garden = root().join("fixtures/garden-mini/sparse");
    s.copy_dir("mesh-run/sparse", &garden, |_, b| b);
    let model = glomesh::io::colmap_model::read_model(&garden).unwrap();
    let gaussians = glomesh::splat::init::initial_gaussians(&model, &Default::default()).unwrap();
    glomesh::splat::ply::write_ply(&run.join("splats.ply"), &gaussians).unwrap();
    let config = glomesh::train::config::TrainConfig::default();
    s.file("mesh-run/config.toml", config.to_toml().unwrap());
    let garbled = s.copy_dir("mesh-garbled/sparse", &garden, |_, b| b);
    let garbled = garbled.parent().unwrap().to_path_buf();
    std::fs::copy(run.join("config.toml"), garbled.join("config.toml")).unwrap();
    std::fs::write(garbled.join("splats.ply"), noise(2048, 7)).unwrap();
    let empty = s.path("mesh-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = s.out();
    let mesh = |run: &std::path::Path, output: &std::path::Path, extra: &[&str]| {
        let mut a = args!["mesh", "--run", run, "--output", output];
        a.extend(extra.iter().map(std::ffi::OsString::from));
        a
    };
    vec![
        Case::new(
            "mesh --run without splats.ply",
            mesh(&empty, &out.join("m.obj"), &[]),
            &["mesh-empty", "no splats.ply"],
        )
        .keep(&out),
        Case::new(
            "mesh --run with garbled splats.ply",
            mesh(&garbled, &out.join("m.obj"), &[]),
            &["mesh-garbled/splats.ply", "header"],
        )
        .keep(&out)
        .keep(&garbled),
        Case::new(
            "mesh --output .stl",
            mesh(&run, &out.join("m.stl"), &[]),
            &["m.stl", "must end in .obj, .glb or .ply"],
        )
        .keep(&out),
        Case::new(
            "mesh --max-pivots 3",
            mesh(&run, &out.join("m.obj"), &["--max-pivots", "3"]),
            &["--max-pivots 3", "at least 9"],
        )
        .keep(&out),
        Case::new(
            "mesh --output = RUN/splats.ply",
            mesh(&run, &run.join("splats.ply"), &[]),
            &["splats.ply", "is the splats.ply file"],
        )
        .keep(&run),
    ]
}

/// A folder `name` in the scratch dir with these lund-mini photos.
fn lund_photos(s: &Scratch, name: &str, files: &[&str]) -> std::path::PathBuf {
    let photos = lund().join("images");
    let dir = s.path(name);
    std::fs::create_dir_all(&dir).unwrap();
    for f in files {
        std::fs::copy(photos.join(f), dir.join(f)).unwrap();
    }
    dir
}

fn reconstruct_cases(s: &Scratch) -> Vec<Case> {
    let copy = |name: &str, files: &[&str]| lund_photos(s, name, files);
    let none = copy("photos-none", &[]);
    let one = copy("photos-one", &["01.jpg"]);
    let two = copy("photos-two", &["01.jpg", "02.jpg"]);
    let mixed = copy("photos-mixed", &["01.jpg"]);
    image::RgbImage::new(100, 80)
        .save(mixed.join("02.jpg"))
        .unwrap();
    let cut = copy("photos-cut", &["01.jpg", "02.jpg"]);
    let bytes = std::fs::read(cut.join("02.jpg")).unwrap();
    std::fs::write(cut.join("02.jpg"), &bytes[..bytes.len() / 2]).unwrap();
    let bad_config = s.file("reconstruct.toml", "[train\nsteps = 3\n");
    let reconstruct = |dir: &std::path::Path, output: &std::path::Path| {
        args!["reconstruct", dir, "--output", output]
    };
    let out = s.out();
    let mut with_config = reconstruct(&two, &out);
    with_config.extend(args!["--config", bad_config]);
    vec![
        Case::new(
            "reconstruct no photos",
            reconstruct(&none, &out),
            &["photos-none", "0 photo(s)", "at least 2"],
        )
        .keep(&out),
        Case::new(
            "reconstruct one photo",
            reconstruct(&one, &out),
            &["photos-one", "1 photo(s)"],
        )
        .keep(&out),
        Case::new(
            "reconstruct photos of two sizes",
            reconstruct(&mixed, &out),
            &["photos-mixed/02.jpg", "100×80", "one size"],
        )
        .keep(&out),
        Case::new(
            "reconstruct a cut JPEG",
            reconstruct(&cut, &out),
            &["photos-cut/02.jpg", "truncated"],
        )
        .keep(&out)
        .keep(&cut),
        Case::new(
            "reconstruct --output inside the photos",
            reconstruct(&two, &two.join("run")),
            &["--output", "lies inside the IMAGES_DIR directory"],
        )
        .keep(&two),
        Case::new(
            "reconstruct --config not TOML",
            with_config,
            &["reconstruct.toml"],
        )
        .keep(&out),
        Case::new(
            "reconstruct photos missing",
            reconstruct(&s.path("no-photos-here"), &out),
            &["no-photos-here", "No such file"],
        )
        .keep(&out),
    ]
}

fn report_cases(s: &Scratch) -> Vec<Case> {
    let photos = lund().join("images");
    let empty = s.path("report-empty");
    std::fs::create_dir_all(&empty).unwrap();
    vec![
        Case::new(
            "report --run missing",
            args!["report", "--run", s.path("no-run"), "--images", photos],
            &["no-run", "not a reconstruct run directory"],
        ),
        Case::new(
            "report --run of no reconstruct",
            args!["report", "--run", empty, "--images", photos],
            &["report-empty", "no 03-train/metrics.json"],
        )
        .keep(&empty),
    ]
}

/// `features` (path F): bad photo folders and options are refused before the networks run or
/// the database is opened; a refused run leaves the output folder as it was.
fn features_cases(s: &Scratch) -> Vec<Case> {
    let copy = |name: &str, files: &[&str]| lund_photos(s, name, files);
    let one = copy("features-one", &["01.jpg"]);
    let two = copy("features-two", &["01.jpg", "02.jpg"]);
    let cut = copy("features-cut", &["01.jpg", "02.jpg"]);
    let bytes = std::fs::read(cut.join("02.jpg")).unwrap();
    std::fs::write(cut.join("02.jpg"), &bytes[..bytes.len() / 2]).unwrap();
    let out = s.out();
    let existing = s.file("features-existing.db", "not a database");
    let features = |dir: &std::path::Path, db: &std::path::Path, extra: &[&str]| {
        let mut a = args!["features", "--images", dir, "--database", db];
        a.extend(extra.iter().map(std::ffi::OsString::from));
        a
    };
    let db = out.join("f.db");
    vec![
        Case::new(
            "features one photo",
            features(&one, &db, &[]),
            &["features-one", "1 photo(s)", "at least 2"],
        )
        .keep(&out),
        Case::new(
            "features a cut JPEG",
            features(&cut, &db, &[]),
            &["features-cut/02.jpg", "truncated"],
        )
        .keep(&out)
        .keep(&cut),
        Case::new(
            "features --k 0",
            features(&two, &db, &["--k", "0"]),
            &["--k", "at least 1"],
        )
        .keep(&out),
        Case::new(
            "features --database exists",
            features(&two, &existing, &[]),
            &["features-existing.db", "exists"],
        )
        .keep(&existing),
        Case::new(
            "features --masks without a photo's mask",
            features(&two, &db, &["--masks", two.to_str().unwrap()]),
            &["features-two/01.jpg.png", "the mask of"],
        )
        .keep(&out),
    ]
}

/// `pairs`: a database that is not one, options that choose no pair, and a list that would
/// overwrite its database are one line each.
fn pairs_cases(s: &Scratch) -> Vec<Case> {
    let out = s.out();
    let list = out.join("pairs.txt");
    let text = s.file("pairs-text.db", "this is not a database\n".repeat(10));
    let db = lund().join("database.db");
    let pairs = |db: &std::path::Path, list: &std::path::Path, extra: &[&str]| {
        let mut a = args!["pairs", "--database", db, "--output", list];
        a.extend(extra.iter().map(std::ffi::OsString::from));
        a
    };
    vec![
        Case::new(
            "pairs a text file",
            pairs(&text, &list, &[]),
            &["pairs-text.db", "no SQLite magic string"],
        )
        .keep(&out),
        Case::new(
            "pairs --k 0",
            pairs(&db, &list, &["--k", "0"]),
            &["--k", "at least 1"],
        )
        .keep(&out),
        Case::new(
            "pairs --output is the database",
            pairs(&text, &text, &[]),
            &["--output", "pairs-text.db"],
        )
        .keep(&text),
    ]
}

pub fn cases(s: &Scratch) -> Vec<Case> {
    let mut cases = mesh_cases(s);
    cases.extend(features_cases(s));
    cases.extend(pairs_cases(s));
    cases.extend(reconstruct_cases(s));
    cases.extend(report_cases(s));
    cases
}
