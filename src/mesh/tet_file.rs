//! A plain-text tetrahedral mesh format, `.tet`, for `glomesh quality --tets`:
//!
//! ```text
//! # comment lines and blank lines are ignored
//! v x y z        one line per vertex (f64)
//! t a b c d      one line per tet: 0-based vertex indices
//! ```
//!
//! Lines may come in any order; indices refer to the `v` lines in file order.

use std::path::Path;

use super::export::write_atomic;
use super::MeshError;

/// A tetrahedral mesh: vertices and tets indexing them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TetMesh {
    pub positions: Vec<[f64; 3]>,
    pub tets: Vec<[u32; 4]>,
}

fn parse_err(path: &Path, line: usize, message: impl std::fmt::Display) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    }
}

/// Reads a `.tet` file. Errors name the file and line: unknown record, wrong field count,
/// unparsable or non-finite numbers, indices past the last vertex, no tets.
pub fn read_tet_file(path: impl AsRef<Path>) -> Result<TetMesh, MeshError> {
    let path = path.as_ref();
    let text = crate::io::check_input_file(path)
        .and_then(|()| std::fs::read_to_string(path))
        .map_err(|source| MeshError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let mut mesh = TetMesh::default();
    let mut tet_lines = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut fields = line.split_whitespace();
        let kind = fields.next().unwrap_or_default();
        let rest: Vec<&str> = fields.collect();
        match kind {
            "v" => {
                if rest.len() != 3 {
                    return Err(parse_err(
                        path,
                        n,
                        format!("a vertex needs 3 coordinates, got {}", rest.len()),
                    ));
                }
                let mut p = [0.0; 3];
                for (c, s) in rest.iter().enumerate() {
                    p[c] = s
                        .parse::<f64>()
                        .map_err(|e| parse_err(path, n, format!("coordinate {s:?}: {e}")))?;
                    if !p[c].is_finite() {
                        return Err(parse_err(
                            path,
                            n,
                            format!("coordinate {s:?} is not finite"),
                        ));
                    }
                }
                mesh.positions.push(p);
            }
            "t" => {
                if rest.len() != 4 {
                    return Err(parse_err(
                        path,
                        n,
                        format!("a tet needs 4 indices, got {}", rest.len()),
                    ));
                }
                let mut t = [0u32; 4];
                for (c, s) in rest.iter().enumerate() {
                    t[c] = s
                        .parse::<u32>()
                        .map_err(|e| parse_err(path, n, format!("index {s:?}: {e}")))?;
                }
                mesh.tets.push(t);
                tet_lines.push(n);
            }
            other => {
                return Err(parse_err(
                    path,
                    n,
                    format!("unknown record {other:?} (expected v or t)"),
                ));
            }
        }
    }
    let nv = mesh.positions.len();
    if let Some((k, t)) = mesh
        .tets
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&v| v as usize >= nv))
    {
        return Err(parse_err(
            path,
            tet_lines[k],
            format!("tet {t:?} indexes past the {nv} vertices"),
        ));
    }
    if mesh.tets.is_empty() {
        return Err(MeshError::Invalid {
            path: path.to_path_buf(),
            message: format!("no tets ({nv} vertices)"),
        });
    }
    Ok(mesh)
}

/// Writes a `.tet` file atomically (shortest round-trip f64 formatting).
pub fn write_tet_file(path: impl AsRef<Path>, mesh: &TetMesh) -> Result<(), MeshError> {
    use std::fmt::Write;
    let mut s = String::new();
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    for t in &mesh.tets {
        let _ = writeln!(s, "t {} {} {} {}", t[0], t[1], t[2], t[3]);
    }
    write_atomic(path.as_ref(), s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_round_trips_exactly() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("m.tet");
        let mesh = TetMesh {
            positions: vec![
                [0.1, -2.5e-7, 3.0],
                [1.0 / 3.0, 0.0, 1e300],
                [-0.0, 2.0, 5.0],
                [1.0, 1.0, 1.0],
            ],
            tets: vec![[0, 1, 2, 3], [3, 2, 1, 0]],
        };
        write_tet_file(&path, &mesh).expect("write");
        assert_eq!(read_tet_file(&path).expect("read"), mesh);
    }

    #[test]
    fn errors_name_the_line() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("bad.tet");
        for (text, what) in [
            ("v 0 0\n", "line 1: a vertex needs 3"),
            ("v 0 0 0\nx 1\n", "line 2: unknown record"),
            ("v 0 0 0\n\nt 0 0 0 -1\n", "line 3: index \"-1\""),
            ("# only vertices\nv 0 0 0\n", "no tets"),
        ] {
            std::fs::write(&path, text).expect("write");
            let e = read_tet_file(&path).expect_err(text).to_string();
            assert!(e.contains("bad.tet") && e.contains(what), "{e}");
        }
    }
}
