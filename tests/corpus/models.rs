//! Sparse models: binary files truncated at sweeps of offsets, with counts, ids, camera models
//! and names garbled; text files with fields missing, misspelled or cut; model directories
//! that are not what they claim.

use std::path::{Path, PathBuf};

use super::harness::{lund, noise, patch, Case, Scratch};
use crate::args;

fn bin_model() -> PathBuf {
    lund().join("sparse/0")
}

fn txt_model() -> PathBuf {
    lund().join("sparse_txt")
}

/// lund-mini's binary model with `file` replaced by `edit(bytes)`.
fn bin_with(s: &Scratch, name: &str, file: &str, edit: impl FnOnce(Vec<u8>) -> Vec<u8>) -> PathBuf {
    let mut edit = Some(edit);
    s.copy_dir(name, &bin_model(), |f, bytes| {
        if f == file {
            (edit.take().unwrap())(bytes)
        } else {
            bytes
        }
    })
}

/// lund-mini's text model with `file` replaced by `edit(text)`.
fn txt_with(s: &Scratch, name: &str, file: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    let mut edit = Some(edit);
    s.copy_dir(name, &txt_model(), |f, bytes| {
        if f == file {
            (edit.take().unwrap())(String::from_utf8(bytes).unwrap()).into_bytes()
        } else {
            bytes
        }
    })
}

/// `text` with its `k`-th non-comment line replaced by `edit(line)`.
fn edit_record(text: String, k: usize, edit: impl FnOnce(&str) -> String) -> String {
    let mut edit = Some(edit);
    let mut seen = 0;
    let mut out = String::new();
    for line in text.lines() {
        if !line.starts_with('#') {
            if seen == k {
                out.push_str(&(edit.take().unwrap())(line));
                out.push('\n');
                seen += 1;
                continue;
            }
            seen += 1;
        }
        out.push_str(line);
        out.push('\n');
    }
    assert!(edit.is_none(), "no record {k}");
    out
}

fn info(model: &Path) -> Vec<std::ffi::OsString> {
    args!["colmap-info", model]
}

/// First image record of images.bin: (offset of its camera id, offset of its name).
fn first_image_offsets() -> (usize, usize) {
    // count u64, id u32, qvec 4 f64, tvec 3 f64
    let camera = 8 + 4 + 7 * 8;
    (camera, camera + 4)
}

