//! Hostile input through the `glomesh` binary: corrupt sparse models (bin and txt), databases,
//! splat and mesh PLYs, and unusable options. Each case must end with a non-zero exit that is
//! neither a panic (101) nor an abort (134, or any signal), exactly one stderr line
//! `error: ...` naming the file (or option) and the problem, no Debug dump, and every output
//! that existed before byte-identical after. Every bad input is made here from `fixtures/`.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glomesh::io::colmap_model::{read_model, write_model, ModelFormat, SparseModel};
use glomesh::splat::ply::{encode_ply, property_names};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Command-line arguments from paths and strings alike.
macro_rules! args {
    ($($a:expr),* $(,)?) => {
        vec![$(OsString::from(AsRef::<std::ffi::OsStr>::as_ref(&$a))),*]
    };
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

/// A PINHOLE model (what `render` takes; lund-mini's camera is SIMPLE_RADIAL).
fn pinhole_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/garden-mini/sparse")
}

fn images() -> PathBuf {
    fixture().join("images")
}

/// One run of the binary and what its one error line must say.
struct Case {
    name: &'static str,
    args: Vec<OsString>,
    /// Substrings of the error line: the file (or option) and the problem.
    expect: Vec<String>,
    /// Files or directories that must hold the same bytes after the run.
    keep: Vec<PathBuf>,
    /// Runs under `ulimit -v` (KiB): a header count that sized an allocation would abort.
    vm_limit_kib: Option<u64>,
}

impl Case {
    fn new(name: &'static str, args: Vec<OsString>, expect: &[&str]) -> Self {
        Case {
            name,
            args,
            expect: expect.iter().map(|s| s.to_string()).collect(),
            keep: Vec::new(),
            vm_limit_kib: None,
        }
    }

    fn keep(mut self, path: &Path) -> Self {
        self.keep.push(path.to_path_buf());
        self
    }

    fn vm_limit(mut self, kib: u64) -> Self {
        self.vm_limit_kib = Some(kib);
        self
    }
}

/// Every file under `path` (or `path` itself) with its bytes.
fn snapshot(path: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    if path.is_dir() {
        for entry in std::fs::read_dir(path).unwrap() {
            out.extend(snapshot(&entry.unwrap().path()));
        }
    } else if path.exists() {
        out.insert(path.to_path_buf(), std::fs::read(path).unwrap());
    }
    out
}

fn run(case: &Case) -> Output {
    let bin = env!("CARGO_BIN_EXE_glomesh");
    let mut command = match case.vm_limit_kib {
        Some(kib) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
                .arg(bin);
            c
        }
        None => Command::new(bin),
    };
    command.args(&case.args).output().expect("run glomesh")
}

/// What is wrong with the outcome of `case`, if anything.
fn check(case: &Case) -> Option<String> {
    let before: Vec<_> = case.keep.iter().map(|p| snapshot(p)).collect();
    assert!(
        before.iter().all(|s| !s.is_empty()),
        "{}: nothing to keep",
        case.name
    );
    let out = run(case);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let mut problems = Vec::new();
    match (out.status.code(), out.status.signal()) {
        (_, Some(signal)) => problems.push(format!("killed by signal {signal}")),
        (Some(0), _) => problems.push("exit status 0".into()),
        (Some(code @ (101 | 134)), _) => problems.push(format!("exit status {code}")),
        _ => {}
    }
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.len() != 1 {
        problems.push(format!("{} stderr lines", lines.len()));
    }
    let line = lines.first().copied().unwrap_or("");
    if !line.starts_with("error: ") {
        problems.push("no `error: ` line".into());
    }
    for what in &case.expect {
        if !line.contains(what.as_str()) {
            problems.push(format!("does not say {what:?}"));
        }
    }
    // Debug dumps of error structs or options ("Kind { .. }", "Some(..)") are not messages.
    if stderr.contains("panicked") || line.contains(" { ") || line.contains("Some(") {
        problems.push("panic or Debug dump".into());
    }
    for (path, was) in case.keep.iter().zip(&before) {
        if snapshot(path) != *was {
            problems.push(format!("{} changed", path.display()));
        }
    }
    (!problems.is_empty()).then(|| {
        format!(
            "{}: {}\n    args: {:?}\n    stderr: {}",
            case.name,
            problems.join("; "),
            case.args,
            stderr.trim()
        )
    })
}

