//! Reading triangle meshes: OBJ (tobj), PLY (ASCII, binary little/big endian), OFF, glTF/glb
//! (gltf crate). Polygons are fan-triangulated. Every reader ends with the same validation
//! (finite positions, indices in range, a non-empty mesh), so errors name the file.

use std::path::{Path, PathBuf};

mod gltf_check;
mod obj;
mod ply;

use super::trimesh::TriMesh;
use super::MeshError;
use ply::read_ply;

/// Reads a triangle mesh, choosing the format by extension (.obj, .ply, .off, .gltf, .glb;
/// case-insensitive).
pub fn read_mesh(path: impl AsRef<Path>) -> Result<TriMesh, MeshError> {
    let path = path.as_ref();
    // "is a directory" before any reader (tobj and gltf open files themselves and word this
    // case each their own way, or not at all).
    crate::io::check_input_file(path).map_err(io_err(path))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mesh = match ext.as_deref() {
        // tobj and the gltf crate panic on some malformed files (found by tests/fuzz.rs): a
        // panic there is a parse error of this file, not a crash.
        Some("obj") => guarded(path, "OBJ", || read_obj(path))??,
        Some("ply") => read_ply(path)?,
        Some("off") => read_off(path)?,
        Some("gltf") | Some("glb") => guarded(path, "glTF", || read_gltf(path))??,
        _ => {
            return Err(MeshError::UnsupportedFormat {
                path: path.to_path_buf(),
            })
        }
    };
    check(path, mesh)
}

fn check(path: &Path, mesh: TriMesh) -> Result<TriMesh, MeshError> {
    if mesh.positions.is_empty() || mesh.faces.is_empty() {
        return Err(invalid(
            path,
            format!(
                "empty mesh ({} vertices, {} faces)",
                mesh.positions.len(),
                mesh.faces.len()
            ),
        ));
    }
    mesh.validate().map_err(|m| invalid(path, m))?;
    Ok(mesh)
}

fn invalid(path: &Path, message: String) -> MeshError {
    MeshError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

fn parse_err(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> MeshError + '_ {
    move |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Fan-triangulates a polygon, checking indices against `n` vertices.
fn push_polygon(
    faces: &mut Vec<[u32; 3]>,
    poly: &[i64],
    n: usize,
    path: &Path,
    what: &str,
) -> Result<(), MeshError> {
    if poly.len() < 3 {
        return Err(parse_err(
            path,
            format!(
                "{what}: a face needs at least 3 vertices, got {}",
                poly.len()
            ),
        ));
    }
    if let Some(&bad) = poly.iter().find(|&&i| i < 0 || i as usize >= n) {
        return Err(invalid(
            path,
            format!("{what}: vertex index {bad} out of range (mesh has {n} vertices)"),
        ));
    }
    for k in 1..poly.len() - 1 {
        faces.push([poly[0] as u32, poly[k] as u32, poly[k + 1] as u32]);
    }
    Ok(())
}

fn read_obj(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let counts = obj::check_obj(path, &bytes)?;
    if counts.faces == 0 {
        return Err(invalid(
            path,
            format!("empty mesh ({} vertices, 0 faces)", counts.vertices),
        ));
    }
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _materials) =
        tobj::load_obj(path, &opts).map_err(|e| parse_err(path, format!("OBJ: {e}")))?;
    let mut mesh = TriMesh::default();
    let (mut all_normals, mut all_colors) = (true, true);
    let (mut normals, mut colors) = (Vec::new(), Vec::new());
    for m in &models {
        let m = &m.mesh;
        let base = mesh.positions.len();
        let nv = m.positions.len() / 3;
        mesh.positions
            .extend(m.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        all_normals &= m.normals.len() == m.positions.len();
        all_colors &= m.vertex_color.len() == m.positions.len();
        normals.extend(m.normals.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        colors.extend(m.vertex_color.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        for t in m.indices.chunks(3) {
            let poly: Vec<i64> = t.iter().map(|&i| i as i64).collect();
            push_polygon(&mut mesh.faces, &poly, nv, path, "OBJ")?;
            let last = mesh.faces.len() - 1;
            mesh.faces[last] = mesh.faces[last].map(|i| i + base as u32);
        }
    }
    if all_normals && !models.is_empty() {
        mesh.normals = Some(normals);
    }
    if all_colors && !models.is_empty() {
        mesh.colors = Some(colors);
    }
    Ok(mesh)
}

/// A whitespace tokenizer over text that counts lines, for error messages.
struct Tokens<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitWhitespace<'a>,
    line: usize,
    comment: char,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, comment: char) -> Self {
        Self {
            lines: text.lines().enumerate(),
            current: "".split_whitespace(),
            line: 0,
            comment,
        }
    }
    fn next_token(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.current.next() {
                return Some(t);
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            let l = l.split(self.comment).next().unwrap_or("");
            self.current = l.split_whitespace();
        }
    }
    /// The rest of the current line's tokens, then moves on.
    fn rest_of_line(&mut self) -> Vec<&'a str> {
        self.current.by_ref().collect()
    }
    /// Tokens of the next line that has any.
    fn next_line(&mut self) -> Option<Vec<&'a str>> {
        let first = self.next_token()?;
        let mut v = vec![first];
        v.extend(self.rest_of_line());
        Some(v)
    }
}