pub fn binary_cases(s: &Scratch) -> Vec<Case> {
    let mut cases = Vec::new();
    // Truncation sweeps: the empty file, inside the count, inside the first record, half way,
    // one byte short.
    for file in ["cameras.bin", "images.bin", "points3D.bin"] {
        let len = std::fs::metadata(bin_model().join(file)).unwrap().len() as usize;
        for cut in [0, 5, 8 + 3, len / 2, len - 1] {
            let dir = bin_with(s, &format!("cut-{file}-{cut}"), file, |b| b[..cut].to_vec());
            cases.push(Case::new(
                format!("bin {file} cut at {cut} of {len}"),
                info(&dir),
                &[file, "truncated"],
            ));
        }
    }
    let count = |file: &'static str, n: u64| {
        let dir = bin_with(s, &format!("count-{file}"), file, |b| {
            patch(b, 0, &n.to_le_bytes())
        });
        Case::new(
            format!("bin {file} count {n}"),
            info(&dir),
            &[file, "truncated: needs", "at offset 0"],
        )
        .vm_limit(1 << 20)
    };
    cases.push(count("cameras.bin", 1 << 62));
    cases.push(count("images.bin", u64::MAX));
    cases.push(count("points3D.bin", 1 << 40));
    // cameras.bin: one SIMPLE_RADIAL camera; model id at 12, width at 16.
    let unknown = bin_with(s, "model-99", "cameras.bin", |b| {
        patch(b, 12, &99i32.to_le_bytes())
    });
    cases.push(Case::new(
        "bin camera model id 99",
        info(&unknown),
        &["cameras.bin", "camera 1", "99"],
    ));
    let negative = bin_with(s, "model-neg", "cameras.bin", |b| {
        patch(b, 12, &(-1i32).to_le_bytes())
    });
    cases.push(Case::new(
        "bin camera model id -1",
        info(&negative),
        &["cameras.bin", "camera 1", "-1"],
    ));
    let twice = bin_with(s, "camera-twice", "cameras.bin", |b| {
        let mut out = patch(b.clone(), 0, &2u64.to_le_bytes());
        out.extend_from_slice(&b[8..]);
        out
    });
    cases.push(Case::new(
        "bin camera listed twice",
        info(&twice),
        &["cameras.bin", "camera 1 appears twice"],
    ));
    let trailing = bin_with(s, "cameras-trailing", "cameras.bin", |mut b| {
        b.extend_from_slice(b"junk");
        b
    });
    cases.push(Case::new(
        "bin cameras.bin trailing bytes",
        info(&trailing),
        &["cameras.bin", "4 unexpected bytes after the last record"],
    ));
    let wide = bin_with(s, "camera-wide", "cameras.bin", |b| {
        patch(b, 16, &(1u64 << 40).to_le_bytes())
    });
    cases.push(Case::new(
        "bin camera width 2^40, render",
        args!["render", "--cpu", "--model", wide, "--out", s.out()],
        &["camera-wide", "camera 1 is 1099511627776x384"],
    ));
    let (camera_at, name_at) = first_image_offsets();
    let no_camera = bin_with(s, "image-camera-7", "images.bin", |b| {
        patch(b, camera_at, &7u32.to_le_bytes())
    });
    cases.push(Case::new(
        "bin image uses a missing camera",
        info(&no_camera),
        &["images.bin", "uses camera 7, which is not in the model"],
    ));
    let not_utf8 = bin_with(s, "image-name-utf8", "images.bin", |b| {
        patch(b, name_at, &[0xff])
    });
    cases.push(Case::new(
        "bin image name not UTF-8",
        info(&not_utf8),
        &["images.bin", "name is not UTF-8"],
    ));
    let no_nul = bin_with(s, "image-name-nul", "images.bin", |b| {
        let mut out = patch(b[..name_at].to_vec(), 0, &1u64.to_le_bytes());
        out.extend(std::iter::repeat_n(b'a', 64));
        out
    });
    cases.push(Case::new(
        "bin image name without NUL",
        info(&no_nul),
        &["images.bin", "name has no terminating NUL"],
    ));
    let images_trailing = bin_with(s, "images-trailing", "images.bin", |mut b| {
        b.push(0);
        b
    });
    cases.push(Case::new(
        "bin images.bin trailing byte",
        info(&images_trailing),
        &["images.bin", "1 unexpected bytes"],
    ));
    // points3D.bin: the first point's id is at 8, its track length at 8 + 8 + 24 + 3 + 8 = 51
    // and its first track element's image id at 59.
    let track_image = bin_with(s, "track-image", "points3D.bin", |b| {
        patch(b, 59, &999u32.to_le_bytes())
    });
    cases.push(Case::new(
        "bin track names a missing image",
        info(&track_image),
        &[
            "points3D.bin",
            "track element (999,",
            "is not an observation of it",
        ],
    ));
    let track_index = bin_with(s, "track-index", "points3D.bin", |b| {
        patch(b, 63, &4_000_000u32.to_le_bytes())
    });
    cases.push(Case::new(
        "bin track index out of range",
        info(&track_index),
        &["points3D.bin", "4000000) is not an observation of it"],
    ));
    let point_id = bin_with(s, "point-id", "points3D.bin", |b| {
        patch(b, 8, &123_456u64.to_le_bytes())
    });
    cases.push(Case::new(
        "bin observed point missing",
        info(&point_id),
        &["images.bin", "which is not in the model"],
    ));
    let garbage: Vec<u8> = noise(4096, 4);
    let random = bin_with(s, "random-images", "images.bin", |_| garbage.clone());
    cases.push(
        Case::new(
            "bin images.bin random bytes",
            info(&random),
            &["images.bin"],
        )
        .vm_limit(1 << 20),
    );
    // The same damage through the commands that read a model.
    let half = std::fs::metadata(bin_model().join("images.bin"))
        .unwrap()
        .len()
        / 2;
    let cut = s.path(&format!("cut-images.bin-{half}"));
    let out = s.out();
    cases.push(
        Case::new(
            "bin images.bin truncated, train",
            super::train_args(&cut, &out),
            &["images.bin", "truncated"],
        )
        .keep(&out),
    );
    let out = s.out();
    cases.push(
        Case::new(
            "bin images.bin truncated, render",
            args!["render", "--model", cut, "--out", out],
            &["images.bin", "truncated"],
        )
        .keep(&out),
    );
    let out = s.out();
    cases.push(
        Case::new(
            "bin camera model 99, triangulate",
            args![
                "triangulate",
                "--database",
                lund().join("database.db"),
                "--model",
                unknown,
                "--output",
                out
            ],
            &["cameras.bin", "camera 1"],
        )
        .keep(&out),
    );
    cases
}