fn run_cases(cases: &[Case]) {
    let failures: Vec<String> = cases.iter().filter_map(check).collect();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// Scratch space for the bad inputs of one test.
struct Scratch {
    dir: tempfile::TempDir,
}

impl Scratch {
    fn new() -> Self {
        Scratch {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// A directory holding one file, standing for an earlier run's output.
    fn existing_output(&self, name: &str) -> PathBuf {
        let dir = self.path(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("earlier.txt"), b"an earlier run's output\n").unwrap();
        dir
    }

    /// lund-mini's model, changed by `edit`, written in binary to `name`.
    fn model_bin(&self, name: &str, edit: impl FnOnce(&mut SparseModel)) -> PathBuf {
        let mut model = read_model(fixture().join("sparse/0")).unwrap();
        edit(&mut model);
        let dir = self.path(name);
        write_model(&dir, &model, ModelFormat::Binary).unwrap();
        dir
    }

    /// lund-mini's text model with the fields of record `id` in `file` changed by `edit` (text
    /// is edited as text: the text writer would normalize a zero quaternion to the identity).
    fn model_txt(
        &self,
        name: &str,
        file: &str,
        id: &str,
        edit: impl FnOnce(&mut Vec<String>),
    ) -> PathBuf {
        let dir = self.path(name);
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["cameras.txt", "images.txt", "points3D.txt"] {
            std::fs::copy(fixture().join("sparse_txt").join(f), dir.join(f)).unwrap();
        }
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        let mut edit = Some(edit);
        let mut out = String::new();
        // images.txt alternates an image line and its keypoint line.
        let mut record_line = true;
        for line in text.lines() {
            if line.starts_with('#') {
                out.push_str(line);
                out.push('\n');
                continue;
            }
            let mut fields: Vec<String> = line.split(' ').map(String::from).collect();
            if record_line && fields[0] == id {
                if let Some(edit) = edit.take() {
                    edit(&mut fields);
                }
            }
            if file == "images.txt" {
                record_line = !record_line;
            }
            out.push_str(&fields.join(" "));
            out.push('\n');
        }
        assert!(edit.is_none(), "no record {id} in {file}");
        std::fs::write(dir.join(file), out).unwrap();
        dir
    }

    /// A copy of lund-mini's database changed by `sql`.
    fn database(&self, name: &str, sql: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::copy(fixture().join("database.db"), &path).unwrap();
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute_batch(sql).unwrap();
        drop(conn);
        path
    }

    /// 3DGS PLY bytes of lund-mini's initial Gaussians (one per point) and the property names.
    fn splat_bytes() -> (Vec<u8>, Vec<String>) {
        let model = read_model(fixture().join("sparse/0")).unwrap();
        let g = glomesh::train::run::initial_gaussians(&model, &Default::default()).unwrap();
        (encode_ply(&g).unwrap(), property_names(g.sh_degree))
    }

    /// The splats with property `name` of `vertex` set to `value`.
    fn splats(&self, file: &str, edits: &[(usize, &str, f32)]) -> PathBuf {
        let (mut bytes, names) = Self::splat_bytes();
        let marker = b"end_header\n";
        let data = bytes
            .windows(marker.len())
            .position(|w| w == marker)
            .unwrap()
            + marker.len();
        for &(vertex, name, value) in edits {
            let k = names.iter().position(|n| n == name).unwrap();
            let at = data + vertex * names.len() * 4 + k * 4;
            bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
        }
        let path = self.path(file);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn file(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }
}

fn rotate(model: &mut SparseModel, image: u32, q: [f64; 4]) {
    let image = model.images.get_mut(&glomesh::ids::ImageId(image)).unwrap();
    image.cam_from_world.rotation =
        UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]));
}

fn image_name(id: u32) -> String {
    let model = read_model(fixture().join("sparse/0")).unwrap();
    model.images[&glomesh::ids::ImageId(id)].name.clone()
}

fn train_args(model: &Path, output: &Path) -> Vec<OsString> {
    args![
        "train",
        "--model",
        model,
        "--images",
        images(),
        "--output",
        output,
        "--steps",
        "2"
    ]
}

/// NaN and zero quaternions, non-finite translations and points, empty or NaN-focal cameras in
/// binary models, through every command that reads a model (`train` aborted on these in Ceres).
#[test]
fn corrupt_binary_models() {
    let s = Scratch::new();
    let name3 = image_name(3);
    let nan_q = s.model_bin("nan_q", |m| rotate(m, 3, [f64::NAN, 0.0, 0.0, 0.0]));
    let zero_q = s.model_bin("zero_q", |m| rotate(m, 3, [0.0; 4]));
    let nan_t = s.model_bin("nan_t", |m| {
        let image = m.images.values_mut().nth(4).unwrap();
        image.cam_from_world.translation.vector.y = f64::NAN;
    });
    let camera = |edit: fn(&mut glomesh::camera::Camera)| {
        move |m: &mut SparseModel| edit(m.cameras.values_mut().next().unwrap())
    };
    let empty = s.model_bin("empty_camera", camera(|c| (c.width, c.height) = (0, 0)));
    let zero_f = s.model_bin("zero_focal", camera(|c| c.params[0] = 0.0));
    let nan_f = s.model_bin("nan_focal", camera(|c| c.params[0] = f64::NAN));
    let inf_pp = s.model_bin("inf_pp", camera(|c| c.params[2] = f64::INFINITY));
    let nan_point = s.model_bin("nan_point", |m| {
        m.points.values_mut().nth(10).unwrap().xyz = Vector3::new(1.0, f64::NAN, 2.0);
    });
    let nan_keypoint = s.model_bin("nan_keypoint", |m| {
        let image = m.images.values_mut().next().unwrap();
        let p = image
            .points2d
            .iter_mut()
            .find(|p| p.point3d_id.is_some())
            .unwrap();
        p.xy.x = f64::NAN;
    });
    let out = s.existing_output("out");
    let triangulated = s.path("triangulated");
    copy_dir(&fixture().join("sparse/0"), &triangulated);
    let db = fixture().join("database.db");
    let quaternion_nan =
        format!("image 3 (name {name3}): quaternion (NaN, 0, 0, 0) is not a rotation");
    let quaternion_zero =
        format!("image 3 (name {name3}): quaternion (0, 0, 0, 0) is not a rotation");
    let cases = [
        Case::new(
            "bin NaN quaternion, train",
            train_args(&nan_q, &out),
            &["images.bin", &quaternion_nan],
        )
        .keep(&out),
        Case::new(
            "bin zero quaternion, train",
            train_args(&zero_q, &out),
            &["images.bin", &quaternion_zero],
        )
        .keep(&out),
        Case::new(
            "bin zero quaternion, triangulate",
            args![
                "triangulate",
                "--database",
                db,
                "--model",
                zero_q,
                "--output",
                triangulated
            ],
            &["images.bin", &quaternion_zero],
        )
        .keep(&triangulated),
        Case::new(
            "bin NaN quaternion, render",
            args!["render", "--model", nan_q, "--out", out],
            &["images.bin", &quaternion_nan],
        )
        .keep(&out),
        Case::new(
            "bin NaN translation",
            args!["colmap-info", nan_t],
            &["images.bin", "translation (", "NaN", "is not finite"],
        ),
        Case::new(
            "bin 0x0 camera",
            args!["colmap-info", empty],
            &[
                "cameras.bin",
                "camera 1: size 0x0: width and height must be > 0",
            ],
        ),
        Case::new(
            "bin zero focal, render",
            args!["render", "--model", zero_f, "--out", out],
            &["cameras.bin", "camera 1: focal length f is 0, must be > 0"],
        )
        .keep(&out),
        Case::new(
            "bin NaN focal, train",
            train_args(&nan_f, &out),
            &["cameras.bin", "camera 1: parameter f is NaN (not finite)"],
        )
        .keep(&out),
        Case::new(
            "bin infinite principal point",
            args!["colmap-info", inf_pp],
            &["cameras.bin", "camera 1: parameter cy is inf"],
        ),
        Case::new(
            "bin NaN point, render",
            args!["render", "--cpu", "--model", nan_point, "--out", out],
            &["points3D.bin", "position (1, NaN, 2) is not finite"],
        )
        .keep(&out),
        Case::new(
            "bin NaN observed keypoint",
            args!["colmap-info", nan_keypoint],
            &["images.bin", "observes a point but is not finite"],
        ),
    ];
    run_cases(&cases);
}

/// The same damage in text models, edited as text.
#[test]
fn corrupt_text_models() {
    let s = Scratch::new();
    let name3 = image_name(3);
    let quaternion = |q: &'static [&'static str]| {
        move |f: &mut Vec<String>| {
            for (k, v) in q.iter().enumerate() {
                f[1 + k] = v.to_string();
            }
        }
    };
    let nan_q = s.model_txt(
        "nan_q",
        "images.txt",
        "3",
        quaternion(&["nan", "0", "0", "0"]),
    );
    let zero_q = s.model_txt(
        "zero_q",
        "images.txt",
        "3",
        quaternion(&["0", "0", "0", "0"]),
    );
    let inf_t = s.model_txt("inf_t", "images.txt", "5", |f| f[6] = "inf".into());
    let zero_h = s.model_txt("zero_h", "cameras.txt", "1", |f| f[3] = "0".into());
    let neg_f = s.model_txt("neg_f", "cameras.txt", "1", |f| f[4] = "-290".into());
    let nan_k = s.model_txt("nan_k", "cameras.txt", "1", |f| f[7] = "NaN".into());
    let inf_point = s.model_txt("inf_point", "points3D.txt", "328", |f| f[3] = "-inf".into());
    let out = s.existing_output("out");
    let triangulated = s.existing_output("triangulated");
    let db = fixture().join("database.db");
    let quaternion_nan =
        format!("image 3 (name {name3}): quaternion (NaN, 0, 0, 0) is not a rotation");
    let quaternion_zero =
        format!("image 3 (name {name3}): quaternion (0, 0, 0, 0) is not a rotation");
    let cases = [
        Case::new(
            "txt NaN quaternion, train",
            train_args(&nan_q, &out),
            &["images.txt", &quaternion_nan],
        )
        .keep(&out),
        Case::new(
            "txt zero quaternion, train",
            train_args(&zero_q, &out),
            &["images.txt", &quaternion_zero],
        )
        .keep(&out),
        Case::new(
            "txt zero quaternion, triangulate",
            args![
                "triangulate",
                "--database",
                db,
                "--model",
                zero_q,
                "--output",
                triangulated
            ],
            &["images.txt", &quaternion_zero],
        )
        .keep(&triangulated),
        Case::new(
            "txt infinite translation",
            args!["colmap-info", inf_t],
            &["images.txt", "image 5 (name", "translation (", "inf"],
        ),
        Case::new(
            "txt zero height, train",
            train_args(&zero_h, &out),
            &["cameras.txt", "camera 1: size 512x0"],
        )
        .keep(&out),
        Case::new(
            "txt negative focal",
            args!["colmap-info", neg_f],
            &["cameras.txt", "camera 1: focal length f is -290"],
        ),
        Case::new(
            "txt NaN distortion",
            args!["colmap-info", nan_k],
            &["cameras.txt", "camera 1: parameter k is NaN"],
        ),
        Case::new(
            "txt infinite point, render",
            args!["render", "--model", inf_point, "--out", out],
            &[
                "points3D.txt",
                "point 328: position (",
                "-inf",
                "is not finite",
            ],
        )
        .keep(&out),
    ];
    run_cases(&cases);
}

