//! PLY meshes: ASCII and binary (little/big endian) bodies, `vertex` and `face` elements
//! (faces as polygons or triangle strips).

use std::path::Path;

use super::{io_err, parse_err, push_polygon, push_strips, Tokens};
use crate::mesh::trimesh::TriMesh;
use crate::mesh::MeshError;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
}

#[derive(Debug, Clone)]
enum PlyProperty {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

#[derive(Debug, Clone)]
struct PlyElement {
    name: String,
    count: usize,
    properties: Vec<PlyProperty>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum PlyFormat {
    Ascii,
    BinaryLe,
    BinaryBe,
}

/// Reads PLY values one at a time from the body, ASCII or binary.
struct PlyBody<'a> {
    format: PlyFormat,
    bytes: &'a [u8],
    pos: usize,
    ascii: Option<Tokens<'a>>,
}

impl PlyBody<'_> {
    fn value(&mut self, ty: Scalar) -> Option<f64> {
        if let Some(tok) = &mut self.ascii {
            return tok.next_token()?.parse::<f64>().ok();
        }
        let n = ty.size();
        let raw = self.bytes.get(self.pos..self.pos + n)?;
        self.pos += n;
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(raw);
        if self.format == PlyFormat::BinaryBe {
            b[..n].reverse();
        }
        Some(match ty {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

/// The fewest bytes one record of `el` takes: its scalars at their sizes and each list's count
/// (binary), or one character and a separator per value (ASCII).
fn min_record_bytes(el: &PlyElement, format: PlyFormat) -> usize {
    el.properties
        .iter()
        .map(|p| match (format, p) {
            (PlyFormat::Ascii, _) => 2,
            (_, PlyProperty::Scalar { ty, .. }) => ty.size(),
            (_, PlyProperty::List { count, .. }) => count.size(),
        })
        .sum()
}

/// Header counts size allocations and loops: refuses any that the body cannot hold, before
/// anything is allocated (a 100-byte file may claim 10¹² vertices).
fn check_counts(
    path: &Path,
    elements: &[PlyElement],
    format: PlyFormat,
    body_len: usize,
) -> Result<(), MeshError> {
    let mut needed: u128 = 0;
    for el in elements {
        let min = min_record_bytes(el, format);
        if min == 0 && el.count > 0 {
            return Err(parse_err(
                path,
                format!(
                    "PLY: element {} has {} records but no properties",
                    el.name, el.count
                ),
            ));
        }
        needed += el.count as u128 * min as u128;
        // The last ASCII value may end the file without a separator.
        let slack = u128::from(format == PlyFormat::Ascii);
        if needed > body_len as u128 + slack {
            return Err(parse_err(
                path,
                format!(
                    "PLY: truncated: the header declares {} {} records of at least {min} bytes \
                     each, more than the {body_len} bytes of data hold",
                    el.count, el.name
                ),
            ));
        }
    }
    Ok(())
}

pub(super) fn read_ply(path: &Path) -> Result<TriMesh, MeshError> {
    let data = std::fs::read(path).map_err(io_err(path))?;
    const END: &[u8] = b"end_header";
    let end = data
        .windows(END.len())
        .position(|w| w == END)
        .ok_or_else(|| parse_err(path, "PLY: no end_header"))?;
    let header = std::str::from_utf8(&data[..end])
        .map_err(|_| parse_err(path, "PLY: header is not text"))?;
    // The body starts after the newline that ends "end_header" (\n or \r\n).
    let mut body_start = end + END.len();
    if data.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if data.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(parse_err(path, "PLY: first line is not \"ply\""));
    }
    let mut format = None;
    let mut elements: Vec<PlyElement> = Vec::new();
    for (i, line) in lines.enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        let bad = || parse_err(path, format!("PLY header line {}: {line:?}", i + 2));
        match t.first().copied() {
            Some("format") => {
                format = Some(match t.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLe,
                    Some("binary_big_endian") => PlyFormat::BinaryBe,
                    _ => return Err(bad()),
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) =
                    (t.get(1), t.get(2).and_then(|c| c.parse::<usize>().ok()))
                else {
                    return Err(bad());
                };
                elements.push(PlyElement {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements.last_mut().ok_or_else(bad)?;
                let prop = if t.get(1) == Some(&"list") {
                    match (
                        t.get(2).and_then(|s| Scalar::parse(s)),
                        t.get(3).and_then(|s| Scalar::parse(s)),
                        t.get(4),
                    ) {
                        (Some(count), Some(item), Some(name)) => PlyProperty::List {
                            name: name.to_string(),
                            count,
                            item,
                        },
                        _ => return Err(bad()),
                    }
                } else {
                    match (t.get(1).and_then(|s| Scalar::parse(s)), t.get(2)) {
                        (Some(ty), Some(name)) => PlyProperty::Scalar {
                            name: name.to_string(),
                            ty,
                        },
                        _ => return Err(bad()),
                    }
                };
                el.properties.push(prop);
            }
            Some("comment") | Some("obj_info") | None => {}
            Some(_) => return Err(bad()),
        }
    }
    let format = format.ok_or_else(|| parse_err(path, "PLY: no format line"))?;
    let body = &data[body_start..];
    check_counts(path, &elements, format, body.len())?;
    let ascii_text;
    let mut reader = PlyBody {
        format,
        bytes: body,
        pos: 0,
        ascii: None,
    };
    if format == PlyFormat::Ascii {
        ascii_text = std::str::from_utf8(body)
            .map_err(|_| parse_err(path, "PLY: ASCII body is not text"))?;
        reader.ascii = Some(Tokens::new(ascii_text, '\u{0}'));
    }
    let mut mesh = TriMesh::default();
    let (mut normals, mut colors) = (Vec::new(), Vec::new());
    let (mut has_normals, mut has_colors) = (false, false);
    let mut nv = 0;
    for el in &elements {
        let names: Vec<&str> = el
            .properties
            .iter()
            .map(|p| match p {
                PlyProperty::Scalar { name, .. } | PlyProperty::List { name, .. } => name.as_str(),
            })
            .collect();
        let find = |n: &str| names.iter().position(|&x| x == n);
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        // Triangle strips (e.g. Cyberware scans): −1 separates strips.
        let is_strips = el.name == "tristrips";
        let (ix, iy, iz) = (find("x"), find("y"), find("z"));
        if is_vertex {
            if ix.is_none() || iy.is_none() || iz.is_none() {
                return Err(parse_err(path, "PLY: vertex element lacks x, y or z"));
            }
            nv = el.count;
            // Bounded by the body's size (`check_counts`).
            mesh.positions.reserve(el.count);
        }
        let inormal = [find("nx"), find("ny"), find("nz")];
        let icolor = [find("red"), find("green"), find("blue")];
        has_normals |= is_vertex && inormal.iter().all(Option::is_some);
        has_colors |= is_vertex && icolor.iter().all(Option::is_some);
        let face_list = names
            .iter()
            .position(|&x| x == "vertex_indices" || x == "vertex_index");
        if (is_face || is_strips) && face_list.is_none() {
            return Err(parse_err(
                path,
                format!("PLY: {} element lacks vertex_indices", el.name),
            ));
        }
        let mut scalars = vec![0.0f64; el.properties.len()];
        let mut list: Vec<i64> = Vec::new();
        for r in 0..el.count {
            let truncated = || {
                parse_err(
                    path,
                    format!(
                        "PLY: truncated or malformed in {} {r} of {}",
                        el.name, el.count
                    ),
                )
            };
            for (k, p) in el.properties.iter().enumerate() {
                match p {
                    PlyProperty::Scalar { ty, .. } => {
                        scalars[k] = reader.value(*ty).ok_or_else(truncated)?
                    }
                    PlyProperty::List { count, item, .. } => {
                        let c = reader.value(*count).ok_or_else(truncated)?;
                        if !(0.0..=1e6).contains(&c) || c.fract() != 0.0 {
                            return Err(parse_err(
                                path,
                                format!("PLY: {} {r} has list length {c}", el.name),
                            ));
                        }
                        let keep = Some(k) == face_list && (is_face || is_strips);
                        if keep {
                            list.clear();
                        }
                        for _ in 0..c as usize {
                            let v = reader.value(*item).ok_or_else(truncated)?;
                            if keep {
                                list.push(v as i64);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                mesh.positions
                    .push([ix, iy, iz].map(|i| i.map_or(0.0, |i| scalars[i])));
                if has_normals {
                    normals.push(inormal.map(|i| i.map_or(0.0, |i| scalars[i])));
                }
                if has_colors {
                    let uchar = matches!(
                        el.properties[icolor[0].unwrap_or(0)],
                        PlyProperty::Scalar { ty: Scalar::U8, .. }
                    );
                    let s = if uchar { 1.0 / 255.0 } else { 1.0 };
                    colors.push(icolor.map(|i| i.map_or(0.0, |i| scalars[i] * s)));
                }
            }
            if is_face {
                push_polygon(&mut mesh.faces, &list, nv, path, &format!("PLY face {r}"))?;
            }
            if is_strips {
                push_strips(&mut mesh.faces, &list, nv, path, r)?;
            }
        }
    }
    if has_normals {
        mesh.normals = Some(normals);
    }
    if has_colors {
        mesh.colors = Some(colors);
    }
    Ok(mesh)
}