pub fn text_cases(s: &Scratch) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut text =
        |name: &str, file: &str, edit: Box<dyn FnOnce(String) -> String>, expect: &[&str]| {
            let dir = txt_with(s, name, file, edit);
            let mut expect = expect.to_vec();
            expect.insert(0, file);
            cases.push(Case::new(format!("txt {name}"), info(&dir), &expect));
        };
    let record = |k: usize, f: fn(&str) -> String| -> Box<dyn FnOnce(String) -> String> {
        Box::new(move |t| edit_record(t, k, f))
    };
    text(
        "unknown camera model",
        "cameras.txt",
        record(0, |l| l.replace("SIMPLE_RADIAL", "FISHEYE_BOGUS")),
        &["line 4", "FISHEYE_BOGUS"],
    );
    text(
        "camera missing a parameter",
        "cameras.txt",
        record(0, |l| l.rsplit_once(' ').unwrap().0.to_string()),
        &["line 4", "parameters"],
    );
    text(
        "camera width not a number",
        "cameras.txt",
        record(0, |l| l.replace(" 512 ", " wide ")),
        &["line 4", "WIDTH", "wide"],
    );
    text(
        "camera line with only an id",
        "cameras.txt",
        record(0, |_| "1".into()),
        &["line 4", "camera"],
    );
    text(
        "camera id negative",
        "cameras.txt",
        record(0, |l| format!("-1{}", &l[1..])),
        &["line 4", "CAMERA_ID", "-1"],
    );
    text(
        "cameras.txt not UTF-8",
        "cameras.txt",
        Box::new(|t| t.replace("SIMPLE_RADIAL", "SIMPLE\u{0}RADIAL")),
        &["line 4"],
    );
    text(
        "cameras.txt empty",
        "cameras.txt",
        Box::new(|_| String::new()),
        &[],
    );
    text(
        "image line without its name",
        "images.txt",
        record(0, |l| l.rsplit_once(' ').unwrap().0.to_string()),
        &["line 5", "image"],
    );
    text(
        "image quaternion not a number",
        "images.txt",
        record(0, |l| l.replacen(" 0.", " zero.", 1)),
        &["line 5", "QW QX QY QZ TX TY TZ"],
    );
    text(
        "keypoint line with two fields",
        "images.txt",
        record(1, |_| "1.5 2.5".into()),
        &["line 6", "2 fields is not a multiple of 3"],
    );
    text(
        "keypoint point id not a number",
        "images.txt",
        record(1, |l| l.replacen(" -1", " none", 1)),
        &["line 6", "POINT3D_ID", "none"],
    );
    text(
        "keypoint point id -7",
        "images.txt",
        record(1, |l| l.replacen(" -1", " -7", 1)),
        &["line 6", "POINT3D_ID -7 is negative"],
    );
    text(
        "images.txt ends after an image line",
        "images.txt",
        Box::new(|t| {
            let mut lines: Vec<&str> = t.lines().collect();
            lines.pop();
            lines.join("\n") + "\n"
        }),
        &["image"],
    );
    text(
        "images.txt cut half way",
        "images.txt",
        Box::new(|t| t[..t.len() / 2].to_string()),
        &[],
    );
    text(
        "image listed twice",
        "images.txt",
        Box::new(|t| {
            let lines: Vec<&str> = t.lines().collect();
            let mut out = t.clone();
            out.push_str(&format!("{}\n{}\n", lines[4], lines[5]));
            out
        }),
        &["appears twice"],
    );
    text(
        "point track of odd length",
        "points3D.txt",
        record(0, |l| format!("{l} 5")),
        &["line 4", "TRACK: 7 fields is not a multiple of 2"],
    );
    text(
        "point colour 300",
        "points3D.txt",
        record(0, |l| l.replacen(" 191 ", " 300 ", 1)),
        &["line 4", "R", "300"],
    );
    text(
        "point x overflows to infinity",
        "points3D.txt",
        record(0, |l| l.replacen("-2.5644458177909493", "1e999", 1)),
        &["line 4", "point 328", "is not finite"],
    );
    text(
        "point line cut after x",
        "points3D.txt",
        record(0, |l| l.split(' ').take(2).collect::<Vec<_>>().join(" ")),
        &["line 4", "point"],
    );
    text(
        "points3D.txt empty",
        "points3D.txt",
        Box::new(|_| String::new()),
        &["which is not in the model"],
    );
    text(
        "points3D.txt binary garbage",
        "points3D.txt",
        Box::new(|_| "\u{1}\u{2}\u{3}\u{7f} garbage \u{fffd}\n".repeat(4)),
        &["line 1"],
    );
    cases
}

