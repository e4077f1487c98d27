//! `glomesh quality`: the report on the fandisk fixture (against independent formulas), the CGAL
//! cross-check on fandisk and on hand-made meshes with known needle/cap/collinear faces (including
//! ties that only exact arithmetic decides), the HTML page, `.tet` files, and bad input.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn fandisk() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/meshes/fandisk.off")
}

fn glomesh(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .output()
        .expect("run glomesh")
}

fn quality(mesh: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["quality", mesh.to_str().unwrap()];
    args.extend_from_slice(extra);
    glomesh(&args)
}

fn json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Exactly one line on stderr, `error: ...` naming `file` and saying `what`, no panic.
fn assert_one_error_line(out: &Output, file: &str, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(lines[0].contains(file), "does not name {file}: {stderr}");
    assert!(lines[0].contains(what), "does not say {what:?}: {stderr}");
}

fn write_off(dir: &Path, name: &str, positions: &[[f64; 3]], faces: &[[u32; 3]]) -> PathBuf {
    let mut s = format!("OFF\n{} {} 0\n", positions.len(), faces.len());
    for p in positions {
        s += &format!("{:?} {:?} {:?}\n", p[0], p[1], p[2]);
    }
    for f in faces {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    let path = dir.join(name);
    std::fs::write(&path, s).unwrap();
    path
}

/// A soup of triangles, each with its own three vertices.
fn soup(dir: &Path, name: &str, triangles: &[[[f64; 3]; 3]]) -> PathBuf {
    let positions: Vec<[f64; 3]> = triangles.iter().flatten().copied().collect();
    let faces: Vec<[u32; 3]> = (0..triangles.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    write_off(dir, name, &positions, &faces)
}

/// Unit cube, 12 right isosceles triangles, outward.
fn cube(dir: &Path) -> PathBuf {
    let mut p = Vec::new();
    for i in 0..8 {
        p.push([(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64]);
    }
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let faces: Vec<[u32; 3]> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    write_off(dir, "cube.off", &p, &faces)
}

/// Every class agrees face by face; returns (ours, CGAL) counts per class.
fn assert_cgal_agrees(doc: &Value) -> Vec<(u64, u64)> {
    let classes = doc["cgal"]["classes"].as_array().expect("cgal classes");
    assert_eq!(classes.len(), 3);
    classes
        .iter()
        .map(|c| {
            assert_eq!(c["disagreements"], 0, "{c}");
            assert_eq!(c["first_faces"].as_array().map(Vec::len), Some(0));
            (c["ours"].as_u64().unwrap(), c["cgal"].as_u64().unwrap())
        })
        .collect()
}

#[test]
fn fandisk_report_matches_independent_formulas() {
    let out = quality(&fandisk(), &["--json"]);
    let doc = json(&out);
    let r = &doc["report"];
    assert_eq!(r["vertex_count"], 6475);
    assert_eq!(r["face_count"], 12946);
    assert_eq!(r["boundary_edges"], 0);
    assert_eq!(r["non_manifold_edges"], 0);
    assert_eq!(r["components"], 1);
    assert_eq!(r["degenerate"]["collinear"], 0);
    assert_eq!(r["degenerate"]["needle"], 0);
    assert_eq!(r["degenerate"]["cap"], 0);
    assert_eq!(r["degenerate"]["needle_ratio"], 10.0);
    assert_eq!(r["degenerate"]["cap_angle_deg"], 160.0);
    assert_eq!(doc["problems"].as_array().map(Vec::len), Some(0));
    assert!(doc["cgal"].is_null() && doc["tets"].is_null());

    // S3 and gradation recomputed here from the OFF text (Heron-free: |cross|/2).
    let text = std::fs::read_to_string(fandisk()).unwrap();
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    assert_eq!(lines.next(), Some("OFF"));
    let counts: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let p: Vec<[f64; 3]> = (0..counts[0])
        .map(|_| {
            let v: Vec<f64> = lines
                .next()
                .unwrap()
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let f: Vec<[usize; 3]> = (0..counts[1])
        .map(|_| {
            let v: Vec<usize> = lines
                .next()
                .unwrap()
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            assert_eq!(v[0], 3);
            [v[1], v[2], v[3]]
        })
        .collect();
    let area = |t: &[usize; 3]| {
        let (a, b, c) = (p[t[0]], p[t[1]], p[t[2]]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    };
    let d2 = |a: [f64; 3], b: [f64; 3]| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>();
    let s3_mean = f
        .iter()
        .map(|t| {
            let l2 = d2(p[t[0]], p[t[1]]) + d2(p[t[1]], p[t[2]]) + d2(p[t[2]], p[t[0]]);
            4.0 * 3f64.sqrt() * area(t) / l2
        })
        .sum::<f64>()
        / f.len() as f64;
    let got = r["s3"]["mean"].as_f64().unwrap();
    assert!((got - s3_mean).abs() < 1e-12, "S3 mean {got} vs {s3_mean}");
    let mut by_edge: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
    for (i, t) in f.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(i);
        }
    }
    let ratios: Vec<f64> = by_edge
        .values()
        .map(|fs| {
            let (a, b) = (area(&f[fs[0]]).sqrt(), area(&f[fs[1]]).sqrt());
            a.max(b) / a.min(b)
        })
        .collect();
    assert_eq!(r["gradation"]["pairs"], ratios.len());
    let max = ratios.iter().cloned().fold(0.0, f64::max);
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!((r["gradation"]["max"].as_f64().unwrap() - max).abs() < 1e-12);
    assert!((r["gradation"]["mean"].as_f64().unwrap() - mean).abs() < 1e-12);

    // The text table names the thresholds and the counts.
    let out = quality(&fandisk(), &[]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "12946",
        "6475",
        "longest/shortest edge >= 10",
        "largest angle >= 160 deg",
        "gradation mean / p99 / max",
        "S3 histogram",
        "problems  none",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
    }
}

#[test]
fn fandisk_cgal_cross_check_has_no_disagreement() {
    let doc = json(&quality(&fandisk(), &["--cgal", "--json"]));
    assert_eq!(doc["cgal"]["faces"], 12946);
    assert!(doc["cgal"]["cgal_version"]
        .as_str()
        .unwrap()
        .starts_with('5'));
    let counts = assert_cgal_agrees(&doc);
    assert_eq!(counts, vec![(0, 0), (0, 0), (0, 0)]);
    // Stricter thresholds make both sides find faces, still face by face equal.
    let doc = json(&quality(
        &fandisk(),
        &[
            "--cgal",
            "--json",
            "--needle-ratio",
            "2",
            "--cap-angle",
            "100",
        ],
    ));
    let counts = assert_cgal_agrees(&doc);
    assert!(counts[1].0 > 10 && counts[2].0 > 10, "{counts:?}");
}

#[test]
fn hand_made_classes_agree_with_cgal() {
    let dir = tempfile::tempdir().unwrap();
    let z = 0.0;
    let tris = [
        // 0: equilateral: nothing.
        [[0.0, 0.0, z], [1.0, 0.0, z], [0.5, 0.75f64.sqrt(), z]],
        // 1: needle only (edges 1, 12, √145; angles 90°, 85°, 5°).
        [[0.0, 0.0, z], [1.0, 0.0, z], [0.0, 12.0, z]],
        // 2: cap only (apex 168.6°, edges 1, 0.5025, 0.5025).
        [[0.0, 0.0, z], [1.0, 0.0, z], [0.5, 0.05, z]],
        // 3: needle and cap (edges 10, 0.5001, 9.500005; angle 178.8°).
        [[0.0, 0.0, z], [10.0, 0.0, z], [0.5, 0.01, z]],
        // 4: exactly collinear with a 180° corner: collinear and (CGAL) cap.
        [[0.0, 0.0, z], [1.0, 0.0, z], [3.0, 0.0, z]],
        // 5: a repeated vertex: collinear and needle (zero-length edge), never cap.
        [[0.0, 0.0, z], [0.0, 0.0, z], [1.0, 0.0, z]],
    ];
    let path = soup(dir.path(), "classes.off", &tris);
    let doc = json(&quality(&path, &["--cgal", "--json"]));
    // Independent flags: collinear {4, 5}, needle {1, 3, 5}, cap {2, 3, 4}.
    assert_eq!(assert_cgal_agrees(&doc), vec![(2, 2), (3, 3), (3, 3)]);
    // The report's exclusive classes: collinear {4, 5}, needle {1, 3}, cap {2}.
    let d = &doc["report"]["degenerate"];
    assert_eq!(
        (
            d["collinear"].as_u64(),
            d["needle"].as_u64(),
            d["cap"].as_u64()
        ),
        (Some(2), Some(2), Some(1))
    );
    assert!((d["fraction"].as_f64().unwrap() - 5.0 / 6.0).abs() < 1e-12);
    assert_eq!(doc["report"]["components"], 6);
    assert_eq!(
        doc["report"]["boundary_edges"], 18,
        "a soup: every edge is a boundary"
    );
}

#[test]
fn ties_decided_exactly_agree_with_cgal() {
    let dir = tempfile::tempdir().unwrap();
    let cube = cube(dir.path());
    // Right angles against a 90° cap angle: u·v = 0 exactly, a cap by "angle ≥ 90°" (CGAL: the
    // cosine 0 is <= the threshold 0). Legs 1 against hypotenuse √2 with the ratio √2 rounded up
    // by squaring (fl(√2)² = 2 + 4.4e-16 > 2): no needles; one ulp below √2: all needles.
    let sqrt2 = 2f64.sqrt();
    let below = f64::from_bits(sqrt2.to_bits() - 1);
    assert!(sqrt2 * sqrt2 > 2.0 && below * below < 2.0);
    for (ratio, needles) in [(sqrt2, 0), (below, 12)] {
        let r = format!("{ratio:?}");
        let doc = json(&quality(
            &cube,
            &[
                "--cgal",
                "--json",
                "--cap-angle",
                "90",
                "--needle-ratio",
                &r,
            ],
        ));
        assert_eq!(
            assert_cgal_agrees(&doc),
            vec![(0, 0), (needles, needles), (12, 12)],
            "ratio {r}"
        );
        assert!(
            doc["cgal"]["exact_fallbacks"].as_u64().unwrap() > 0,
            "these ties are beyond the f64 filter"
        );
        assert_eq!(doc["cgal"]["cap_cos"], 0.0);
    }
    // The closed cube itself: no problems but caps at 90°; closed and manifold.
    let doc = json(&quality(&cube, &["--json"]));
    assert_eq!(doc["report"]["boundary_edges"], 0);
    assert_eq!(doc["report"]["components"], 1);
}

fn decode_base64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("bad base64 byte {c}"),
    } as u32;
    let mut out = Vec::new();
    for chunk in s.as_bytes().chunks(4) {
        let pad = chunk.iter().filter(|&&c| c == b'=').count();
        let n = chunk
            .iter()
            .map(|&c| if c == b'=' { 0 } else { val(c) })
            .fold(0u32, |acc, v| (acc << 6) | v);
        out.extend_from_slice(&n.to_be_bytes()[1..4 - pad]);
    }
    out
}

/// The PNG embedded in a page, decoded: (width, height, number of strongly red pixels).
fn embedded_png(page: &str) -> (u32, u32, usize) {
    let start = page.find("data:image/png;base64,").expect("embedded PNG") + 22;
    let end = start + page[start..].find('"').unwrap();
    let img = image::load_from_memory(&decode_base64(&page[start..end]))
        .expect("PNG decodes")
        .to_rgb8();
    let red = img
        .pixels()
        .filter(|p| p[0] > 180 && p[1] < 80 && p[2] < 80)
        .count();
    (img.width(), img.height(), red)
}

#[test]
fn html_page_embeds_png_and_svg_charts() {
    let dir = tempfile::tempdir().unwrap();
    let page_path = dir.path().join("fandisk.html");
    let out = quality(
        &fandisk(),
        &["--cgal", "--html", page_path.to_str().unwrap()],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let page = std::fs::read_to_string(&page_path).unwrap();
    assert!(page.starts_with("<!DOCTYPE html>") && page.trim_end().ends_with("</html>"));
    assert_eq!(page.matches("<svg").count(), 2, "S3 and gradation charts");
    assert!(page.contains("S3 mean ratio") && page.contains("Gradation"));
    assert!(page.contains("CGAL") && page.contains("12946"));
    let (w, h, red) = embedded_png(&page);
    assert_eq!((w, h), (800, 600));
    assert_eq!(red, 0, "fandisk has no degenerate face");
    // No temporary file is left behind by the atomic write.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1);

    // A mesh with cap faces: the picture shows red.
    let tris = [
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.8, 0.3]],
        [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.5, 0.05, 1.0]],
    ];
    let caps = soup(dir.path(), "caps.off", &tris);
    let page_path = dir.path().join("caps.html");
    let out = quality(&caps, &["--html", page_path.to_str().unwrap()]);
    assert!(out.status.success());
    let (_, _, red) = embedded_png(&std::fs::read_to_string(&page_path).unwrap());
    assert!(red > 50, "only {red} red pixels");
}

