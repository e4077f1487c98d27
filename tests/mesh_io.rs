//! Readers and writers: PLY/OFF written by hand here, the fandisk fixture, OBJ and glb round
//! trips, and clear errors on bad input.

use std::path::{Path, PathBuf};

use glomesh::mesh::{read_mesh, write_glb, write_obj, MeshError, TriMesh};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write test file");
    p
}

/// A unit square as one quad plus a triangle on top: 5 vertices, 3 triangles after fan split.
const SQUARE: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.5, 2.0, 0.25],
];

fn expect_square(m: &TriMesh) {
    assert_eq!(m.positions, SQUARE.to_vec());
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [3, 2, 4]]);
}

#[test]
fn reads_off_with_comments_and_polygons() {
    let d = tmp();
    let text = "OFF\n# a comment\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0 # trailing\n0.5 2 0.25\n4 0 1 2 3\n3 3 2 4 255 0 0\n";
    let m = read_mesh(write(d.path(), "sq.off", text.as_bytes())).expect("OFF reads");
    expect_square(&m);
}

#[test]
fn reads_ply_ascii_and_binary() {
    let d = tmp();
    let ascii = "ply\nformat ascii 1.0\ncomment hi\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 255 255 255\n0.5 2 0.25 0 0 0\n4 0 1 2 3\n3 3 2 4\n";
    let m = read_mesh(write(d.path(), "a.ply", ascii.as_bytes())).expect("ascii PLY reads");
    expect_square(&m);
    let colors = m.colors.expect("colours read");
    assert_eq!(colors[0], [1.0, 0.0, 0.0]);
    assert_eq!(colors[3], [1.0, 1.0, 1.0]);

    // Binary little endian, double vertices with an extra property, int-count uint face lists,
    // and an extra element after the faces.
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nproperty float quality\nelement face 2\nproperty list int uint vertex_indices\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n".to_vec();
    for p in SQUARE {
        for c in p {
            b.extend(c.to_le_bytes());
        }
        b.extend(0.5f32.to_le_bytes());
    }
    for f in [vec![0u32, 1, 2, 3], vec![3, 2, 4]] {
        b.extend((f.len() as i32).to_le_bytes());
        for i in f {
            b.extend(i.to_le_bytes());
        }
    }
    b.extend(0i32.to_le_bytes());
    b.extend(1i32.to_le_bytes());
    let m = read_mesh(write(d.path(), "b.ply", &b)).expect("binary PLY reads");
    expect_square(&m);
    assert!(m.colors.is_none() && m.normals.is_none());

    // Truncated: the last face and the edge are cut off.
    let cut = &b[..b.len() - 20];
    let e = read_mesh(write(d.path(), "cut.ply", cut)).expect_err("truncated PLY fails");
    assert!(matches!(e, MeshError::Parse { .. }), "{e}");
    assert!(
        e.to_string().contains("cut.ply") && e.to_string().contains("truncated"),
        "{e}"
    );

    // Binary float vertices with uchar face lists.
    let mut f = b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_index\nend_header\r\n".to_vec();
    for p in SQUARE {
        for c in p {
            f.extend((c as f32).to_le_bytes());
        }
    }
    for face in [vec![0i32, 1, 2, 3], vec![3, 2, 4]] {
        f.push(face.len() as u8);
        for i in face {
            f.extend(i.to_le_bytes());
        }
    }
    expect_square(&read_mesh(write(d.path(), "f.ply", &f)).expect("float PLY reads"));
}

#[test]
fn reads_ply_triangle_strips() {
    // One strip 0 1 2 3 over the unit square, a restart, then the top triangle 3 2 4.
    let d = tmp();
    let text = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n0.5 2 0.25\n8 0 1 2 3 -1 2 3 4\n";
    let m = read_mesh(write(d.path(), "s.ply", text.as_bytes())).expect("strips read");
    // Strip triangles alternate: (0,1,2), (2,1,3); then (2,3,4): all counter-clockwise in z.
    assert_eq!(m.faces, vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]);
    for f in 0..m.faces.len() {
        assert!(
            m.face_normal_raw(f)[2] > 0.0,
            "face {f} keeps the strip orientation"
        );
    }
}

#[test]
fn reads_fandisk_fixture() {
    let m = read_mesh(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/meshes/fandisk.off"
    ))
    .expect("fandisk");
    assert_eq!((m.positions.len(), m.faces.len()), (6475, 12946));
    assert_eq!(m.positions[0], [0.1696, 0.04095, -0.0471]);
}

fn colored_mesh() -> TriMesh {
    let m = read_mesh(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/meshes/fandisk.off"
    ))
    .expect("fandisk");
    let colors = m
        .positions
        .iter()
        .map(|p| [p[0].abs().min(1.0), 0.25, (p[2] * 3.0).abs().min(1.0)])
        .collect();
    TriMesh {
        normals: Some(m.vertex_normals()),
        colors: Some(colors),
        ..m
    }
}

