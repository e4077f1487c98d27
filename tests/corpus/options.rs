//! Command-line values: ones clap refuses (usage errors, status 2) and ones that parse but
//! cannot be used (status 1, refused before any file is read or written).

use std::ffi::OsString;

use super::harness::{lund, root, Case, Scratch};
use crate::args;

pub fn cases(s: &Scratch) -> Vec<Case> {
    let model = lund().join("sparse/0");
    let db = lund().join("database.db");
    let pinhole = root().join("fixtures/garden-mini/sparse");
    let mesh = root().join("fixtures/meshes/fandisk.off");
    let mut cases = Vec::new();
    // Values our checks refuse: (name, args, what the line says).
    let mut ours =
        |name: &str, a: Vec<OsString>, expect: &[&str], out: Option<&std::path::Path>| {
            let mut case = Case::new(format!("option {name}"), a, expect);
            if let Some(out) = out {
                case = case.keep(out);
            }
            cases.push(case);
        };
    for (value, expect) in [
        ("0", "--needle-ratio 0"),
        ("NaN", "--needle-ratio NaN"),
        ("-3", "--needle-ratio -3"),
        ("inf", "--needle-ratio inf"),
    ] {
        let html = s.out();
        ours(
            &format!("quality --needle-ratio {value}"),
            args![
                "quality",
                mesh,
                "--html",
                html.join("q.html"),
                format!("--needle-ratio={value}")
            ],
            &[expect],
            Some(&html),
        );
    }
    for value in ["80", "181", "NaN"] {
        let html = s.out();
        ours(
            &format!("quality --cap-angle {value}"),
            args![
                "quality",
                mesh,
                "--html",
                html.join("q.html"),
                format!("--cap-angle={value}")
            ],
            &[&format!("--cap-angle {value}")],
            Some(&html),
        );
    }
    let triangulate = |extra: &str, out: &std::path::Path| {
        let mut a = args![
            "triangulate",
            "--database",
            db,
            "--model",
            model,
            "--output",
            out
        ];
        a.push(extra.into());
        a
    };
    for (option, value) in [
        ("max-reprojection-error", "0"),
        ("max-reprojection-error", "-1"),
        ("max-reprojection-error", "NaN"),
        ("min-triangulation-angle", "-1"),
        ("min-triangulation-angle", "NaN"),
        ("min-triangulation-angle", "inf"),
    ] {
        let out = s.out();
        ours(
            &format!("triangulate --{option} {value}"),
            triangulate(&format!("--{option}={value}"), &out.join("tri")),
            &[&format!("--{option} {value}: must be")],
            Some(&out),
        );
    }
    let out = s.out();
    ours(
        "render --near inf",
        args!["render", "--model", pinhole, "--out", out, "--near=inf"],
        &["--near inf: must be a finite number > 0"],
        Some(&out),
    );
    for (option, value) in [
        ("pose-lr-rotation", "-1"),
        ("pose-lr-rotation", "NaN"),
        ("pose-lr-translation", "inf"),
        ("pose-lr-final-fraction", "-0.5"),
        ("pose-lr-final-fraction", "2"),
        ("ba-weight", "-1"),
        ("ba-weight", "NaN"),
        ("steps", "0"),
    ] {
        let out = s.out();
        let mut a = super::train_args(&model, &out);
        // The option given last wins for our checks; clap refuses a repeated --steps.
        if option == "steps" {
            a.truncate(a.len() - 4);
        }
        a.push(format!("--{option}={value}").into());
        ours(
            &format!("train --{option} {value}"),
            a,
            &[&format!("--{option} {value}: must")],
            Some(&out),
        );
    }
    // Ground truth of another scene: no image name in common (it said "need at least 3
    // point pairs ... got 0").
    let out = s.out();
    let mut a = super::train_args(&model, &out);
    a.extend(args!["--gt", pinhole]);
    ours(
        "train --gt of another scene",
        a,
        &[
            "--gt",
            "garden-mini/sparse",
            "only 0 of the 3 reference images share a name",
        ],
        Some(&out),
    );
    // clap's own refusals: status 2, the option named on the first line.
    let usage: Vec<(&str, Vec<OsString>, &str)> = vec![
        ("no subcommand", args![], "Usage: glomesh <COMMAND>"),
        (
            "unknown subcommand",
            args!["meshify"],
            "unrecognized subcommand 'meshify'",
        ),
        (
            "sfm without --output",
            args!["sfm", "--database", db],
            "--output",
        ),
        (
            "sfm --mapper bogus",
            args![
                "sfm",
                "--database",
                db,
                "--output",
                s.out(),
                "--mapper",
                "bogus"
            ],
            "bogus",
        ),
        ("colmap-info without a path", args!["colmap-info"], "<PATH>"),
        ("gpu-info --bogus", args!["gpu-info", "--bogus"], "--bogus"),
        (
            "train --steps -1",
            args![
                "train",
                "--model",
                model,
                "--images",
                lund().join("images"),
                "--output",
                s.out(),
                "--steps",
                "-1"
            ],
            "-1",
        ),
        (
            "train --downscale half",
            args![
                "train",
                "--model",
                model,
                "--images",
                lund().join("images"),
                "--output",
                s.out(),
                "--downscale",
                "half"
            ],
            "half",
        ),
        (
            "render --background 2,0,0",
            args![
                "render",
                "--model",
                pinhole,
                "--out",
                s.out(),
                "--background",
                "2,0,0"
            ],
            "2,0,0",
        ),
        (
            "render --background a,b,c",
            args![
                "render",
                "--model",
                pinhole,
                "--out",
                s.out(),
                "--background",
                "a,b,c"
            ],
            "a,b,c",
        ),
        (
            "render --background 1,1",
            args![
                "render",
                "--model",
                pinhole,
                "--out",
                s.out(),
                "--background",
                "1,1"
            ],
            "1,1",
        ),
        (
            "quality --needle-ratio abc",
            args!["quality", mesh, "--needle-ratio", "abc"],
            "abc",
        ),
        (
            "triangulate --max-reprojection-error x",
            args![
                "triangulate",
                "--database",
                db,
                "--model",
                model,
                "--output",
                s.out(),
                "--max-reprojection-error",
                "x"
            ],
            "'x'",
        ),
        (
            "compare-colmap without --images",
            args!["compare-colmap", "--database", db],
            "--images",
        ),
    ];
    for (name, a, expect) in usage {
        cases.push(Case::new(format!("usage {name}"), a, &[expect]).usage());
    }
    cases
}