#[test]
fn tet_file_quality() {
    let dir = tempfile::tempdir().unwrap();
    let tets = dir.path().join("two.tet");
    // A regular tet (mean ratio 1) and two others; records in any order.
    std::fs::write(
        &tets,
        "# regular and flat\nv 1 1 1\nv 1 -1 -1\nv -1 1 -1\nv -1 -1 1\nv 0 0 1\nt 0 1 2 3\nt 0 1 2 4\n\
         v 2 2 2\nv 1 1 1.5\nt 0 1 5 6\n",
    )
    .unwrap();
    let doc = json(&quality(
        &fandisk(),
        &["--json", "--tets", tets.to_str().unwrap()],
    ));
    let q = &doc["tets"]["quality"];
    assert_eq!(q["tet_count"], 3);
    assert_eq!(q["tets_skipped"], 0);
    assert_eq!(doc["tets"]["vertex_count"], 7);
    assert_eq!(
        q["histogram"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .sum::<u64>(),
        3
    );
    assert_eq!(q["histogram"][9], 1, "the regular tet in the top bin");

    let regular = dir.path().join("regular.tet");
    std::fs::write(
        &regular,
        "v 1 1 1\nv 1 -1 -1\nv -1 1 -1\nv -1 -1 1\nt 0 1 2 3\n",
    )
    .unwrap();
    let doc = json(&quality(
        &fandisk(),
        &["--json", "--tets", regular.to_str().unwrap()],
    ));
    assert!((doc["tets"]["quality"]["mean"].as_f64().unwrap() - 1.0).abs() < 1e-12);

    let flat = dir.path().join("flat.tet");
    std::fs::write(&flat, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nt 0 1 2 3\n").unwrap();
    let doc = json(&quality(
        &fandisk(),
        &["--json", "--tets", flat.to_str().unwrap()],
    ));
    assert_eq!(doc["tets"]["quality"]["mean"], 0.0);
    assert_eq!(doc["tets"]["quality"]["histogram"][0], 1);

    let bad = dir.path().join("bad.tet");
    std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nv 0 1 0\nt 0 1 2 3\n").unwrap();
    assert_one_error_line(
        &quality(&fandisk(), &["--tets", bad.to_str().unwrap()]),
        "bad.tet",
        "line 4",
    );
    std::fs::write(&bad, "v 0 0 nan\n").unwrap();
    assert_one_error_line(
        &quality(&fandisk(), &["--tets", bad.to_str().unwrap()]),
        "bad.tet",
        "not finite",
    );
}

#[test]
fn bad_input_gives_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.off");
    assert_one_error_line(&quality(&missing, &[]), "missing.off", "No such file");

    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let nan = write_off(
        dir.path(),
        "nan.off",
        &[p[0], p[1], [f64::NAN, 1.0, 0.0]],
        &[[0, 1, 2]],
    );
    assert_one_error_line(&quality(&nan, &["--cgal"]), "nan.off", "non-finite");

    let oob = write_off(dir.path(), "oob.off", &p, &[[0, 1, 7]]);
    assert_one_error_line(&quality(&oob, &["--cgal"]), "oob.off", "7");

    let empty = write_off(dir.path(), "empty.off", &[], &[]);
    assert_one_error_line(&quality(&empty, &[]), "empty.off", "empty mesh");

    let txt = dir.path().join("mesh.txt");
    std::fs::write(&txt, "hello").unwrap();
    assert_one_error_line(&quality(&txt, &[]), "mesh.txt", "unsupported");

    assert_one_error_line(
        &quality(&fandisk(), &["--cap-angle", "45"]),
        "--cap-angle 45",
        "[90, 180]",
    );
    assert_one_error_line(
        &quality(&fandisk(), &["--needle-ratio", "0.5"]),
        "--needle-ratio 0.5",
        ">= 1",
    );
}

#[test]
fn non_manifold_mesh_is_reported_not_rejected() {
    let dir = tempfile::tempdir().unwrap();
    // Three triangles on the edge (0, 1).
    let p = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 1.0, 0.0],
        [0.5, -1.0, 0.0],
        [0.5, 0.0, 1.0],
    ];
    let path = write_off(
        dir.path(),
        "fin.off",
        &p,
        &[[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    );
    let out = quality(&path, &["--cgal"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("non-manifold: 1 edges"), "{text}");
    let doc = json(&quality(&path, &["--json", "--cgal"]));
    assert_eq!(doc["report"]["non_manifold_edges"], 1);
    assert_eq!(doc["report"]["boundary_edges"], 6);
    assert_cgal_agrees(&doc);
}