/// Unusable cameras and wrongly typed columns in `database.db`.
#[test]
fn corrupt_databases() {
    let s = Scratch::new();
    let params = |f: f64| {
        let bytes: Vec<u8> = [f, 256.0, 192.0, 0.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        format!("UPDATE cameras SET params = x'{hex}' WHERE camera_id = 1;")
    };
    let empty = s.database("empty.db", "UPDATE cameras SET width = 0, height = 0;");
    let zero_f = s.database("zero_focal.db", &params(0.0));
    let nan_f = s.database("nan_focal.db", &params(f64::NAN));
    let text_width = s.database("text_width.db", "UPDATE cameras SET width = 'wide';");
    let text_camera = s.database(
        "text_camera.db",
        "UPDATE images SET camera_id = 'one' WHERE image_id = 4;",
    );
    let db_dir = s.path("dir.db");
    std::fs::create_dir(&db_dir).unwrap();
    let out = s.existing_output("out");
    let triangulated = s.existing_output("triangulated");
    let model = fixture().join("sparse/0");
    let sfm = |db: &Path| args!["sfm", "--database", db, "--output", out];
    let case = |name, args: Vec<OsString>, expect: &[&str]| Case {
        name,
        args,
        expect: expect.iter().map(|s| s.to_string()).collect(),
        keep: vec![out.clone()],
        vm_limit_kib: None,
    };
    let cases = [
        case(
            "db 0x0 camera, sfm",
            sfm(&empty),
            &["empty.db", "table cameras, camera_id 1: size 0x0"],
        ),
        case(
            "db zero focal, sfm",
            sfm(&zero_f),
            &[
                "zero_focal.db",
                "table cameras, camera_id 1: focal length f is 0",
            ],
        ),
        Case::new(
            "db NaN focal, triangulate",
            args![
                "triangulate",
                "--database",
                nan_f,
                "--model",
                model,
                "--output",
                triangulated
            ],
            &[
                "nan_focal.db",
                "table cameras, camera_id 1: parameter f is NaN",
            ],
        )
        .keep(&triangulated),
        Case::new(
            "db text width, colmap-info",
            args!["colmap-info", text_width],
            &[
                "text_width.db",
                "table cameras, camera_id 1: sqlite: Invalid column type Text",
            ],
        ),
        case(
            "db text camera_id, sfm",
            sfm(&text_camera),
            &[
                "text_camera.db",
                "table images, image_id 4: sqlite: Invalid column type Text",
            ],
        ),
        case(
            "db is a directory, sfm",
            sfm(&db_dir),
            &["dir.db", "is a directory, expected a COLMAP database file"],
        ),
    ];
    run_cases(&cases);
}

/// Splat PLYs: a header count beyond the data, NaN anywhere, zero quaternions, absurd scales.
#[test]
fn corrupt_splat_plys() {
    let s = Scratch::new();
    let model = fixture().join("sparse/0");
    let (bytes, _) = Scratch::splat_bytes();
    let n = read_model(&model).unwrap().points.len();
    let line = format!("element vertex {n}\n");
    let at = bytes
        .windows(line.len())
        .position(|w| w == line.as_bytes())
        .unwrap();
    let mut huge = bytes[..at].to_vec();
    huge.extend(b"element vertex 1000000000000\n");
    huge.extend(&bytes[at + line.len()..]);
    let huge = s.file("huge.ply", huge);
    let nan_x = s.splats("nan_x.ply", &[(5, "x", f32::NAN)]);
    let nan_normal = s.splats("nan_normal.ply", &[(7, "nx", f32::NAN)]);
    let zero_q = s.splats(
        "zero_q.ply",
        &[
            (9, "rot_0", 0.0),
            (9, "rot_1", 0.0),
            (9, "rot_2", 0.0),
            (9, "rot_3", 0.0),
        ],
    );
    let big_scale = s.splats("big_scale.ply", &[(11, "scale_2", 25.0)]);
    let ply_dir = s.path("dir.ply");
    std::fs::create_dir(&ply_dir).unwrap();
    let out = s.existing_output("out");
    let pinhole = pinhole_model();
    let render = |ply: &Path| args!["render", "--model", pinhole, "--splats", ply, "--out", out];
    let case = |name, ply: &Path, expect: &[&str]| Case {
        name,
        args: render(ply),
        expect: expect.iter().map(|s| s.to_string()).collect(),
        keep: vec![out.clone()],
        vm_limit_kib: None,
    };
    let cases = [
        case(
            "ply vertex count beyond the file",
            &huge,
            &["huge.ply", "data truncated: 1000000000000 vertices"],
        )
        .vm_limit(2 << 20),
        case(
            "ply NaN position",
            &nan_x,
            &["nan_x.ply", "vertex 5", "`x` is NaN"],
        ),
        case(
            "ply NaN in an ignored normal",
            &nan_normal,
            &["nan_normal.ply", "vertex 7", "`nx` is NaN"],
        ),
        case(
            "ply zero quaternion",
            &zero_q,
            &[
                "zero_q.ply",
                "vertex 9",
                "rot_0..3 is [0.0, 0.0, 0.0, 0.0], not a rotation",
            ],
        ),
        case(
            "ply log scale 25",
            &big_scale,
            &[
                "big_scale.ply",
                "vertex 11",
                "`scale_2` is 25, a log scale above 20",
            ],
        ),
        case(
            "ply is a directory",
            &ply_dir,
            &["dir.ply", "is a directory, expected a file"],
        ),
    ];
    run_cases(&cases);
}

/// Mesh files whose header counts exceed the file: under a 1 GiB address-space cap, a reader
/// that reserved by the header (it did, up to 1.5 GiB) aborts.
#[test]
fn corrupt_meshes() {
    let s = Scratch::new();
    let ply = s.file(
        "huge.ply",
        "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n\
         property float y\nproperty float z\nelement face 1\nproperty list uchar int \
         vertex_indices\nend_header\n\0\0\0\0",
    );
    let fandisk = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/meshes/fandisk.off"),
    )
    .unwrap();
    let off = s.file(
        "huge.off",
        fandisk.replacen("6475 12946 0", "1000000000000 12946 0", 1),
    );
    let faces = s.file(
        "faces.off",
        fandisk.replacen("6475 12946 0", "6475 9000000000 0", 1),
    );
    let mesh_dir = s.path("dir.off");
    std::fs::create_dir(&mesh_dir).unwrap();
    let html = s.file("report.html", "an earlier report\n");
    let quality = |mesh: &Path| args!["quality", mesh, "--html", html];
    let case = |name, mesh: &Path, expect: &[&str]| Case {
        name,
        args: quality(mesh),
        expect: expect.iter().map(|s| s.to_string()).collect(),
        keep: vec![html.clone()],
        vm_limit_kib: Some(1 << 20),
    };
    let cases = [
        case(
            "mesh PLY vertex count beyond the file",
            &ply,
            &[
                "huge.ply",
                "PLY: truncated: the header declares 1000000000000 vertex records",
            ],
        ),
        case(
            "mesh OFF vertex count beyond the file",
            &off,
            &[
                "huge.off",
                "OFF: truncated: the header declares 1000000000000 vertices",
            ],
        ),
        case(
            "mesh OFF face count beyond the file",
            &faces,
            &[
                "faces.off",
                "OFF: truncated: the header declares 6475 vertices and 9000000000 faces",
            ],
        ),
        case(
            "mesh is a directory",
            &mesh_dir,
            &["dir.off", "is a directory, expected a file"],
        ),
    ];
    run_cases(&cases);
}

