//! 3DGS splat PLYs through `render`: headers cut, garbled or of another layout, bodies of the
//! wrong length, values no Gaussian has.

use std::path::PathBuf;

use super::harness::{lund, noise, root, Case, Scratch};
use crate::args;
use glomesh::io::colmap_model::read_model;
use glomesh::splat::ply::{encode_ply, property_names};

/// 3DGS PLY bytes of lund-mini's initial Gaussians (one per point), the property names and
/// where the body starts.
fn splat_bytes() -> (Vec<u8>, Vec<String>, usize) {
    let model = read_model(lund().join("sparse/0")).unwrap();
    let g = glomesh::train::run::initial_gaussians(&model, &Default::default()).unwrap();
    let bytes = encode_ply(&g).unwrap();
    let marker = b"end_header\n";
    let body = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap()
        + marker.len();
    (bytes, property_names(g.sh_degree), body)
}

/// The header as text and the body.
fn split(bytes: &[u8], body: usize) -> (String, Vec<u8>) {
    (
        String::from_utf8(bytes[..body].to_vec()).unwrap(),
        bytes[body..].to_vec(),
    )
}

pub fn cases(s: &Scratch) -> Vec<Case> {
    let (bytes, names, body) = splat_bytes();
    let (header, data) = split(&bytes, body);
    let n = read_model(lund().join("sparse/0")).unwrap().points.len();
    let stride = names.len() * 4;
    let with_header = |edit: &dyn Fn(&str) -> String| {
        let mut out = edit(&header).into_bytes();
        out.extend_from_slice(&data);
        out
    };
    let set = |vertex: usize, name: &str, value: f32| {
        let k = names.iter().position(|m| m == name).unwrap();
        let mut out = bytes.clone();
        let at = body + vertex * stride + k * 4;
        out[at..at + 4].copy_from_slice(&value.to_le_bytes());
        out
    };
    let random: Vec<u8> = noise(8192, 3);
    let mut random_header = b"ply\n".to_vec();
    random_header.extend_from_slice(&random);
    random_header.extend_from_slice(b"\nend_header\n");
    let vertex_line = format!("element vertex {n}\n");
    let table: Vec<(&str, Vec<u8>, Vec<String>)> = vec![
        ("empty", Vec::new(), vec!["no `end_header` line".into()]),
        ("random bytes", random.clone(), vec!["end_header".into()]),
        ("random header", random_header, vec!["header".into()]),
        (
            "header cut",
            bytes[..body / 2].to_vec(),
            vec!["no `end_header` line".into()],
        ),
        (
            "first line not ply",
            with_header(&|h| h.replacen("ply", "plx", 1)),
            vec!["first line is not `ply`".into()],
        ),
        (
            "ascii format",
            with_header(&|h| h.replace("binary_little_endian", "ascii")),
            vec!["format `ascii`".into()],
        ),
        (
            "big endian",
            with_header(&|h| h.replace("binary_little_endian", "binary_big_endian")),
            vec!["binary_big_endian".into()],
        ),
        (
            "no format line",
            with_header(&|h| h.replace("format binary_little_endian 1.0\n", "")),
            vec!["no `format` line".into()],
        ),
        (
            "x renamed",
            with_header(&|h| h.replace("property float x\n", "property float q\n")),
            vec!["x".into()],
        ),
        (
            "x as double",
            with_header(&|h| h.replace("property float x\n", "property double x\n")),
            vec!["x".into(), "double".into()],
        ),
        (
            "vertex count not a number",
            with_header(&|h| h.replace(&vertex_line, "element vertex many\n")),
            vec!["bad vertex count `many`".into()],
        ),
        (
            "vertex count negative",
            with_header(&|h| h.replace(&vertex_line, "element vertex -5\n")),
            vec!["bad vertex count `-5`".into()],
        ),
        (
            "vertex count one short",
            with_header(&|h| h.replace(&vertex_line, &format!("element vertex {}\n", n - 1))),
            vec![format!(
                "248 bytes after the {} vertices the header declares",
                n - 1
            )],
        ),
        (
            "vertex count one over",
            with_header(&|h| h.replace(&vertex_line, &format!("element vertex {}\n", n + 1))),
            vec!["truncated".into()],
        ),
        (
            "body cut",
            bytes[..bytes.len() - 7].to_vec(),
            vec!["truncated".into()],
        ),
        (
            "a list property",
            with_header(&|h| {
                h.replace(
                    "end_header",
                    "property list uchar int vertex_indices\nend_header",
                )
            }),
            vec!["list properties".into()],
        ),
        (
            "a face element",
            with_header(&|h| h.replace("end_header", "element face 0\nend_header")),
            vec!["second element `face`".into()],
        ),
        (
            "unknown property type",
            with_header(&|h| h.replace("property float opacity", "property half opacity")),
            vec!["unknown property type `half`".into()],
        ),
        (
            "duplicate property",
            with_header(&|h| h.replace("property float y\n", "property float x\n")),
            vec!["duplicate property `x`".into()],
        ),
        (
            "SH rest incomplete",
            with_header(&|h| h.replace("property float f_rest_44\n", "")),
            vec!["f_rest_".into()],
        ),
        (
            "NaN opacity",
            set(3, "opacity", f32::NAN),
            vec!["vertex 3".into(), "`opacity` is NaN".into()],
        ),
        (
            "infinite colour",
            set(4, "f_dc_0", f32::INFINITY),
            vec!["vertex 4".into(), "`f_dc_0` is inf".into()],
        ),
        (
            "log scale 1e30",
            set(6, "scale_0", 1e30),
            vec![
                "vertex 6".into(),
                "`scale_0`".into(),
                "a log scale above 20".into(),
            ],
        ),
    ];
    let pinhole = root().join("fixtures/garden-mini/sparse");
    let mut cases = Vec::new();
    for (k, (name, bytes, expect)) in table.into_iter().enumerate() {
        let file = format!("splats-{k}.ply");
        let ply: PathBuf = s.file(&file, bytes);
        let out = s.out();
        let mut expect: Vec<&str> = expect.iter().map(String::as_str).collect();
        expect.insert(0, &file);
        // Every other case through the CPU renderer: both paths read the PLY before rendering.
        let mut a = args!["render", "--model", pinhole, "--splats", ply, "--out", out];
        if k % 2 == 1 {
            a.push("--cpu".into());
        }
        cases.push(
            Case::new(format!("splats {name}"), a, &expect)
                .keep(&out)
                .vm_limit(4 << 20),
        );
    }
    let out = s.out();
    cases.push(
        Case::new(
            "splats file missing",
            args![
                "render",
                "--model",
                pinhole,
                "--splats",
                s.path("none.ply"),
                "--out",
                out
            ],
            &["none.ply", "No such file or directory"],
        )
        .keep(&out),
    );
    cases
}
