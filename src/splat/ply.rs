//! The 3DGS PLY layout, as written by INRIA 3DGS, gsplat and brush: ASCII header, then one
//! binary little-endian f32 record per Gaussian with the properties
//! `x y z [nx ny nz] f_dc_0..2 f_rest_0..(3m−1) opacity scale_0..2 rot_0..3`, where
//! `m = (degree+1)² − 1` (so 0, 9, 24 or 45 `f_rest` values) and `f_rest` is channel-major: all
//! red coefficients, then green, then blue. `opacity` is the logit, `scale_*` are logs, `rot_*` is
//! `w x y z` (unnormalized).
//!
//! The reader finds properties by name and orders each family by its numeric suffix, so any
//! property order is accepted; unknown properties (of any PLY scalar type) are skipped; normals
//! are optional and ignored (3DGS writes zeros). The writer always emits the INRIA order with
//! zero normals, the form every viewer accepts.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::gaussians::{Gaussians, GaussiansError};
use super::sh::{num_coeffs, SH_COEFFS_MAX};

/// What is wrong with PLY content (without the file name; see [`PlyError`]).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlyFormatError {
    #[error("header: {0}")]
    Header(String),
    #[error("missing property `{0}`")]
    MissingProperty(String),
    #[error("property `{name}` has type {ty}, expected float")]
    PropertyType { name: String, ty: String },
    #[error("property family `{family}`: {reason}")]
    PropertyFamily { family: String, reason: String },
    #[error("{count} `f_rest_*` properties; expected 0, 9, 24 or 45 (SH degree 0..=3)")]
    ShRestCount { count: usize },
    #[error(
        "data truncated: {vertices} vertices of {stride} bytes need {needed} bytes, found {found}"
    )]
    Truncated {
        vertices: usize,
        stride: usize,
        needed: usize,
        found: usize,
    },
    #[error(
        "{extra} bytes after the {vertices} vertices the header declares (a vertex count \
         below the data: the file is damaged or was cut and re-headed)"
    )]
    TrailingBytes { vertices: usize, extra: usize },
    #[error(
        "vertex {gaussian} (Gaussian {gaussian}): property `{property}` is {value} (not finite)"
    )]
    NonFinite {
        gaussian: usize,
        property: String,
        value: f32,
    },
    #[error("vertex {gaussian} (Gaussian {gaussian}): rot_0..3 is {quat:?}, not a rotation")]
    ZeroQuaternion { gaussian: usize, quat: [f32; 4] },
    #[error(
        "vertex {gaussian} (Gaussian {gaussian}): `{property}` is {value}, a log scale above \
         {MAX_LOG_SCALE} (a standard deviation over e^{MAX_LOG_SCALE})"
    )]
    Scale {
        gaussian: usize,
        property: String,
        value: f32,
    },
}

/// Largest log-scale a file may hold: e^20 ≈ 4.9e8 scene units is no splat of any scene, but
/// its square overflows the f32 covariance on the GPU (NaN pixels) and wrecks tile bounds.
pub const MAX_LOG_SCALE: f64 = 20.0;

/// Below this norm a quaternion is no rotation (normalizing it divides by zero).
const MIN_QUAT_NORM: f64 = 1e-12;

/// The checks on one Gaussian's values that the reader and the writer share, so that every file
/// the writer accepts reads back. `scale_names[k]` names log-scale k in messages.
fn check_gaussian(
    gaussian: usize,
    log_scale: &Vector3<f64>,
    quat: &[f64; 4],
    scale_names: [&str; 3],
) -> Result<(), PlyFormatError> {
    if let Some(k) = (0..3).find(|&k| log_scale[k] > MAX_LOG_SCALE) {
        return Err(PlyFormatError::Scale {
            gaussian,
            property: scale_names[k].to_string(),
            value: log_scale[k] as f32,
        });
    }
    if quat.iter().map(|v| v * v).sum::<f64>().sqrt() <= MIN_QUAT_NORM {
        return Err(PlyFormatError::ZeroQuaternion {
            gaussian,
            quat: quat.map(|v| v as f32),
        });
    }
    Ok(())
}