/// Options that parse but cannot be used, refused before any file is written.
#[test]
fn unusable_options() {
    let s = Scratch::new();
    let model_copy = s.path("model");
    copy_dir(&fixture().join("sparse/0"), &model_copy);
    let db = fixture().join("database.db");
    let model = fixture().join("sparse/0");
    let out = s.existing_output("out");
    let inside = model_copy.join("sub");
    let txt_twin = s.path("twin");
    let twin_txt = s.path("twin-txt");
    copy_dir(&fixture().join("sparse_txt"), &twin_txt);
    let pinhole = pinhole_model();
    let render = |near: &str| {
        args![
            "render",
            "--model",
            pinhole,
            "--out",
            out,
            format!("--near={near}")
        ]
    };
    let case = |name, args: Vec<OsString>, expect: &[&str]| Case {
        name,
        args,
        expect: expect.iter().map(|s| s.to_string()).collect(),
        keep: vec![out.clone()],
        vm_limit_kib: None,
    };
    let triangulate = |model: &Path, output: &Path, text: bool| {
        let mut a = args![
            "triangulate",
            "--database",
            db,
            "--model",
            model,
            "--output",
            output
        ];
        if text {
            a.push("--text".into());
        }
        a
    };
    let mut train = train_args(&model, &out);
    train.extend(["--max-gaussians".into(), "0".into()]);
    let mut downscale = train[..train.len() - 2].to_vec();
    downscale.extend(["--downscale".into(), "0".into()]);
    let cases = [
        case(
            "render --near NaN",
            render("NaN"),
            &["--near NaN: must be a finite number > 0"],
        ),
        case(
            "render --near 0",
            render("0"),
            &["--near 0: must be a finite number > 0"],
        ),
        case("render --near -1", render("-1"), &["--near -1: must be"]),
        case(
            "train --max-gaussians 0",
            train,
            &["--max-gaussians 0: must be at least 1"],
        ),
        case(
            "train --downscale 0",
            downscale,
            &["--downscale 0: must be at least 1"],
        ),
        Case {
            keep: vec![model_copy.clone()],
            ..case(
                "triangulate --output = --model",
                triangulate(&model_copy, &model_copy, false),
                &["--output", "is the input model directory"],
            )
        },
        Case {
            keep: vec![model_copy.clone()],
            ..case(
                "triangulate --output inside --model",
                triangulate(&model_copy, &inside, false),
                &["sub: lies inside the input model directory"],
            )
        },
        Case {
            keep: vec![twin_txt.clone()],
            ..case(
                "triangulate --text onto the model",
                triangulate(&twin_txt, &txt_twin, true),
                &["twin-txt: is the input model directory"],
            )
        },
    ];
    run_cases(&cases);
}

