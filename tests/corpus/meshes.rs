//! Triangle meshes through `quality --html` (OBJ, PLY, OFF, glTF, glb) and tet files through
//! `--tets`: faces too short or out of range, numbers that are not, cut bodies, broken glTF
//! buffers. The earlier HTML report must keep its bytes.

use std::path::{Path, PathBuf};

use super::harness::{noise, root, Case, Scratch};
use crate::args;

fn fandisk() -> String {
    std::fs::read_to_string(root().join("fixtures/meshes/fandisk.off")).unwrap()
}

/// A tetrahedron's four faces as a glTF with its buffer in `name.bin` (`bin_len` bytes of it
/// kept, indices as given).
fn gltf(s: &Scratch, name: &str, indices: [u16; 12], bin_len: Option<usize>, uri: &str) -> PathBuf {
    let positions: [f32; 12] = [0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1.];
    let mut bin: Vec<u8> = positions.iter().flat_map(|v| v.to_le_bytes()).collect();
    bin.extend(indices.iter().flat_map(|v| v.to_le_bytes()));
    let full = bin.len();
    bin.truncate(bin_len.unwrap_or(full));
    s.file(&format!("{name}.bin"), &bin);
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
        "buffers":[{{"uri":"{uri}","byteLength":{full}}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":48}},
                       {{"buffer":0,"byteOffset":48,"byteLength":24}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3",
                       "min":[0,0,0],"max":[1,1,1]}},
                     {{"bufferView":1,"componentType":5123,"count":12,"type":"SCALAR"}}]}}"#
    );
    s.file(&format!("{name}.gltf"), json)
}

const TET: [u16; 12] = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];