/// Error reading or writing a 3DGS PLY file.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Format {
        path: PathBuf,
        source: PlyFormatError,
    },
    #[error("{path}: cannot write an invalid scene: {source}")]
    Scene {
        path: PathBuf,
        source: GaussiansError,
    },
}

/// Reads a 3DGS PLY file.
pub fn read_ply(path: &Path) -> Result<Gaussians, PlyError> {
    let bytes = crate::io::read_input(path).map_err(|source| PlyError::Io {
        path: path.into(),
        source,
    })?;
    parse_ply(&bytes).map_err(|source| PlyError::Format {
        path: path.into(),
        source,
    })
}

/// The bytes of [`write_ply`]'s file (for callers that stage several outputs); `path` names the
/// file in errors.
pub fn ply_file_bytes(path: &Path, gaussians: &Gaussians) -> Result<Vec<u8>, PlyError> {
    gaussians.check().map_err(|source| PlyError::Scene {
        path: path.into(),
        source,
    })?;
    encode_ply(gaussians).map_err(|source| PlyError::Format {
        path: path.into(),
        source,
    })
}

/// Writes `gaussians` as a 3DGS PLY file, atomically (temp file in the same folder, then rename).
/// Values are rounded to f32; non-finite values, zero quaternions and log-scales above
/// [`MAX_LOG_SCALE`] are refused so that the file reads back.
pub fn write_ply(path: &Path, gaussians: &Gaussians) -> Result<(), PlyError> {
    let bytes = ply_file_bytes(path, gaussians)?;
    crate::io::write_atomic(path, &bytes).map_err(|source| PlyError::Io {
        path: path.into(),
        source,
    })
}

/// Property names in the order the writer emits them, for `degree`.
pub fn property_names(degree: usize) -> Vec<String> {
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"].map(String::from).to_vec();
    names.extend((0..3).map(|i| format!("f_dc_{i}")));
    names.extend((0..3 * (num_coeffs(degree) - 1)).map(|i| format!("f_rest_{i}")));
    names.push("opacity".into());
    names.extend((0..3).map(|i| format!("scale_{i}")));
    names.extend((0..4).map(|i| format!("rot_{i}")));
    names
}