/// Wrong kinds of path and what a model really lacks.
#[test]
fn misleading_messages() {
    let s = Scratch::new();
    let no_tracks = s.model_bin("no_tracks", |m| {
        for point in m.points.values_mut() {
            point.track.clear();
        }
        for image in m.images.values_mut() {
            for p in &mut image.points2d {
                p.point3d_id = None;
            }
        }
    });
    let out = s.existing_output("out");
    let file = s.file("model-file", "not a model\n");
    let model = fixture().join("sparse/0");
    let mut images_file = train_args(&model, &out);
    images_file[4] = file.clone().into();
    let cases = [
        Case::new(
            "train on points without tracks",
            train_args(&no_tracks, &out),
            &["no_tracks", "none of the model's 382 3D points has a track"],
        )
        .keep(&out),
        Case::new(
            "train --model is a file",
            train_args(&file, &out),
            &["model-file", "is a file, expected a sparse model directory"],
        )
        .keep(&out),
        Case::new(
            "train --images is a file",
            images_file,
            &["model-file", "is a file, expected the images directory"],
        )
        .keep(&out),
    ];
    run_cases(&cases);
}

/// A GPU command run without `XDG_RUNTIME_DIR` prints nothing about it (Mesa's Wayland probe
/// used to print two "error:" lines on success) and leaves no runtime directory behind.
#[test]
fn gpu_commands_are_quiet_without_xdg_runtime_dir() {
    let child = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("gpu-info")
        .env_remove("XDG_RUNTIME_DIR")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let prefix = format!("glomesh-runtime-{pid}-");
    let left: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}
