//! 3DGS PLY reader/writer: round trips, the INRIA byte layout, any property order, and errors.

use glomesh::splat::ply::{encode_ply, parse_ply, read_ply, write_ply, PlyError, PlyFormatError};
use glomesh::splat::sh::num_coeffs;
use glomesh::splat::Gaussians;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random scene whose values are exactly representable in f32 (so a round trip is lossless).
fn random_scene(n: usize, degree: usize, seed: u64) -> Gaussians {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = || f64::from(rng.gen_range(-3.0f32..3.0));
    let mut g = Gaussians::empty(degree);
    for _ in 0..n {
        let mut sh = [[0.0; 3]; 16];
        for coeff in sh.iter_mut().take(num_coeffs(degree)) {
            *coeff = [r(), r(), r()];
        }
        g.push(
            Vector3::new(r(), r(), r()),
            Vector3::new(r(), r(), r()),
            [r(), r(), r(), r()],
            r(),
            sh,
        );
    }
    g
}

fn bits(g: &Gaussians) -> Vec<u64> {
    let mut out = Vec::new();
    for i in 0..g.len() {
        out.extend(g.means[i].iter().map(|v| v.to_bits()));
        out.extend(g.log_scales[i].iter().map(|v| v.to_bits()));
        out.extend(g.quats[i].iter().map(|v| v.to_bits()));
        out.push(g.opacity_logits[i].to_bits());
        out.extend(g.sh[i].iter().flatten().map(|v| v.to_bits()));
    }
    out
}

#[test]
fn round_trip_is_bit_exact_for_every_degree() {
    let dir = tempfile::tempdir().unwrap();
    for degree in 0..=3 {
        let scene = random_scene(7, degree, degree as u64);
        let path = dir.path().join(format!("deg{degree}.ply"));
        write_ply(&path, &scene).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(back.sh_degree, degree);
        assert_eq!(back.len(), 7);
        assert_eq!(bits(&back), bits(&scene), "degree {degree}");
    }
    // Atomic write: only the final files remain, no temp files.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["deg0.ply", "deg1.ply", "deg2.ply", "deg3.ply"]);
}

#[test]
fn empty_scene_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.ply");
    write_ply(&path, &Gaussians::empty(3)).unwrap();
    let back = read_ply(&path).unwrap();
    assert_eq!(
        (back.len(), back.sh_degree),
        (0, 3),
        "the header alone carries the degree"
    );
}

/// The writer emits the INRIA header order and channel-major `f_rest`.
#[test]
fn writer_uses_inria_layout() {
    let mut g = Gaussians::empty(1);
    let mut sh = [[0.0; 3]; 16];
    for (k, coeff) in sh.iter_mut().enumerate().take(4) {
        // coefficient k of channel c = 10 c + k
        *coeff = [k as f64, 10.0 + k as f64, 20.0 + k as f64];
    }
    g.push(
        Vector3::new(1.0, 2.0, 3.0),
        Vector3::new(-1.0, -2.0, -3.0),
        [0.5, 0.1, 0.2, 0.3],
        0.25,
        sh,
    );
    let bytes = encode_ply(&g).unwrap();
    let header_end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = std::str::from_utf8(&bytes[..header_end]).unwrap();
    let props: Vec<&str> = header
        .lines()
        .filter_map(|l| l.strip_prefix("property float "))
        .collect();
    let mut expected = vec![
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ];
    let rest: Vec<String> = (0..9).map(|i| format!("f_rest_{i}")).collect();
    expected.extend(rest.iter().map(String::as_str));
    expected.extend([
        "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
    ]);
    assert_eq!(props, expected);
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\nelement vertex 1\n"));
    let values: Vec<f32> = bytes[header_end..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(
        values,
        [
            1.0, 2.0, 3.0, 0.0, 0.0, 0.0, // xyz, normals
            0.0, 10.0, 20.0, // f_dc
            1.0, 2.0, 3.0, 11.0, 12.0, 13.0, 21.0, 22.0, 23.0, // f_rest R, G, B
            0.25, -1.0, -2.0, -3.0, 0.5, 0.1, 0.2, 0.3
        ]
    );
}

/// Builds a PLY by hand from `(type, name, value)` columns and `n` identical-layout records.
fn hand_made(props: &[(&str, &str)], records: &[Vec<f64>]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment hand made\nelement vertex {}\n",
        records.len()
    )
    .into_bytes();
    for (ty, name) in props {
        out.extend(format!("property {ty} {name}\n").bytes());
    }
    out.extend(b"end_header\n");
    for record in records {
        for ((ty, _), v) in props.iter().zip(record) {
            match *ty {
                "float" => out.extend((*v as f32).to_le_bytes()),
                "uchar" => out.push(*v as u8),
                "double" => out.extend(v.to_le_bytes()),
                _ => unreachable!(),
            }
        }
    }
    out
}