fn read_off(path: &Path) -> Result<TriMesh, MeshError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut tok = Tokens::new(&text, '#');
    let header = tok
        .next_token()
        .ok_or_else(|| parse_err(path, "OFF: empty file"))?;
    if !matches!(header, "OFF" | "COFF" | "NOFF" | "CNOFF") {
        return Err(parse_err(
            path,
            format!("OFF: header is {header:?}, expected OFF"),
        ));
    }
    let num = |what: &str, tok: &mut Tokens| -> Result<i64, MeshError> {
        let t = tok
            .next_token()
            .ok_or_else(|| parse_err(path, format!("OFF: truncated, expected {what}")))?;
        t.parse::<i64>().map_err(|_| {
            parse_err(
                path,
                format!("OFF line {}: {what} is {t:?}, not an integer", tok.line),
            )
        })
    };
    let nv = num("vertex count", &mut tok)?;
    let nf = num("face count", &mut tok)?;
    let _ne = num("edge count", &mut tok)?;
    if nv < 0 || nf < 0 {
        return Err(parse_err(path, format!("OFF: negative counts {nv} {nf}")));
    }
    let (nv, nf) = (nv as usize, nf as usize);
    // The counts size allocations and loops: bound them by the text first. A vertex line takes
    // at least 6 bytes ("0 0 0\n"), a face line 8 ("3 0 1 2\n"; the last newline may be
    // missing).
    let needed = (nv as u128) * 6 + (nf as u128) * 8;
    if needed > text.len() as u128 + 1 {
        return Err(parse_err(
            path,
            format!(
                "OFF: truncated: the header declares {nv} vertices and {nf} faces, which need \
                 at least {needed} bytes; the file has {}",
                text.len()
            ),
        ));
    }
    let mut mesh = TriMesh::default();
    mesh.positions.reserve(nv);
    for i in 0..nv {
        let line = tok
            .next_line()
            .ok_or_else(|| parse_err(path, format!("OFF: truncated at vertex {i} of {nv}")))?;
        if line.len() < 3 {
            return Err(parse_err(
                path,
                format!(
                    "OFF line {}: vertex {i} has {} coordinates",
                    tok.line,
                    line.len()
                ),
            ));
        }
        let mut p = [0.0; 3];
        for (c, t) in p.iter_mut().zip(&line) {
            *c = t.parse::<f64>().map_err(|_| {
                parse_err(
                    path,
                    format!("OFF line {}: coordinate {t:?} is not a number", tok.line),
                )
            })?;
        }
        mesh.positions.push(p);
    }
    for f in 0..nf {
        let line = tok
            .next_line()
            .ok_or_else(|| parse_err(path, format!("OFF: truncated at face {f} of {nf}")))?;
        // A face line is "k i_1 … i_k" and may end with a colour, which is ignored.
        let k = line[0].parse::<usize>().ok().filter(|&k| line.len() > k);
        let Some(k) = k else {
            if f + 1 < nf && tok.next_token().is_none() {
                return Err(parse_err(
                    path,
                    format!("OFF: truncated in face {f} of {nf} (line {})", tok.line),
                ));
            }
            return Err(parse_err(
                path,
                format!("OFF line {}: face {f} is not \"k i_1 … i_k\"", tok.line),
            ));
        };
        let ints: Result<Vec<i64>, _> = line[1..=k].iter().map(|t| t.parse::<i64>()).collect();
        let ints = ints.map_err(|_| {
            parse_err(
                path,
                format!("OFF line {}: face {f} has a non-integer index", tok.line),
            )
        })?;
        push_polygon(
            &mut mesh.faces,
            &ints,
            nv,
            path,
            &format!("OFF line {}", tok.line),
        )?;
    }
    Ok(mesh)
}