/// Encodes the scene as PLY bytes (INRIA order, zero normals).
pub fn encode_ply(g: &Gaussians) -> Result<Vec<u8>, PlyFormatError> {
    let names = property_names(g.sh_degree);
    let rest = num_coeffs(g.sh_degree) - 1;
    let mut out = Vec::with_capacity(256 + g.len() * names.len() * 4);
    out.extend_from_slice(b"ply\nformat binary_little_endian 1.0\n");
    out.extend_from_slice(format!("element vertex {}\n", g.len()).as_bytes());
    for name in &names {
        out.extend_from_slice(format!("property float {name}\n").as_bytes());
    }
    out.extend_from_slice(b"end_header\n");
    let mut record = Vec::with_capacity(names.len());
    for i in 0..g.len() {
        record.clear();
        record.extend(g.means[i].iter().copied());
        record.extend([0.0; 3]);
        record.extend(g.sh[i][0]);
        for c in 0..3 {
            record.extend((1..=rest).map(|k| g.sh[i][k][c]));
        }
        record.push(g.opacity_logits[i]);
        record.extend(g.log_scales[i].iter().copied());
        record.extend(g.quats[i]);
        // On the f32 values, as the reader will see them.
        let f = |v: f64| f64::from(v as f32);
        check_gaussian(
            i,
            &g.log_scales[i].map(f),
            &g.quats[i].map(f),
            ["scale_0", "scale_1", "scale_2"],
        )?;
        for (value, name) in record.iter().zip(&names) {
            let v = *value as f32;
            if !v.is_finite() {
                return Err(PlyFormatError::NonFinite {
                    gaussian: i,
                    property: name.clone(),
                    value: v,
                });
            }
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

struct Property {
    name: String,
    ty: String,
    offset: usize,
}

/// Byte size of a PLY scalar type name.
fn type_size(ty: &str) -> Option<usize> {
    match ty {
        "char" | "uchar" | "int8" | "uint8" => Some(1),
        "short" | "ushort" | "int16" | "uint16" => Some(2),
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => Some(4),
        "double" | "float64" => Some(8),
        _ => None,
    }
}

/// Parses PLY bytes in the 3DGS layout.
pub fn parse_ply(bytes: &[u8]) -> Result<Gaussians, PlyFormatError> {
    let header_err = |m: &str| PlyFormatError::Header(m.to_string());
    let end_marker = b"end_header\n";
    let header_end = bytes
        .windows(end_marker.len())
        .position(|w| w == end_marker)
        .ok_or_else(|| header_err("no `end_header` line"))?;
    let header =
        std::str::from_utf8(&bytes[..header_end]).map_err(|_| header_err("header is not UTF-8"))?;
    let data = &bytes[header_end + end_marker.len()..];

    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err(header_err("first line is not `ply`"));
    }
    let mut vertices: Option<usize> = None;
    let mut in_vertex = false;
    let mut props: Vec<Property> = Vec::new();
    let mut stride = 0usize;
    let mut format_ok = false;
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", fmt, _version] => {
                if *fmt != "binary_little_endian" {
                    return Err(header_err(&format!(
                        "format `{fmt}`, expected binary_little_endian"
                    )));
                }
                format_ok = true;
            }
            ["element", name, count] => {
                if vertices.is_some() {
                    return Err(header_err(&format!("unexpected second element `{name}`")));
                }
                if *name != "vertex" {
                    return Err(header_err(&format!(
                        "first element is `{name}`, expected vertex"
                    )));
                }
                let n = count
                    .parse::<usize>()
                    .map_err(|_| header_err(&format!("bad vertex count `{count}`")))?;
                vertices = Some(n);
                in_vertex = true;
            }
            ["property", "list", ..] => {
                return Err(header_err(
                    "list properties are not part of the 3DGS layout",
                ));
            }
            ["property", ty, name] => {
                if !in_vertex {
                    return Err(header_err("property before `element vertex`"));
                }
                let size = type_size(ty)
                    .ok_or_else(|| header_err(&format!("unknown property type `{ty}`")))?;
                if props.iter().any(|p| p.name == *name) {
                    return Err(header_err(&format!("duplicate property `{name}`")));
                }
                props.push(Property {
                    name: name.to_string(),
                    ty: ty.to_string(),
                    offset: stride,
                });
                stride += size;
            }
            _ => return Err(header_err(&format!("unrecognized line `{line}`"))),
        }
    }
    if !format_ok {
        return Err(header_err("no `format` line"));
    }
    let n = vertices.ok_or_else(|| header_err("no `element vertex`"))?;

    let by_name: HashMap<&str, &Property> = props.iter().map(|p| (p.name.as_str(), p)).collect();
    let float_offset = |name: &str| -> Result<usize, PlyFormatError> {
        let p = by_name
            .get(name)
            .ok_or_else(|| PlyFormatError::MissingProperty(name.into()))?;
        if p.ty != "float" && p.ty != "float32" {
            return Err(PlyFormatError::PropertyType {
                name: name.into(),
                ty: p.ty.clone(),
            });
        }
        Ok(p.offset)
    };
    // A family `prefix_<k>` must hold exactly the suffixes 0..count, in any header order.
    let family = |prefix: &str,
                  expected: Option<usize>|
     -> Result<Vec<(String, usize)>, PlyFormatError> {
        let mut members: Vec<(usize, &str)> = Vec::new();
        for p in &props {
            if let Some(suffix) = p.name.strip_prefix(prefix) {
                let k = suffix
                    .parse::<usize>()
                    .map_err(|_| PlyFormatError::PropertyFamily {
                        family: prefix.into(),
                        reason: format!("`{}` has no numeric suffix", p.name),
                    })?;
                members.push((k, p.name.as_str()));
            }
        }
        members.sort_unstable();
        if let Some(e) = expected {
            if members.len() != e {
                return Err(PlyFormatError::PropertyFamily {
                    family: prefix.into(),
                    reason: format!("{} properties, expected {e}", members.len()),
                });
            }
        }
        for (i, (k, _)) in members.iter().enumerate() {
            if *k != i {
                return Err(PlyFormatError::PropertyFamily {
                    family: prefix.into(),
                    reason: format!("suffixes are not 0..{}", members.len()),
                });
            }
        }
        members
            .iter()
            .map(|(_, name)| Ok((name.to_string(), float_offset(name)?)))
            .collect()
    };

    let xyz: Vec<(String, usize)> = ["x", "y", "z"]
        .iter()
        .map(|n| Ok((n.to_string(), float_offset(n)?)))
        .collect::<Result<_, _>>()?;
    let dc = family("f_dc_", Some(3))?;
    let rest = family("f_rest_", None)?;
    let opacity = ("opacity".to_string(), float_offset("opacity")?);
    let scale = family("scale_", Some(3))?;
    let rot = family("rot_", Some(4))?;
    let degree = match rest.len() {
        0 => 0,
        9 => 1,
        24 => 2,
        45 => 3,
        count => return Err(PlyFormatError::ShRestCount { count }),
    };
    let rest_per_channel = rest.len() / 3;

    // The count comes from the header: bound it by the bytes present before trusting it for
    // anything (it sizes no allocation, but the message should say what is wrong).
    let needed = n
        .checked_mul(stride)
        .ok_or_else(|| header_err(&format!("vertex count {n} overflows")))?;
    if data.len() < needed {
        return Err(PlyFormatError::Truncated {
            vertices: n,
            stride,
            needed,
            found: data.len(),
        });
    }
    if data.len() > needed {
        return Err(PlyFormatError::TrailingBytes {
            vertices: n,
            extra: data.len() - needed,
        });
    }

    // Every float property is checked, the ignored ones too (normals, extras): a NaN anywhere
    // says the file is damaged.
    let floats: Vec<(&str, usize, bool)> = props
        .iter()
        .filter_map(|p| match p.ty.as_str() {
            "float" | "float32" => Some((p.name.as_str(), p.offset, false)),
            "double" | "float64" => Some((p.name.as_str(), p.offset, true)),
            _ => None,
        })
        .collect();
    let scale_names = [
        scale[0].0.as_str(),
        scale[1].0.as_str(),
        scale[2].0.as_str(),
    ];
    let mut g = Gaussians::empty(degree);
    for i in 0..n {
        let record = &data[i * stride..(i + 1) * stride];
        for &(name, offset, double) in &floats {
            let value = if double {
                let mut b = [0u8; 8];
                b.copy_from_slice(&record[offset..offset + 8]);
                f64::from_le_bytes(b)
            } else {
                let mut b = [0u8; 4];
                b.copy_from_slice(&record[offset..offset + 4]);
                f64::from(f32::from_le_bytes(b))
            };
            if !value.is_finite() {
                return Err(PlyFormatError::NonFinite {
                    gaussian: i,
                    property: name.to_string(),
                    value: value as f32,
                });
            }
        }
        let read = |(name, offset): &(String, usize)| -> Result<f64, PlyFormatError> {
            let mut b = [0u8; 4];
            b.copy_from_slice(&record[*offset..*offset + 4]);
            let v = f32::from_le_bytes(b);
            if !v.is_finite() {
                return Err(PlyFormatError::NonFinite {
                    gaussian: i,
                    property: name.clone(),
                    value: v,
                });
            }
            Ok(f64::from(v))
        };
        let mean = Vector3::new(read(&xyz[0])?, read(&xyz[1])?, read(&xyz[2])?);
        let log_scale = Vector3::new(read(&scale[0])?, read(&scale[1])?, read(&scale[2])?);
        let quat = [
            read(&rot[0])?,
            read(&rot[1])?,
            read(&rot[2])?,
            read(&rot[3])?,
        ];
        check_gaussian(i, &log_scale, &quat, scale_names)?;
        let logit = read(&opacity)?;
        let mut sh = [[0.0; 3]; SH_COEFFS_MAX];
        for c in 0..3 {
            sh[0][c] = read(&dc[c])?;
            for j in 0..rest_per_channel {
                sh[j + 1][c] = read(&rest[c * rest_per_channel + j])?;
            }
        }
        g.push(mean, log_scale, quat, logit, sh);
    }
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One Gaussian of degree 0 with the given log-scale and quaternion.
    fn scene(log_scale: [f64; 3], quat: [f64; 4]) -> Gaussians {
        let mut g = Gaussians::empty(0);
        g.push(
            Vector3::zeros(),
            Vector3::from(log_scale),
            quat,
            0.0,
            [[0.0; 3]; SH_COEFFS_MAX],
        );
        g
    }

    /// The PLY of `g`, written without the writer's checks (the reader must catch what a
    /// foreign writer lets through).
    fn unchecked_bytes(g: &Gaussians) -> Vec<u8> {
        let mut bytes = encode_ply(&scene([0.0; 3], [1.0, 0.0, 0.0, 0.0])).unwrap();
        let names = property_names(0);
        let record = bytes.len() - names.len() * 4;
        let mut put = |name: &str, v: f64| {
            let at = record + 4 * names.iter().position(|n| n == name).unwrap();
            bytes[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes());
        };
        for k in 0..3 {
            put(&format!("scale_{k}"), g.log_scales[0][k]);
        }
        for k in 0..4 {
            put(&format!("rot_{k}"), g.quats[0][k]);
        }
        bytes
    }

    #[test]
    fn zero_quaternions_and_huge_scales_are_refused_both_ways() {
        let zero = scene([0.0; 3], [0.0; 4]);
        let err = parse_ply(&unchecked_bytes(&zero)).unwrap_err();
        assert!(matches!(
            err,
            PlyFormatError::ZeroQuaternion { gaussian: 0, .. }
        ));
        assert!(err
            .to_string()
            .starts_with("vertex 0 (Gaussian 0): rot_0..3"));
        assert!(encode_ply(&zero).is_err());

        let huge = scene([0.0, 25.0, 0.0], [1.0, 0.0, 0.0, 0.0]);
        let err = parse_ply(&unchecked_bytes(&huge)).unwrap_err();
        assert!(err.to_string().contains("`scale_1` is 25"), "{err}");
        assert!(encode_ply(&huge).is_err());

        // At the bound, and tiny or negative log-scales, are fine.
        let ok = scene([20.0, -30.0, 0.0], [0.0, 0.0, 0.0, 0.5]);
        assert_eq!(parse_ply(&encode_ply(&ok).unwrap()).unwrap(), ok);
    }

    #[test]
    fn a_nan_in_an_ignored_property_is_refused() {
        let mut bytes = encode_ply(&scene([0.0; 3], [1.0, 0.0, 0.0, 0.0])).unwrap();
        let names = property_names(0);
        let at = bytes.len() - names.len() * 4 + 4 * 4; // ny, which the reader ignores
        bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let err = parse_ply(&bytes).unwrap_err().to_string();
        assert!(err.contains("vertex 0") && err.contains("`ny`"), "{err}");
    }

    #[test]
    fn a_vertex_count_beyond_the_data_is_refused() {
        let bytes = encode_ply(&scene([0.0; 3], [1.0, 0.0, 0.0, 0.0])).unwrap();
        let line = b"element vertex 1\n";
        let at = bytes.windows(line.len()).position(|w| w == line).unwrap();
        for count in [2, usize::MAX / 2, usize::MAX] {
            let mut bad = bytes[..at].to_vec();
            bad.extend(format!("element vertex {count}\n").bytes());
            bad.extend(&bytes[at + line.len()..]);
            let err = parse_ply(&bad).unwrap_err().to_string();
            assert!(
                err.contains("truncated") || err.contains("overflows"),
                "{count}: {err}"
            );
        }
    }
}