/// Shuffled property order, no normals, degree 1, and unknown properties of other types.
#[test]
fn reader_accepts_shuffled_order_and_skips_unknown_properties() {
    let mut props: Vec<(&str, String)> = Vec::new();
    let mut values = Vec::new();
    // Channel-major f_rest: f_rest_{3c + j} = coefficient j+1 of channel c; value 100 + 3c + j.
    for i in (0..9).rev() {
        props.push(("float", format!("f_rest_{i}")));
        values.push(100.0 + i as f64);
    }
    let rest_of: [(&str, &str, f64); 14] = [
        ("float", "rot_3", 0.4),
        ("uchar", "red", 200.0),
        ("float", "scale_1", -1.5),
        ("float", "z", 3.0),
        ("float", "f_dc_2", 0.7),
        ("float", "opacity", -0.5),
        ("float", "rot_0", 1.0),
        ("float", "x", 1.0),
        ("double", "confidence", 0.123),
        ("float", "f_dc_0", 0.1),
        ("float", "scale_2", -2.5),
        ("float", "rot_2", 0.3),
        ("float", "scale_0", -0.5),
        ("float", "y", 2.0),
    ];
    for (ty, name, v) in rest_of {
        props.push((ty, name.to_string()));
        values.push(v);
    }
    props.push(("float", "f_dc_1".into()));
    values.push(0.4);
    props.push(("float", "rot_1".into()));
    values.push(0.2);
    let prop_refs: Vec<(&str, &str)> = props.iter().map(|(t, n)| (*t, n.as_str())).collect();
    let g = parse_ply(&hand_made(&prop_refs, &[values.clone(), values])).unwrap();
    assert_eq!((g.len(), g.sh_degree), (2, 1));
    for i in 0..2 {
        assert_eq!(g.means[i], Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(g.log_scales[i], Vector3::new(-0.5, -1.5, -2.5));
        assert_eq!(
            g.quats[i],
            [1.0, 0.2f32 as f64, 0.3f32 as f64, 0.4f32 as f64]
        );
        assert_eq!(g.opacity_logits[i], -0.5);
        assert_eq!(g.sh[i][0], [0.1f32 as f64, 0.4f32 as f64, 0.7f32 as f64]);
        for k in 1..4 {
            for c in 0..3 {
                assert_eq!(g.sh[i][k][c], 100.0 + (3 * c + k - 1) as f64, "k {k} c {c}");
            }
        }
        assert!(g.sh[i][4..].iter().flatten().all(|&v| v == 0.0));
    }
}

fn base_props() -> Vec<(&'static str, &'static str)> {
    [
        "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
        "rot_0", "rot_1", "rot_2", "rot_3",
    ]
    .iter()
    .map(|n| ("float", *n))
    .collect()
}

#[test]
fn truncated_file_is_reported() {
    let props = base_props();
    let mut bytes = hand_made(&props, &[vec![0.5; 14], vec![0.5; 14]]);
    bytes.truncate(bytes.len() - 3);
    match parse_ply(&bytes) {
        Err(PlyFormatError::Truncated {
            vertices: 2,
            stride: 56,
            needed: 112,
            found: 109,
        }) => {}
        other => panic!("unexpected {other:?}"),
    }
    // Truncated inside the header.
    assert!(matches!(
        parse_ply(b"ply\nformat binary_little_endian 1.0\nelem"),
        Err(PlyFormatError::Header(_))
    ));
}

#[test]
fn nan_names_the_gaussian_and_property() {
    let props = base_props();
    let mut bad = vec![0.5; 14];
    bad[8] = f64::NAN; // scale_1
    let bytes = hand_made(&props, &[vec![0.5; 14], vec![0.5; 14], bad]);
    match parse_ply(&bytes) {
        Err(PlyFormatError::NonFinite {
            gaussian: 2,
            property,
            value,
        }) => {
            assert_eq!(property, "scale_1");
            assert!(value.is_nan());
        }
        other => panic!("unexpected {other:?}"),
    }
    // The file-level error names the file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nan.ply");
    std::fs::write(&path, &bytes).unwrap();
    let msg = read_ply(&path).unwrap_err().to_string();
    assert!(
        msg.contains("nan.ply") && msg.contains("Gaussian 2") && msg.contains("scale_1"),
        "{msg}"
    );
    // The writer refuses non-finite values rather than writing an unreadable file.
    let mut scene = parse_ply(&hand_made(&props, &[vec![0.5; 14]])).unwrap();
    scene.opacity_logits[0] = f64::INFINITY;
    assert!(matches!(
        write_ply(&dir.path().join("inf.ply"), &scene),
        Err(PlyError::Format {
            source: PlyFormatError::NonFinite { gaussian: 0, .. },
            ..
        })
    ));
}

#[test]
fn wrong_property_counts_are_reported() {
    // 10 f_rest values: not a valid SH degree.
    let mut props = base_props();
    let names: Vec<String> = (0..10).map(|i| format!("f_rest_{i}")).collect();
    props.extend(names.iter().map(|n| ("float", n.as_str())));
    let bytes = hand_made(&props, &[vec![0.5; 24]]);
    assert_eq!(
        parse_ply(&bytes).unwrap_err(),
        PlyFormatError::ShRestCount { count: 10 }
    );

    // Only three rotation components.
    let props: Vec<_> = base_props()
        .into_iter()
        .filter(|(_, n)| *n != "rot_3")
        .collect();
    let err = parse_ply(&hand_made(&props, &[vec![0.5; 13]])).unwrap_err();
    assert!(
        matches!(err, PlyFormatError::PropertyFamily { ref family, .. } if family == "rot_"),
        "{err:?}"
    );

    // A gap in the suffixes (scale_0, scale_1, scale_3).
    let props: Vec<_> = base_props()
        .into_iter()
        .map(|(t, n)| (t, if n == "scale_2" { "scale_3" } else { n }))
        .collect();
    let err = parse_ply(&hand_made(&props, &[vec![0.5; 14]])).unwrap_err();
    assert!(
        matches!(err, PlyFormatError::PropertyFamily { ref family, .. } if family == "scale_"),
        "{err:?}"
    );

    // Missing opacity.
    let props: Vec<_> = base_props()
        .into_iter()
        .filter(|(_, n)| *n != "opacity")
        .collect();
    assert_eq!(
        parse_ply(&hand_made(&props, &[vec![0.5; 13]])).unwrap_err(),
        PlyFormatError::MissingProperty("opacity".into())
    );

    // A known property stored as double.
    let props: Vec<_> = base_props()
        .into_iter()
        .map(|(t, n)| (if n == "x" { "double" } else { t }, n))
        .collect();
    assert!(matches!(
        parse_ply(&hand_made(&props, &[vec![0.5; 14]])).unwrap_err(),
        PlyFormatError::PropertyType { .. }
    ));
}

#[test]
fn ascii_format_and_missing_file_are_errors() {
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n";
    assert!(matches!(parse_ply(ascii), Err(PlyFormatError::Header(_))));
    let err = read_ply(std::path::Path::new("/nonexistent/scene.ply")).unwrap_err();
    assert!(
        matches!(err, PlyError::Io { .. }) && err.to_string().contains("/nonexistent/scene.ply")
    );
    let err = write_ply(
        std::path::Path::new("/nonexistent/dir/out.ply"),
        &Gaussians::empty(0),
    )
    .unwrap_err();
    assert!(matches!(err, PlyError::Io { .. }));
}