/// Triangulates triangle strips separated by −1: triangle k of a strip is (s_k, s_k+1, s_k+2),
/// every other one reversed to keep one orientation; triangles with a repeated vertex (strip
/// joins) are skipped.
fn push_strips(
    faces: &mut Vec<[u32; 3]>,
    list: &[i64],
    n: usize,
    path: &Path,
    r: usize,
) -> Result<(), MeshError> {
    for strip in list.split(|&i| i == -1) {
        if let Some(&bad) = strip.iter().find(|&&i| i < 0 || i as usize >= n) {
            return Err(invalid(
                path,
                format!(
                    "PLY tristrips {r}: vertex index {bad} out of range (mesh has {n} vertices)"
                ),
            ));
        }
        for k in 0..strip.len().saturating_sub(2) {
            let t = [strip[k], strip[k + 1], strip[k + 2]].map(|i| i as u32);
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                continue;
            }
            faces.push(if k % 2 == 0 { t } else { [t[1], t[0], t[2]] });
        }
    }
    Ok(())
}

fn read_gltf(path: &Path) -> Result<TriMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    gltf_check::check_gltf(path, &bytes)?;
    drop(bytes);
    let (doc, buffers, _images) = gltf::import(path).map_err(|e| match e {
        gltf::Error::Io(source) => missing_buffer(path).unwrap_or(MeshError::Io {
            path: PathBuf::from(path),
            source,
        }),
        e => parse_err(path, format!("glTF: {e}")),
    })?;
    let mut mesh = TriMesh::default();
    let (mut normals, mut colors) = (Vec::new(), Vec::new());
    let (mut all_normals, mut all_colors) = (true, true);
    let mut add = |m: gltf::Mesh, world: [[f64; 4]; 4]| -> Result<(), MeshError> {
        for prim in m.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let r = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let pos: Vec<[f32; 3]> = r
                .read_positions()
                .ok_or_else(|| parse_err(path, "glTF: primitive without POSITION"))?
                .collect();
            let base = mesh.positions.len();
            let n = pos.len();
            mesh.positions
                .extend(pos.iter().map(|p| transform_point(&world, *p)));
            match r.read_normals() {
                Some(it) => normals.extend(it.map(|v| transform_dir(&world, v))),
                None => all_normals = false,
            }
            match r.read_colors(0) {
                Some(it) => colors.extend(it.into_rgb_f32().map(|c| c.map(f64::from))),
                None => all_colors = false,
            }
            let idx: Vec<u32> = match r.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..n as u32).collect(),
            };
            if idx.len() % 3 != 0 {
                return Err(parse_err(
                    path,
                    format!("glTF: {} indices is not a multiple of 3", idx.len()),
                ));
            }
            for t in idx.chunks_exact(3) {
                let poly = [t[0] as i64, t[1] as i64, t[2] as i64];
                push_polygon(&mut mesh.faces, &poly, n, path, "glTF")?;
                let last = mesh.faces.len() - 1;
                mesh.faces[last] = mesh.faces[last].map(|i| i + base as u32);
            }
        }
        Ok(())
    };
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    match scene {
        Some(scene) => {
            let mut stack: Vec<(gltf::Node, [[f64; 4]; 4])> =
                scene.nodes().map(|n| (n, IDENTITY)).collect();
            while let Some((node, parent)) = stack.pop() {
                let local = node.transform().matrix().map(|c| c.map(f64::from));
                let world = mat_mul(&parent, &local);
                if let Some(m) = node.mesh() {
                    add(m, world)?;
                }
                stack.extend(node.children().map(|c| (c, world)));
            }
        }
        None => {
            for m in doc.meshes() {
                add(m, IDENTITY)?;
            }
        }
    }
    if all_normals && normals.len() == mesh.positions.len() {
        mesh.normals = Some(normals);
    }
    if all_colors && colors.len() == mesh.positions.len() {
        mesh.colors = Some(colors);
    }
    Ok(mesh)
}

