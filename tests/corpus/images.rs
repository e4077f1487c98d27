//! Photos: cut, garbled, empty, of another size, missing or a directory, through every command
//! that reads them (`train`, `sfm --images`, `triangulate --images`, `colmap-info --images`).

use std::ffi::OsString;
use std::path::PathBuf;

use super::harness::{lund, noise, Case, Scratch};
use crate::args;

/// lund-mini's images with `05.jpg` replaced by `bytes` (removed for `None`, a directory for
/// an empty `Some` with `dir`).
fn images_with(s: &Scratch, name: &str, bytes: Option<Vec<u8>>, dir: bool) -> PathBuf {
    let to = s.copy_dir(name, &lund().join("images"), |_, b| b);
    let target = to.join("05.jpg");
    std::fs::remove_file(&target).unwrap();
    match (bytes, dir) {
        (_, true) => std::fs::create_dir(&target).unwrap(),
        (Some(b), false) => std::fs::write(&target, b).unwrap(),
        (None, false) => {}
    }
    to
}

fn smaller_jpeg() -> Vec<u8> {
    let img = image::open(lund().join("images/05.jpg")).unwrap();
    let small = img.resize_exact(256, 192, image::imageops::FilterType::Triangle);
    let mut out = std::io::Cursor::new(Vec::new());
    small.write_to(&mut out, image::ImageFormat::Jpeg).unwrap();
    out.into_inner()
}

pub fn cases(s: &Scratch) -> Vec<Case> {
    let jpeg = std::fs::read(lund().join("images/05.jpg")).unwrap();
    let garbage: Vec<u8> = noise(jpeg.len(), 5);
    let mut header_only = jpeg[..2].to_vec();
    header_only.extend_from_slice(&garbage[..4000]);
    let variants: Vec<(&str, Option<Vec<u8>>, bool, &str)> = vec![
        (
            "cut half way",
            Some(jpeg[..jpeg.len() / 2].to_vec()),
            false,
            "truncated: the JPEG data ends",
        ),
        (
            "cut at 600 bytes",
            Some(jpeg[..600].to_vec()),
            false,
            "truncated: the JPEG data ends",
        ),
        ("random bytes", Some(garbage), false, "cannot decode"),
        (
            "JPEG marker then garbage",
            Some(header_only),
            false,
            "truncated: the JPEG data ends",
        ),
        ("empty", Some(Vec::new()), false, "cannot decode"),
        (
            "another size",
            Some(smaller_jpeg()),
            false,
            "image is 256x192 but",
        ),
        ("missing", None, false, "no such file"),
        ("a directory", None, true, "is a directory"),
    ];
    let model = lund().join("sparse/0");
    let db = lund().join("database.db");
    let mut cases = Vec::new();
    for (k, (name, bytes, dir, expect)) in variants.into_iter().enumerate() {
        let images = images_with(s, &format!("images-{k}"), bytes, dir);
        let file = images.join("05.jpg");
        let file = file.to_string_lossy().into_owned();
        let expect = [file.as_str(), expect];
        let commands: Vec<(&str, Vec<OsString>)> = vec![
            ("train", super::train_images_args(&model, &images, &s.out())),
            (
                "sfm --images",
                args![
                    "sfm",
                    "--database",
                    db,
                    "--images",
                    images,
                    "--output",
                    s.out()
                ],
            ),
            (
                "triangulate --images",
                args![
                    "triangulate",
                    "--database",
                    db,
                    "--model",
                    model,
                    "--images",
                    images,
                    "--output",
                    s.out().join("tri")
                ],
            ),
            (
                "colmap-info --images",
                args!["colmap-info", model, "--images", images],
            ),
        ];
        for (command, a) in commands {
            // The output (the last path argument's directory) keeps its earlier file.
            let out = a
                .iter()
                .map(std::path::Path::new)
                .find(|p| p.starts_with(s.path("")) && p.to_string_lossy().contains("/out-"))
                .map(|p| {
                    let mut p = p.to_path_buf();
                    if p.ends_with("tri") {
                        p.pop();
                    }
                    p
                });
            let mut case = Case::new(format!("image {name}, {command}"), a, &expect);
            if let Some(out) = out {
                case = case.keep(&out);
            }
            cases.push(case);
        }
    }
    cases
}