pub fn cases(s: &Scratch) -> Vec<Case> {
    let off = fandisk();
    let obj_tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
    let ply_ascii = |vertices: &str, faces: &str, nf: usize| {
        format!(
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\nelement face {nf}\nproperty list uchar int vertex_indices\n\
             end_header\n{vertices}{faces}"
        )
    };
    let ply_vertices = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";
    let ply_faces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    let mut binary = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n\
        property float y\nproperty float z\nelement face 4\nproperty list uchar int \
        vertex_indices\nend_header\n"
        .to_vec();
    for v in [0f32, 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1.] {
        binary.extend(v.to_le_bytes());
    }
    for f in [[0i32, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] {
        binary.push(3);
        binary.extend(f.iter().flat_map(|i| i.to_le_bytes()));
    }
    let glb = {
        let mesh = glomesh::mesh::read_mesh(root().join("fixtures/meshes/fandisk.off")).unwrap();
        let path = s.path("fandisk.glb");
        glomesh::mesh::write_glb(&path, &mesh).unwrap();
        std::fs::read(path).unwrap()
    };
    let off_lines: Vec<&str> = off.lines().collect();
    let first_face = off_lines.iter().position(|l| l.starts_with("3 ")).unwrap();
    let off_with_line = |k: usize, line: &str| {
        let header = off_lines
            .iter()
            .position(|l| l.starts_with("6475 "))
            .unwrap();
        let mut lines = off_lines.clone();
        lines[header + k] = line;
        lines.join("\n").into_bytes()
    };
    let off_with_face = |face: &str| {
        let mut lines = off_lines.clone();
        lines[first_face] = face;
        lines.join("\n")
    };
    let table: Vec<(&str, &str, Vec<u8>, Vec<&str>)> = vec![
        (
            "obj",
            "2-vertex face",
            format!("{obj_tet}f 1 2\n").into(),
            vec!["OBJ line 5: a face needs at least 3 vertices, got 2"],
        ),
        (
            "obj",
            "index out of range",
            format!("{obj_tet}f 1 2 99\n").into(),
            vec!["OBJ line 5: vertex index 99 out of range"],
        ),
        (
            "obj",
            "index 0",
            format!("{obj_tet}f 0 1 2\n").into(),
            vec!["OBJ line 5: vertex index 0 out of range"],
        ),
        (
            "obj",
            "negative index beyond",
            format!("{obj_tet}f -1 -2 -9\n").into(),
            vec!["OBJ line 5: vertex index -9 out of range"],
        ),
        (
            "obj",
            "coordinate not a number",
            "v a b c\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".into(),
            vec!["OBJ line 1: coordinate \"a\" is not a number"],
        ),
        (
            "obj",
            "NaN vertex",
            format!("v nan 0 0\n{obj_tet}f 1 2 3\n").into(),
            vec!["vertex 0 has a non-finite coordinate"],
        ),
        (
            "obj",
            "vertices without faces",
            obj_tet.into(),
            vec!["4 vertices, 0 faces"],
        ),
        ("obj", "empty", Vec::new(), vec!["0 vertices, 0 faces"]),
        (
            "obj",
            "binary garbage",
            noise(2000, 1),
            vec!["OBJ: not text"],
        ),
        (
            "ply",
            "ascii face index out of range",
            ply_ascii(ply_vertices, "3 0 1 9\n", 1).into(),
            vec!["9", "out of range"],
        ),
        (
            "ply",
            "ascii with fewer vertex lines",
            ply_ascii("0 0 0\n1 0 0\n", "", 1).into(),
            vec!["truncated"],
        ),
        (
            "ply",
            "ascii 2-vertex face",
            ply_ascii(ply_vertices, "2 0 1\n", 1).into(),
            vec!["face", "2"],
        ),
        (
            "ply",
            "ascii coordinate not a number",
            ply_ascii("0 0 0\n1 x 0\n0 1 0\n0 0 1\n", ply_faces, 4).into(),
            vec!["PLY"],
        ),
        (
            "ply",
            "ascii NaN coordinate",
            ply_ascii("0 0 0\nnan 0 0\n0 1 0\n0 0 1\n", ply_faces, 4).into(),
            vec!["vertex 1 has a non-finite coordinate"],
        ),
        (
            "ply",
            "unknown format",
            ply_ascii(ply_vertices, ply_faces, 4)
                .replace("ascii", "utf8")
                .into(),
            vec!["PLY header line 2"],
        ),
        (
            "ply",
            "no end_header",
            b"ply\nformat ascii 1.0\nelement vertex 4\n".to_vec(),
            vec!["no end_header"],
        ),
        (
            "ply",
            "vertex without z",
            ply_ascii(ply_vertices, ply_faces, 4)
                .replace("property float z\n", "")
                .into(),
            vec!["lacks x, y or z"],
        ),
        (
            "ply",
            "face without vertex_indices",
            ply_ascii(ply_vertices, ply_faces, 4)
                .replace("vertex_indices", "corners")
                .into(),
            vec!["lacks vertex_indices"],
        ),
        (
            "ply",
            "unknown scalar type",
            ply_ascii(ply_vertices, ply_faces, 4)
                .replace("property float y", "property float128 y")
                .into(),
            vec!["PLY header line"],
        ),
        (
            "ply",
            "binary faces cut",
            binary[..binary.len() - 5].to_vec(),
            vec!["truncated"],
        ),
        (
            "ply",
            "binary face count 255",
            {
                let mut b = binary.clone();
                let at = b.len() - 13;
                b[at] = 255;
                b
            },
            vec!["PLY"],
        ),
        (
            "ply",
            "first line not ply",
            ply_ascii(ply_vertices, ply_faces, 4)
                .replacen("ply", "obj", 1)
                .into(),
            vec!["first line is not \"ply\""],
        ),
        (
            "off",
            "no header",
            off.replacen("OFF", "", 1).into(),
            vec!["header is"],
        ),
        (
            "off",
            "face index out of range",
            off_with_face("3 0 1 999999").into(),
            vec!["999999", "out of range"],
        ),
        (
            "off",
            "2-vertex face",
            off_with_face("2 0 1").into(),
            vec!["needs at least 3 vertices"],
        ),
        (
            "off",
            "face not k indices",
            off_with_face("5 0 1").into(),
            vec!["is not \"k i_1"],
        ),
        (
            "off",
            "NaN coordinate",
            off.replacen("\n", "\nnan 0 0 # ", 2).into(),
            vec!["OFF"],
        ),
        (
            "off",
            "NaN vertex",
            off_with_line(2, "nan 0 0"),
            vec!["vertex 0 has a non-finite coordinate"],
        ),
        (
            "off",
            "cut at half",
            off[..off.len() / 2].into(),
            vec!["truncated"],
        ),
        (
            "off",
            "vertex count not an integer",
            off.replacen("6475 12946 0", "many 12946 0", 1).into(),
            vec!["vertex count is \"many\""],
        ),
        (
            "off",
            "negative face count",
            off.replacen("6475 12946 0", "6475 -1 0", 1).into(),
            vec!["negative counts"],
        ),
        ("off", "empty", Vec::new(), vec!["OFF: empty file"]),
        (
            "glb",
            "cut at half",
            glb[..glb.len() / 2].to_vec(),
            vec!["glTF"],
        ),
        ("glb", "random bytes", noise(4096, 2), vec!["glTF"]),
        ("glb", "magic only", b"glTF".to_vec(), vec!["glTF"]),
        (
            "gltf",
            "invalid JSON",
            b"{\"asset\": {\"version\": \"2.0\"".to_vec(),
            vec!["glTF"],
        ),
        (
            "stl",
            "unsupported extension",
            b"solid x\nendsolid x\n".to_vec(),
            vec!["stl"],
        ),
    ];
    let mut cases = Vec::new();
    let mut quality = |name: String, mesh: &Path, expect: &[&str], extra: &[&Path]| {
        let html = s.file(
            &format!("html-{}/report.html", cases.len()),
            "an earlier report\n",
        );
        let dir = html.parent().unwrap().to_path_buf();
        let file = mesh.file_name().unwrap().to_string_lossy().into_owned();
        let mut a = args!["quality", mesh, "--html", html];
        for e in extra {
            a.extend(args!["--tets", e]);
        }
        let mut expect = expect.to_vec();
        if extra.is_empty() {
            expect.insert(0, &file);
        }
        cases.push(Case::new(name, a, &expect).keep(&dir).vm_limit(1 << 20));
    };
    // eval-mesh reads both meshes with the same readers: each bad mesh as the mesh evaluated
    // (and every other one as the ground truth), against the fandisk fixture.
    let mut eval_cases = Vec::new();
    let gt = root().join("fixtures/meshes/fandisk.off");
    for (k, (ext, name, bytes, expect)) in table.into_iter().enumerate() {
        let mesh = s.file(&format!("mesh-{k}.{ext}"), bytes);
        quality(format!("mesh {ext} {name}"), &mesh, &expect, &[]);
        let file = mesh.file_name().unwrap().to_string_lossy().into_owned();
        let mut expect_eval: Vec<&str> = vec![&file];
        expect_eval.extend(&expect);
        let a = if k % 2 == 0 {
            args!["eval-mesh", &mesh, "--gt", &gt, "--samples", "100"]
        } else {
            args!["eval-mesh", &gt, "--gt", &mesh, "--samples", "100"]
        };
        eval_cases.push(Case::new(
            format!("eval-mesh {ext} {name}"),
            a,
            &expect_eval,
        ));
    }
    let missing_bin = gltf(s, "missing-bin", TET, None, "elsewhere.bin");
    quality(
        "mesh gltf buffer file missing".into(),
        &missing_bin,
        &["elsewhere.bin", "no such file (buffer 0 of"],
        &[],
    );
    let short_bin = gltf(s, "short-bin", TET, Some(50), "short-bin.bin");
    quality(
        "mesh gltf buffer shorter than declared".into(),
        &short_bin,
        &["short-bin"],
        &[],
    );
    let mut bad_index = TET;
    bad_index[5] = 40;
    let oob = gltf(s, "oob", bad_index, None, "oob.bin");
    quality(
        "mesh gltf index out of range".into(),
        &oob,
        &["oob.gltf", "40", "out of range"],
        &[],
    );
    let good = s.file(
        "good.obj",
        format!("{obj_tet}f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"),
    );
    let tet_table = [
        (
            "index out of range",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nt 0 1 2 7\n",
            vec!["line 5", "7"],
        ),
        (
            "coordinate not a number",
            "v 0 0 x\nt 0 0 0 0\n",
            vec!["line 1"],
        ),
        ("no tets", "v 0 0 0\n", vec!["no tets"]),
        ("unknown record", "q 1 2 3\n", vec!["line 1"]),
    ];
    for (k, (name, tets, expect)) in tet_table.into_iter().enumerate() {
        let file_name = format!("tets-{k}.tet");
        let file = s.file(&file_name, tets);
        let mut expect = expect;
        expect.insert(0, &file_name);
        quality(format!("tets {name}"), &good, &expect, &[&file]);
    }
    let missing = s.path("no-such.off");
    quality(
        "mesh file missing".into(),
        &missing,
        &["No such file or directory"],
        &[],
    );
    cases.extend(eval_cases);
    cases
}