/// Runs a dependency's reader, turning its panic into a parse error naming the file.
fn guarded<T>(path: &Path, format: &str, read: impl FnOnce() -> T) -> Result<T, MeshError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).map_err(|_| {
        parse_err(
            path,
            format!("{format}: malformed file (the {format} reader gave up on it)"),
        )
    })
}

/// The error for a glTF whose buffer file is missing: gltf's I/O error names no file, and the
/// `.gltf` itself is there.
fn missing_buffer(path: &Path) -> Option<MeshError> {
    let doc = gltf::Gltf::open(path).ok()?;
    let dir = path.parent().unwrap_or(Path::new("."));
    doc.buffers().find_map(|buffer| match buffer.source() {
        gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => {
            let file = dir.join(uri);
            (!file.is_file()).then(|| MeshError::Io {
                path: file,
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!(
                        "no such file (buffer {} of {})",
                        buffer.index(),
                        path.display()
                    ),
                ),
            })
        }
        _ => None,
    })
}

/// Column-major 4×4 (glTF's layout: m[column][row]).
const IDENTITY: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

fn mat_mul(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn transform_point(m: &[[f64; 4]; 4], p: [f32; 3]) -> [f64; 3] {
    let p = p.map(f64::from);
    [0, 1, 2].map(|r| m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r])
}

/// Normals move with the linear part (exact for rotations and uniform scales, then renormalized).
fn transform_dir(m: &[[f64; 4]; 4], v: [f32; 3]) -> [f64; 3] {
    let v = v.map(f64::from);
    let d = [0, 1, 2].map(|r| m[0][r] * v[0] + m[1][r] * v[1] + m[2][r] * v[2]);
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if l > 0.0 {
        d.map(|c| c / l)
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_bytes(name: &str, bytes: &[u8]) -> Result<TriMesh, MeshError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        read_mesh(&path)
    }

    const TRIANGLE_PLY: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
        property float y\nproperty float z\nelement face 1\nproperty list uchar int \
        vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2";

    #[test]
    fn ply_counts_beyond_the_body_fail_before_allocating() {
        assert_eq!(
            read_bytes("t.ply", TRIANGLE_PLY.as_bytes())
                .unwrap()
                .faces
                .len(),
            1
        );
        for (from, to) in [
            ("element vertex 3", "element vertex 1000000000000"),
            ("element face 1", "element face 5"),
            (
                "format ascii 1.0\nelement vertex 3",
                "format binary_little_endian 1.0\nelement vertex 400000000",
            ),
        ] {
            let err = read_bytes("t.ply", TRIANGLE_PLY.replace(from, to).as_bytes())
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("PLY: truncated: the header declares"),
                "{to}: {err}"
            );
        }
        let empty = TRIANGLE_PLY.replace(
            "element face 1",
            "element junk 1000000000000\nelement face 1",
        );
        let err = read_bytes("t.ply", empty.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("element junk has 1000000000000 records but no properties"),
            "{err}"
        );
    }

    #[test]
    fn off_counts_beyond_the_text_fail_before_allocating() {
        let off = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2";
        assert_eq!(read_bytes("t.off", off.as_bytes()).unwrap().faces.len(), 1);
        for bad in [
            "OFF\n1000000000000 1 0\n",
            "OFF\n3 9000000000 0\n0 0 0\n1 0 0\n0 1 0\n",
        ] {
            let err = read_bytes("t.off", bad.as_bytes()).unwrap_err().to_string();
            assert!(err.contains("OFF: truncated: the header declares"), "{err}");
        }
    }

    #[test]
    fn a_directory_is_named_as_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mesh.obj");
        std::fs::create_dir(&path).unwrap();
        let err = read_mesh(&path).unwrap_err().to_string();
        assert!(err.ends_with("is a directory, expected a file"), "{err}");
        let err = read_mesh(dir.path().join("none.off"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("No such file"), "{err}");
    }
}
