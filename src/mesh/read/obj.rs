//! A pass over an OBJ's text before tobj reads it. tobj drops faces of fewer than three
//! vertices without a word, says only "face vertex index out of bounds" or "position parse
//! error" with no line, and leaves no trace of vertices no face uses; this pass names the line
//! and the value, and counts what the file holds.

use std::path::Path;

use super::{invalid, parse_err};
use crate::mesh::MeshError;

/// What an OBJ's text holds: `v` and `f` lines.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct ObjCounts {
    pub vertices: usize,
    pub faces: usize,
}

/// Checks every `v` and `f` line of `bytes`: text, three numeric coordinates, at least three
/// face corners whose position indices (1-based, or negative from the end) exist.
pub(super) fn check_obj(path: &Path, bytes: &[u8]) -> Result<ObjCounts, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        parse_err(
            path,
            format!("OBJ: not text (invalid UTF-8 at byte {})", e.valid_up_to()),
        )
    })?;
    let mut counts = ObjCounts::default();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut tokens = line.split('#').next().unwrap_or("").split_whitespace();
        match tokens.next() {
            Some("v") => {
                let coords: Vec<&str> = tokens.collect();
                if coords.len() < 3 {
                    return Err(parse_err(
                        path,
                        format!(
                            "OBJ line {line_no}: vertex has {} coordinates, needs 3",
                            coords.len()
                        ),
                    ));
                }
                if let Some(bad) = coords.iter().find(|c| c.parse::<f64>().is_err()) {
                    return Err(parse_err(
                        path,
                        format!("OBJ line {line_no}: coordinate {bad:?} is not a number"),
                    ));
                }
                counts.vertices += 1;
            }
            Some("f") => {
                let corners: Vec<&str> = tokens.collect();
                if corners.len() < 3 {
                    return Err(parse_err(
                        path,
                        format!(
                            "OBJ line {line_no}: a face needs at least 3 vertices, got {}",
                            corners.len()
                        ),
                    ));
                }
                for corner in corners {
                    check_corner(path, line_no, corner, counts.vertices)?;
                }
                counts.faces += 1;
            }
            _ => {}
        }
    }
    Ok(counts)
}

/// One face corner `v`, `v/vt`, `v//vn` or `v/vt/vn`: its position index must name one of
/// the `seen` vertices so far (OBJ indices refer backwards).
fn check_corner(path: &Path, line_no: usize, corner: &str, seen: usize) -> Result<(), MeshError> {
    let index = corner.split('/').next().unwrap_or("");
    let value: i64 = index.parse().map_err(|_| {
        parse_err(
            path,
            format!("OBJ line {line_no}: face vertex {corner:?} is not an index"),
        )
    })?;
    let in_range = match value {
        0 => false,
        v if v > 0 => v as u64 <= seen as u64,
        v => v.unsigned_abs() <= seen as u64,
    };
    if !in_range {
        return Err(invalid(
            path,
            format!(
                "OBJ line {line_no}: vertex index {value} out of range ({seen} vertices before \
                 it; OBJ indices start at 1)"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(text: &str) -> Result<ObjCounts, String> {
        check_obj(Path::new("m.obj"), text.as_bytes()).map_err(|e| e.to_string())
    }

    #[test]
    fn counts_and_names_the_line() {
        let tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
        assert_eq!(
            check(&format!("{tet}f 1 2 3\nf -1 -2 -3\nf 1/1 2//2 3/3/3\n")),
            Ok(ObjCounts {
                vertices: 4,
                faces: 3
            })
        );
        let err = check(&format!("{tet}f 1 2\n")).unwrap_err();
        assert!(
            err.contains("line 5: a face needs at least 3 vertices, got 2"),
            "{err}"
        );
        let err = check(&format!("{tet}f 1 2 5\n")).unwrap_err();
        assert!(err.contains("line 5: vertex index 5 out of range"), "{err}");
        assert!(check(&format!("{tet}f 0 1 2\n")).is_err());
        assert!(check(&format!("{tet}f -5 1 2\n")).is_err());
        let err = check("v a 0 0\n").unwrap_err();
        assert!(
            err.contains("line 1: coordinate \"a\" is not a number"),
            "{err}"
        );
        assert!(check_obj(Path::new("m.obj"), b"v \xff\n").is_err());
    }
}