#[test]
fn obj_round_trip_is_exact() {
    let d = tmp();
    let m = colored_mesh();
    let path = d.path().join("out.obj");
    write_obj(&path, &m).expect("write OBJ");
    let back = read_mesh(&path).expect("read OBJ back");
    assert_eq!(back.positions, m.positions);
    assert_eq!(back.faces, m.faces);
    assert_eq!(back.colors, m.colors);
    assert_eq!(back.normals, m.normals);
    // Atomic write leaves only the target.
    let names: Vec<_> = std::fs::read_dir(d.path())
        .expect("ls")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("out.obj")]);
}

#[test]
fn glb_round_trip() {
    let d = tmp();
    let m = colored_mesh();
    let path = d.path().join("out.glb");
    write_glb(&path, &m).expect("write glb");
    let back = read_mesh(&path).expect("read glb back");
    assert_eq!(back.faces, m.faces);
    let f32_positions: Vec<[f64; 3]> = m
        .positions
        .iter()
        .map(|p| p.map(|c| c as f32 as f64))
        .collect();
    assert_eq!(back.positions, f32_positions);
    let colors = back.colors.expect("COLOR_0 read back");
    for (a, b) in colors.iter().zip(m.colors.as_ref().expect("colors")) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-6);
        }
    }
    let normals = back.normals.expect("NORMAL read back");
    for (a, b) in normals.iter().zip(m.normals.as_ref().expect("normals")) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-6);
        }
    }
    // POSITION min/max as the spec requires.
    let (doc, _, _) = gltf::import(&path).expect("gltf import");
    let prim = doc
        .meshes()
        .next()
        .and_then(|m| m.primitives().next())
        .expect("a primitive");
    let bb = prim.bounding_box();
    for c in 0..3 {
        let lo = f32_positions
            .iter()
            .map(|p| p[c])
            .fold(f64::INFINITY, f64::min);
        let hi = f32_positions
            .iter()
            .map(|p| p[c])
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((bb.min[c] as f64, bb.max[c] as f64), (lo, hi));
    }
}

#[test]
fn glb_without_colors_and_obj_without_normals_given() {
    let d = tmp();
    let m = TriMesh::new(SQUARE.to_vec(), vec![[0, 1, 2], [0, 2, 3], [3, 2, 4]]);
    write_glb(d.path().join("plain.glb"), &m).expect("write glb");
    let back = read_mesh(d.path().join("plain.glb")).expect("read glb");
    assert!(back.colors.is_none());
    assert_eq!(
        back.normals.expect("normals computed on export")[0],
        [0.0, 0.0, 1.0]
    );
    write_obj(d.path().join("plain.obj"), &m).expect("write obj");
    let back = read_mesh(d.path().join("plain.obj")).expect("read obj");
    expect_square(&back);
    assert!(back.colors.is_none());
}

#[test]
fn bad_input_gives_clear_errors() {
    let d = tmp();
    let missing = d.path().join("nope.off");
    let e = read_mesh(&missing).expect_err("missing file");
    assert!(
        matches!(e, MeshError::Io { .. }) && e.to_string().contains("nope.off"),
        "{e}"
    );
    let e = read_mesh(d.path().join("nope.obj")).expect_err("missing obj");
    assert!(matches!(e, MeshError::Io { .. }), "{e}");

    let e =
        read_mesh(write(d.path(), "t.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n")).expect_err("truncated");
    assert!(
        matches!(e, MeshError::Parse { .. }) && e.to_string().contains("truncated"),
        "{e}"
    );

    let e = read_mesh(write(
        d.path(),
        "n.off",
        b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n",
    ))
    .expect_err("NaN");
    assert!(
        matches!(e, MeshError::Invalid { .. }) && e.to_string().contains("vertex 1"),
        "{e}"
    );

    let e = read_mesh(write(
        d.path(),
        "r.off",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
    ))
    .expect_err("range");
    assert!(
        matches!(e, MeshError::Invalid { .. }) && e.to_string().contains("out of range"),
        "{e}"
    );

    let e = read_mesh(write(d.path(), "e.off", b"OFF\n0 0 0\n")).expect_err("empty");
    assert!(
        matches!(e, MeshError::Invalid { .. }) && e.to_string().contains("empty"),
        "{e}"
    );

    let e = read_mesh(write(
        d.path(),
        "r.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    ))
    .expect_err("obj range");
    assert!(e.to_string().contains("r.obj"), "{e}");

    let e = read_mesh(write(
        d.path(),
        "x.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
    ))
    .expect_err("no y, z");
    assert!(matches!(e, MeshError::Parse { .. }), "{e}");

    let e = read_mesh(write(d.path(), "g.glb", b"glTF garbage")).expect_err("bad glb");
    assert!(e.to_string().contains("g.glb"), "{e}");

    let e = read_mesh(write(d.path(), "m.stl", b"solid")).expect_err("unsupported");
    assert!(matches!(e, MeshError::UnsupportedFormat { .. }), "{e}");

    // Writers refuse invalid meshes instead of writing garbage.
    let bad = TriMesh::new(vec![[0.0; 3]], vec![[0, 0, 5]]);
    assert!(write_obj(d.path().join("bad.obj"), &bad).is_err());
    assert!(!d.path().join("bad.obj").exists());
}