pub fn directory_cases(s: &Scratch) -> Vec<Case> {
    let only_cameras = s.copy_dir("only-cameras", &bin_model(), |_, b| b);
    std::fs::remove_file(only_cameras.join("images.bin")).unwrap();
    let empty = s.path("empty-model");
    std::fs::create_dir_all(&empty).unwrap();
    let camera_dir = s.copy_dir("camera-dir", &bin_model(), |_, b| b);
    std::fs::remove_file(camera_dir.join("cameras.bin")).unwrap();
    std::fs::create_dir(camera_dir.join("cameras.bin")).unwrap();
    let looped = s.copy_dir("loop", &bin_model(), |_, b| b);
    std::fs::remove_file(looped.join("points3D.bin")).unwrap();
    std::os::unix::fs::symlink(looped.join("points3D.bin"), looped.join("points3D.bin")).unwrap();
    let zero = s.copy_dir("dev-zero", &bin_model(), |_, b| b);
    std::fs::remove_file(zero.join("images.bin")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", zero.join("images.bin")).unwrap();
    vec![
        Case::new(
            "model without images.bin",
            info(&only_cameras),
            &["images.bin", "No such file or directory"],
        ),
        Case::new(
            "empty model directory",
            info(&empty),
            &["empty-model", "no cameras.bin or cameras.txt"],
        ),
        Case::new(
            "model directory missing",
            info(&s.path("nowhere")),
            &["nowhere", "no such"],
        ),
        Case::new(
            "cameras.bin is a directory",
            args!["colmap-info", camera_dir],
            &["camera-dir/cameras.bin", "is a directory, expected a file"],
        ),
        Case::new(
            "points3D.bin a symlink loop",
            info(&looped),
            &["points3D.bin", "symbolic links"],
        ),
        Case::new(
            "images.bin is /dev/zero",
            info(&zero),
            &["images.bin", "is not a regular file"],
        )
        .vm_limit(1 << 20),
    ]
}
